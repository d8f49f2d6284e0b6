//! `swarm soak`: a long realtime run (default 10 robots, 10 minutes) with a monitor that reports,
//! window by window, every child's memory (from `/proc`) and the controllers' latency and
//! schedule lag (from the commands' own timestamps), and at the end whether memory grew or
//! latency drifted.
//!
//! The monitor joins the run's domain with one subscriber per command topic. Each command
//! carries the publish times of the inputs it used and its own publish time, all on the same
//! CLOCK_MONOTONIC, so the figures do not depend on when the monitor reads them:
//! * `latency` = command publish − odometry publish (sample → command, per control tick);
//! * `lag` = command publish − (t0 + sample time): how late the command is against the ideal
//!   schedule; a world or agent that drifts behind the wall clock makes it grow.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use swarm_runtime::ipc;
use swarm_runtime::model::scenario::Prepared;
use swarm_runtime::report::ProcessStats;
use swarm_runtime::wire::msg::FLAG_NO_COMMAND;

use super::SoakError;
use swarm_launch::{RunOptions, RunOutcome, RunRecord};

/// Memory of one process (KiB, from `/proc/<pid>/status`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Memory {
    /// Resident set (VmRSS), shared memory pages included.
    pub rss_kib: u64,
    /// Private anonymous resident memory (RssAnon): heap and stacks, where a leak shows.
    pub anon_kib: u64,
}

/// One reporting window.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SoakWindow {
    /// End of the window (s since the start).
    pub t_s: f64,
    /// Commands seen / expected (robots × window / control period).
    pub commands: u64,
    pub expected: u64,
    /// Sample → command latency (µs): mean, median, 99th percentile, max.
    pub latency_mean_us: f64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    /// Lag behind the ideal schedule (µs): mean, median, max.
    pub lag_mean_us: f64,
    pub lag_p50_us: f64,
    pub lag_max_us: f64,
    /// Controller compute time (µs), mean.
    pub compute_mean_us: f64,
    /// CPU used by all children in the window (% of one core).
    pub cpu_percent: f64,
    /// World deadline misses and late steps in the window.
    pub world_misses: u64,
    pub world_late: u64,
    /// Memory of every child, by process name.
    pub memory: BTreeMap<String, Memory>,
}

/// What the soak found.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SoakReport {
    pub robots: usize,
    pub duration_s: f64,
    pub window_s: f64,
    pub windows: Vec<SoakWindow>,
    /// Per process: RssAnon growth (KiB) from the first to the last window (after the first,
    /// warm-up, window).
    pub anon_growth_kib: BTreeMap<String, i64>,
    /// Least-squares slope of the per-window median latency and median lag (µs per minute;
    /// medians, so that a few scheduling hiccups of a loaded machine do not read as drift).
    pub latency_slope_us_per_min: f64,
    pub lag_slope_us_per_min: f64,
    /// Commands seen / expected over the whole soak.
    pub delivery: f64,
    /// `ok`, or what looks wrong (thresholds in the README).
    pub verdict: String,
}

/// Memory figures of process `pid`, if it exists.
pub fn memory_of(pid: u32) -> Option<Memory> {
    let st = process(pid)?.status().ok()?;
    Some(Memory { rss_kib: st.vmrss.unwrap_or(0), anon_kib: st.rssanon.unwrap_or(0) })
}

fn process(pid: u32) -> Option<procfs::process::Process> {
    procfs::process::Process::new(i32::try_from(pid).ok()?).ok()
}

/// CPU time (user + system) of process `pid` in clock ticks.
fn cpu_ticks(pid: u32) -> Option<u64> {
    let st = process(pid)?.stat().ok()?;
    Some(st.utime + st.stime)
}

fn alive(pid: u32) -> bool {
    process(pid).and_then(|p| p.stat().ok()).is_some_and(|st| st.state != 'Z')
}

fn slope_per_min(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return 0.0;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx == 0.0 {
        0.0
    } else {
        sxy / sxx * 60.0
    }
}

#[derive(Default)]
struct Acc {
    latency: Vec<f64>,
    lag: Vec<f64>,
    compute: Vec<f64>,
}

impl Acc {
    fn window(&mut self, w: &mut SoakWindow) {
        self.latency.sort_by(f64::total_cmp);
        self.lag.sort_by(f64::total_cmp);
        let q =
            |v: &[f64], f: f64| if v.is_empty() { 0.0 } else { v[((v.len() as f64 * f) as usize).min(v.len() - 1)] };
        let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        w.commands = self.latency.len() as u64;
        w.latency_mean_us = mean(&self.latency);
        w.latency_max_us = max(&self.latency);
        w.latency_p50_us = q(&self.latency, 0.5);
        w.latency_p99_us = q(&self.latency, 0.99);
        w.lag_mean_us = mean(&self.lag);
        w.lag_p50_us = q(&self.lag, 0.5);
        w.lag_max_us = self.lag.last().copied().unwrap_or(0.0).max(0.0);
        w.compute_mean_us = mean(&self.compute);
        *self = Acc::default();
    }
}

fn world_counts(dir: &Path) -> (u64, u64) {
    std::fs::read_to_string(dir.join("stats").join("world.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<ProcessStats>(&t).ok())
        .map(|s| (s.deadline_misses, s.late))
        .unwrap_or((0, 0))
}

/// Runs the soak: `launcher::run` on a thread, the monitor here. `on_window` sees each window
/// as it closes. Writes `soak.json` and `soak.csv` into the run directory.
pub fn soak(
    prep: &Prepared,
    opts: &RunOptions,
    stop: &'static AtomicBool,
    every: Duration,
    mut on_window: impl FnMut(&SoakWindow),
) -> Result<(SoakReport, RunOutcome), SoakError> {
    let sc = &prep.scenario;
    let n = sc.robots;
    let period_ns = (sc.timing.control_period_s * 1e9).round() as u64;
    let dir = opts.out.clone();
    let _ = std::fs::remove_file(dir.join("run.json"));
    let run = {
        let (prep, opts) = (prep.clone(), opts.clone());
        std::thread::spawn(move || swarm_launch::run(&prep, &opts, stop))
    };
    // wait for the start
    let rec = loop {
        if run.is_finished() {
            return match run.join() {
                Ok(Ok(_)) => Err(SoakError::EndedBeforeMonitor),
                Ok(Err(e)) => Err(e.into()),
                Err(_) => Err(SoakError::LauncherPanicked),
            };
        }
        if let Ok(r) = RunRecord::read(&dir) {
            if r.status == "running" && r.t0_ns.is_some() {
                break r;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let t0 = rec.t0_ns.unwrap_or(0);
    let world_pid = rec.children.iter().find(|c| c.name == "world").map(|c| c.pid).unwrap_or(0);
    let monitor = (|| -> Result<_, ipc::IpcError> {
        let cfg = ipc::domain_config(&opts.domain)?;
        let node = ipc::create_node(&cfg, "soak-monitor")?;
        let subs = (0..n).map(|i| ipc::command_subscriber(&node, i)).collect::<Result<Vec<_>, _>>()?;
        Ok((node, subs))
    })();
    let mut windows = Vec::new();
    if let Ok((node, subs)) = monitor {
        let started = Instant::now();
        let mut acc = Acc::default();
        let mut next = started + every;
        let mut last_cpu: BTreeMap<u32, u64> = BTreeMap::new();
        let mut last_world = (0u64, 0u64);
        let tck = procfs::ticks_per_second().max(1) as f64;
        let mut window_start = started;
        loop {
            let done = !alive(world_pid) || run.is_finished() || stop.load(Ordering::SeqCst);
            for s in &subs {
                let _ = s.drain(|c| {
                    if c.flags & FLAG_NO_COMMAND != 0 {
                        return;
                    }
                    let p = c.header.publish_time_ns;
                    acc.latency.push(p.saturating_sub(c.odom_publish_time_ns) as f64 * 1e-3);
                    acc.lag.push((p as i64 - (t0 + c.header.sample_time_ns) as i64) as f64 * 1e-3);
                    acc.compute.push(c.compute_ns as f64 * 1e-3);
                });
            }
            let now = Instant::now();
            // (the unfinished last window is dropped: its processes are already gone)
            if now >= next && !done {
                let rec = RunRecord::read(&dir).unwrap_or_default();
                let mut w = SoakWindow { t_s: now.duration_since(started).as_secs_f64(), ..Default::default() };
                let len = now.duration_since(window_start).as_secs_f64();
                acc.window(&mut w);
                w.expected = (n as f64 * len / (period_ns as f64 * 1e-9)).round() as u64;
                let mut ticks = 0u64;
                for c in &rec.children {
                    if let Some(m) = memory_of(c.pid) {
                        w.memory.insert(c.name.clone(), m);
                    }
                    if let Some(t) = cpu_ticks(c.pid) {
                        ticks += t.saturating_sub(*last_cpu.get(&c.pid).unwrap_or(&t));
                        last_cpu.insert(c.pid, t);
                    }
                }
                w.cpu_percent = if windows.is_empty() { 0.0 } else { ticks as f64 / tck / len * 100.0 };
                let wc = world_counts(&dir);
                w.world_misses = wc.0.saturating_sub(last_world.0);
                w.world_late = wc.1.saturating_sub(last_world.1);
                last_world = wc;
                on_window(&w);
                windows.push(w);
                window_start = now;
                next = now + every;
            }
            if done {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        drop(subs);
        drop(node);
    }
    let outcome = match run.join() {
        Ok(r) => r?,
        Err(_) => return Err(SoakError::LauncherPanicked),
    };
    let report = build_report(n, every, windows);
    let _ = std::fs::write(dir.join("soak.json"), serde_json::to_string_pretty(&report).expect("report serialises"));
    let _ = std::fs::write(dir.join("soak.csv"), to_csv(&report));
    Ok((report, outcome))
}

/// RssAnon growth above which the soak reports a leak (KiB, per process).
pub const ANON_GROWTH_LIMIT_KIB: i64 = 1024;
/// Slope of the mean lag or latency above which the soak reports drift (µs per minute).
pub const DRIFT_LIMIT_US_PER_MIN: f64 = 50.0;

fn build_report(robots: usize, every: Duration, windows: Vec<SoakWindow>) -> SoakReport {
    let mut r = SoakReport { robots, window_s: every.as_secs_f64(), ..Default::default() };
    r.duration_s = windows.last().map_or(0.0, |w| w.t_s);
    // growth from the end of the first (warm-up) window to the end
    if let (Some(first), Some(last)) = (windows.first(), windows.last()) {
        for (name, m) in &last.memory {
            if let Some(f) = first.memory.get(name) {
                r.anon_growth_kib.insert(name.clone(), m.anon_kib as i64 - f.anon_kib as i64);
            }
        }
    }
    let steady: Vec<&SoakWindow> = windows.iter().skip(1).collect();
    r.latency_slope_us_per_min = slope_per_min(&steady.iter().map(|w| (w.t_s, w.latency_p50_us)).collect::<Vec<_>>());
    r.lag_slope_us_per_min = slope_per_min(&steady.iter().map(|w| (w.t_s, w.lag_p50_us)).collect::<Vec<_>>());
    let (got, want): (u64, u64) = windows.iter().fold((0, 0), |a, w| (a.0 + w.commands, a.1 + w.expected));
    r.delivery = if want == 0 { 0.0 } else { got as f64 / want as f64 };
    let mut problems = Vec::new();
    for (name, g) in &r.anon_growth_kib {
        if *g > ANON_GROWTH_LIMIT_KIB {
            problems.push(format!("{name} grew by {g} KiB"));
        }
    }
    if r.latency_slope_us_per_min.abs() > DRIFT_LIMIT_US_PER_MIN {
        problems.push(format!("latency drifts by {:.1} µs/min", r.latency_slope_us_per_min));
    }
    if r.lag_slope_us_per_min.abs() > DRIFT_LIMIT_US_PER_MIN {
        problems.push(format!("schedule lag drifts by {:.1} µs/min", r.lag_slope_us_per_min));
    }
    if windows.len() < 3 {
        problems.push(format!("only {} window(s): too short to judge growth and drift", windows.len()));
    }
    r.verdict = if problems.is_empty() { "ok".into() } else { problems.join("; ") };
    r.windows = windows;
    r
}

/// Columns of `soak.csv`, in order.
pub const CSV_HEADER: [&str; 17] = [
    "t_s",
    "process",
    "rss_kib",
    "anon_kib",
    "commands",
    "expected",
    "latency_mean_us",
    "latency_p50_us",
    "latency_p99_us",
    "latency_max_us",
    "lag_mean_us",
    "lag_p50_us",
    "lag_max_us",
    "compute_mean_us",
    "cpu_percent",
    "world_misses",
    "world_late",
];

/// One CSV row per window and process.
pub fn to_csv(r: &SoakReport) -> String {
    let mut out = csv::Writer::from_writer(Vec::new());
    let ok = "writing to memory does not fail";
    out.write_record(CSV_HEADER).expect(ok);
    for w in &r.windows {
        for (name, m) in &w.memory {
            let f1 = |x: f64| format!("{x:.1}");
            out.write_record([
                format!("{:.3}", w.t_s),
                name.clone(),
                m.rss_kib.to_string(),
                m.anon_kib.to_string(),
                w.commands.to_string(),
                w.expected.to_string(),
                f1(w.latency_mean_us),
                f1(w.latency_p50_us),
                f1(w.latency_p99_us),
                f1(w.latency_max_us),
                f1(w.lag_mean_us),
                f1(w.lag_p50_us),
                f1(w.lag_max_us),
                format!("{:.2}", w.compute_mean_us),
                f1(w.cpu_percent),
                w.world_misses.to_string(),
                w.world_late.to_string(),
            ])
            .expect(ok);
        }
    }
    String::from_utf8(out.into_inner().expect(ok)).expect("cells are UTF-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_and_verdict() {
        assert_eq!(slope_per_min(&[(0.0, 1.0), (60.0, 2.0), (120.0, 3.0)]), 1.0);
        assert_eq!(slope_per_min(&[(0.0, 5.0)]), 0.0);
        let w = |t: f64, anon: u64, lag: f64| SoakWindow {
            t_s: t,
            lag_p50_us: lag,
            commands: 10,
            expected: 10,
            memory: [("world".to_string(), Memory { rss_kib: anon + 100, anon_kib: anon })].into(),
            ..Default::default()
        };
        let flat =
            build_report(1, Duration::from_secs(10), vec![w(10.0, 500, 30.0), w(20.0, 510, 31.0), w(30.0, 505, 30.0)]);
        assert_eq!(flat.verdict, "ok");
        assert_eq!(flat.anon_growth_kib["world"], 5);
        assert_eq!(flat.delivery, 1.0);
        let leak = build_report(
            1,
            Duration::from_secs(10),
            vec![w(10.0, 500, 30.0), w(20.0, 5000, 30.0), w(30.0, 9000, 30.0)],
        );
        assert!(leak.verdict.contains("world grew"), "{}", leak.verdict);
        let drift =
            build_report(1, Duration::from_secs(10), vec![w(10.0, 0, 0.0), w(20.0, 0, 100.0), w(30.0, 0, 200.0)]);
        assert!(drift.verdict.contains("lag drifts"), "{}", drift.verdict);
    }

    #[test]
    fn proc_readers_see_this_process() {
        let m = memory_of(std::process::id()).unwrap();
        assert!(m.rss_kib > 0 && m.anon_kib > 0);
        assert!(cpu_ticks(std::process::id()).is_some());
        assert!(alive(std::process::id()));
        assert!(!alive(u32::MAX));
    }
}
