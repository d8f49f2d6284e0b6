//! The launcher ↔ child protocol shared by `swarm run` and the process binaries.
//!
//! A child creates its node and every port it needs, then prints the line `ready` on stdout.
//! Once every child is ready the launcher writes `start <t0_ns>` (CLOCK_MONOTONIC) to each
//! child's stdin; every loop then starts on that common start time. End of stdin before the
//! start line means the launcher is gone: the child exits. During the run the launcher stops a
//! child with SIGTERM; the child finishes its loop, writes its statistics and exits 0.

use std::io::{BufRead, Write};

use serde::{Deserialize, Serialize};

/// Tells the launcher this process is connected and waiting for the start time.
pub fn announce_ready() -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()
}

/// Blocks until the launcher sends the start time (CLOCK_MONOTONIC ns).
pub fn wait_start() -> Result<u64, String> {
    let mut line = String::new();
    let n = std::io::stdin().lock().read_line(&mut line).map_err(|e| format!("reading the start line: {e}"))?;
    if n == 0 {
        return Err("the launcher closed stdin before the start (launcher gone?)".into());
    }
    parse_start(&line)
}

/// Parses `start <t0_ns>`.
pub fn parse_start(line: &str) -> Result<u64, String> {
    let mut it = line.split_whitespace();
    match (it.next(), it.next().map(str::parse::<u64>), it.next()) {
        (Some("start"), Some(Ok(t0)), None) => Ok(t0),
        _ => Err(format!("expected `start <t0_ns>` from the launcher, got {:?}", line.trim_end())),
    }
}

/// CPU time this process used so far: (user, system) seconds.
pub fn cpu_times() -> (f64, f64) {
    // SAFETY: getrusage only writes into the struct we pass.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (tv(ru.ru_utime), tv(ru.ru_stime))
}

/// CPU seconds (user + system) this process used since `start` (a [`cpu_times`] reading).
pub fn cpu_since(start: (f64, f64)) -> f64 {
    let (u, s) = cpu_times();
    (u - start.0) + (s - start.1)
}

/// Peak resident set size of this process (KiB).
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
}

impl ProcessStats {
    /// Fills in CPU and memory figures now.
    pub fn finish(&mut self, wall_s: f64) {
        let (u, s) = cpu_times();
        self.cpu_user_s = u;
        self.cpu_sys_s = s;
        self.wall_s = wall_s;
        self.max_rss_kib = max_rss_kib();
    }

    /// Writes the statistics as JSON to `path` (directories created).
    pub fn write(&self, path: &std::path::Path) -> std::io::Result<()> {
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d)?;
        }
        std::fs::write(path, serde_json::to_string_pretty(self).expect("stats serialise"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_line_parses_and_rejects_garbage() {
        assert_eq!(parse_start("start 123\n"), Ok(123));
        assert!(parse_start("start\n").is_err());
        assert!(parse_start("go 1\n").is_err());
        assert!(parse_start("start 1 2\n").is_err());
        assert!(parse_start("start -5").is_err());
    }

    #[test]
    fn cpu_times_are_non_negative() {
        let (u, s) = cpu_times();
        assert!(u >= 0.0 && s >= 0.0);
        assert!(max_rss_kib() > 0);
    }
}

/// Command line of a process binary (world, relative_sensor, robot_agent), as the launcher
/// passes it: `--scenario FILE --domain NAME --mode realtime|lockstep --run-dir DIR [--robot I]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChildArgs {
    /// Resolved scenario TOML (a built-in name works too).
    pub scenario: String,
    /// iceoryx2 domain.
    pub domain: String,
    /// `true` for lockstep, `false` for realtime.
    pub lockstep: bool,
    /// Run directory (statistics go to `<run-dir>/stats/`).
    pub run_dir: std::path::PathBuf,
    /// Robot index (robot_agent only).
    pub robot: Option<usize>,
    /// Start at once instead of waiting for the launcher's `start` line.
    pub standalone: bool,
}

impl ChildArgs {
    /// Usage text for `program`.
    pub fn usage(program: &str, needs_robot: bool) -> String {
        format!(
            "usage: {program}{} --scenario FILE|NAME [--domain NAME] [--mode realtime|lockstep] [--run-dir DIR] [--standalone]",
            if needs_robot { " --robot I" } else { "" }
        )
    }

    /// Parses `args` (without the program name).
    pub fn parse(args: impl IntoIterator<Item = String>, needs_robot: bool) -> Result<Self, String> {
        let mut out = ChildArgs {
            scenario: String::new(),
            domain: "swarm".into(),
            lockstep: false,
            run_dir: std::path::PathBuf::from("."),
            robot: None,
            standalone: false,
        };
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
            match a.as_str() {
                "--scenario" => out.scenario = value("--scenario")?,
                "--domain" => out.domain = value("--domain")?,
                "--run-dir" => out.run_dir = value("--run-dir")?.into(),
                "--mode" => {
                    out.lockstep = match value("--mode")?.as_str() {
                        "lockstep" => true,
                        "realtime" => false,
                        other => return Err(format!("--mode must be realtime or lockstep, got `{other}`")),
                    }
                }
                "--robot" => {
                    let v = value("--robot")?;
                    out.robot = Some(v.parse().map_err(|_| format!("--robot needs a robot index, got `{v}`"))?);
                }
                "--standalone" => out.standalone = true,
                other => return Err(format!("unknown argument `{other}`")),
            }
        }
        if out.scenario.is_empty() {
            return Err("--scenario is required".into());
        }
        if needs_robot && out.robot.is_none() {
            return Err("--robot is required".into());
        }
        Ok(out)
    }

    /// Where this process writes its statistics.
    pub fn stats_path(&self, name: &str) -> std::path::PathBuf {
        self.run_dir.join("stats").join(format!("{name}.json"))
    }
}

/// Announces readiness and waits for the common start time, or starts now when standalone.
pub fn ready_and_wait_start(args: &ChildArgs, now_ns: impl Fn() -> u64) -> Result<u64, String> {
    if args.standalone {
        return Ok(now_ns());
    }
    announce_ready().map_err(|e| format!("cannot tell the launcher we are ready: {e}"))?;
    wait_start()
}

#[cfg(test)]
mod args_tests {
    use super::*;

    fn v(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parses_and_rejects() {
        let a = ChildArgs::parse(v("--scenario x.toml --domain d1 --mode lockstep --robot 3"), true).unwrap();
        assert_eq!((a.domain.as_str(), a.lockstep, a.robot), ("d1", true, Some(3)));
        assert!(ChildArgs::parse(v("--scenario x --robot"), true).unwrap_err().contains("--robot needs a value"));
        assert!(ChildArgs::parse(v("--scenario x"), true).unwrap_err().contains("--robot is required"));
        assert!(ChildArgs::parse(v("--scenario x --mode fast"), false).unwrap_err().contains("realtime or lockstep"));
        assert!(ChildArgs::parse(v("--bogus"), false).unwrap_err().contains("unknown argument"));
        assert!(ChildArgs::parse(v("--robot x --scenario s"), true).unwrap_err().contains("robot index"));
    }
}
