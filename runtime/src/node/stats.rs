//! The statistics file of a process (`stats/<name>.json`) and the CPU/memory figures in it (the
//! latter read with `getrusage`, so behind the `ipc` feature with libc).

use serde::{Deserialize, Serialize};

use crate::faults::{FaultCounters, FaultEvent};

/// CPU time this process used so far: (user, system) seconds.
#[cfg(feature = "ipc")]
pub fn cpu_times() -> (f64, f64) {
    // SAFETY: getrusage only writes into the struct we pass.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (tv(ru.ru_utime), tv(ru.ru_stime))
}

/// CPU seconds (user + system) this process used since `start` (a [`cpu_times`] reading).
#[cfg(feature = "ipc")]
pub fn cpu_since(start: (f64, f64)) -> f64 {
    let (u, s) = cpu_times();
    (u - start.0) + (s - start.1)
}

/// Peak resident set size of this process (KiB).
#[cfg(feature = "ipc")]
pub fn max_rss_kib() -> u64 {
    // SAFETY: as above.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    ru.ru_maxrss as u64
}

/// Loop timing statistics of one process, written to `stats/<name>.json` in the run directory.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessStats {
    /// `world`, `relative_sensor` or `robot_agent-<i>`.
    pub name: String,
    /// Loop iterations run (physics steps, sensed samples, control ticks).
    pub loops: u64,
    /// Wake-ups later than one period after their scheduled time.
    pub deadline_misses: u64,
    /// Loop iterations that started after their scheduled time by more than 10 % of the period.
    pub late: u64,
    /// Mean and maximum wake-up jitter (actual − scheduled wake) in µs.
    pub jitter_mean_us: f64,
    pub jitter_max_us: f64,
    /// Messages published and received.
    pub published: u64,
    pub received: u64,
    /// CPU time used (s) and wall time of the loop (s).
    pub cpu_user_s: f64,
    pub cpu_sys_s: f64,
    pub wall_s: f64,
    /// Peak resident memory (KiB).
    pub max_rss_kib: u64,
    /// Free-form counters specific to the process.
    #[serde(default)]
    pub extra: std::collections::BTreeMap<String, f64>,
    /// Fault counters of this process (omitted when all are 0).
    #[serde(default, skip_serializing_if = "FaultCounters::is_zero")]
    pub faults: FaultCounters,
    /// Fault events this process saw (omitted when none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<FaultEvent>,
}

impl ProcessStats {
    /// Fills in CPU and memory figures now.
    #[cfg(feature = "ipc")]
    pub fn finish(&mut self, wall_s: f64) {
        let (u, s) = cpu_times();
        self.cpu_user_s = u;
        self.cpu_sys_s = s;
        self.wall_s = wall_s;
        self.max_rss_kib = max_rss_kib();
    }

    /// Writes the statistics as JSON to `path` (directories created), atomically.
    pub fn write(&self, path: &std::path::Path) -> std::io::Result<()> {
        super::files::write_atomic(path, self.to_json().as_bytes())
    }

    /// The statistics as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("stats serialise")
    }
}

#[cfg(all(test, feature = "ipc"))]
mod tests {
    use super::*;

    #[test]
    fn cpu_times_are_non_negative() {
        let (u, s) = cpu_times();
        assert!(u >= 0.0 && s >= 0.0);
        assert!(max_rss_kib() > 0);
    }
}
