//! `swarm report RUN_DIR`: what a run directory says, as tables: the swarm metrics
//! (`summary.json`), the latency figures (`latency.json`) and per-process statistics
//! (`stats.json`).

use std::fmt::Write;
use std::path::{Path, PathBuf};

use swarm_runtime::model::metrics::Summary;
use swarm_runtime::report::latency::{self, Figures, LatencyReport, AGENTS};
use swarm_runtime::report::ProcessStats;

use super::{table, ReportError};
use swarm_runtime::report::FileError;

/// A run directory, read.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    pub summary: Summary,
    /// `None` for a run written before latency figures existed (or whose merge failed).
    pub latency: Option<LatencyReport>,
    /// Per-process statistics and the launcher's wall time, if `stats.json` is there.
    pub processes: Vec<ProcessStats>,
    pub wall_s: Option<f64>,
}

/// Reads a run directory. Fails with a clear message for a path that is not one.
pub fn load(dir: &Path) -> Result<Run, ReportError> {
    if !dir.exists() {
        return Err(ReportError::NoSuchDirectory(dir.to_path_buf()));
    }
    if !dir.is_dir() {
        return Err(ReportError::NotADirectory(dir.to_path_buf()));
    }
    let sp = dir.join("summary.json");
    if !sp.is_file() {
        return Err(ReportError::NotARunDirectory(dir.to_path_buf()));
    }
    let text = std::fs::read_to_string(&sp).map_err(FileError::to("cannot read", &sp))?;
    let summary: Summary =
        serde_json::from_str(&text).map_err(|error| ReportError::NotASummary { path: sp.clone(), error })?;
    let latency = if dir.join("latency.json").is_file() { Some(latency::read_report(dir)?) } else { None };
    let (mut processes, mut wall_s) = (Vec::new(), None);
    let stp = dir.join("stats.json");
    if stp.is_file() {
        let text = std::fs::read_to_string(&stp).map_err(FileError::to("cannot read", &stp))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|error| ReportError::NotJson { path: stp.clone(), error })?;
        wall_s = v["wall_s"].as_f64();
        processes = serde_json::from_value(v["processes"].clone())
            .map_err(|error| ReportError::BadProcesses { path: stp.clone(), error })?;
    }
    Ok(Run { dir: dir.to_path_buf(), summary, latency, processes, wall_s })
}

fn row(t: &mut comfy_table::Table, name: &str, f: &Figures) {
    let n = |x: f64| format!("{x:.1}");
    t.add_row([
        name.to_string(),
        n(f.p50_us),
        n(f.p90_us),
        n(f.p99_us),
        n(f.p999_us),
        n(f.max_us),
        f.count.to_string(),
    ]);
}

/// The latency table: swarm-wide figures, loop jitter, deadline misses, and per robot.
pub fn latency_table(r: &LatencyReport) -> String {
    let mut t = table::new(["latency (µs)", "p50", "p90", "p99", "p99.9", "max", "count"]);
    row(&mut t, "sensor_to_command", &r.sensor_to_command);
    row(&mut t, "command_to_actuation", &r.command_to_actuation);
    row(&mut t, "end_to_end", &r.end_to_end);
    row(&mut t, "end_to_state", &r.end_to_state);
    row(&mut t, "compute", &r.compute);
    for (p, f) in &r.jitter {
        let name = if p == AGENTS { "jitter robot_agents".to_string() } else { format!("jitter {p}") };
        row(&mut t, &name, f);
    }
    let mut out = table::render(t, 1..);
    let misses: Vec<String> = r
        .deadline_misses
        .iter()
        .map(|(p, n)| if p == AGENTS { format!("robot_agents {n}") } else { format!("{p} {n}") })
        .collect();
    let _ = writeln!(out, "  deadline misses: {}", misses.join(", "));
    for c in &r.clocks {
        let robots: Vec<String> = c.robots.iter().map(|r| r.to_string()).collect();
        let _ = writeln!(
            out,
            "  clock of host {} (robots {}): offset {:+.3} ms ± {:.1} µs; their {} converted with it (± {:.1} µs, also in the swarm rows above){}",
            c.host,
            robots.join(","),
            c.offset_ns as f64 * 1e-6,
            c.uncertainty_ns as f64 * 1e-3,
            c.figures.join(" and "),
            c.uncertainty_ns as f64 * 1e-3,
            if c.inconsistent > 0 {
                format!("; {} of {} commands inconsistent with it", c.inconsistent, c.commands)
            } else {
                String::new()
            }
        );
    }
    if !r.robots.is_empty() {
        out.push_str(&robot_table(r));
    }
    out
}

/// Per robot: end-to-end figures, the parts' p99, jitter, misses, commands (and, for a robot on
/// another host, the uncertainty of its converted figures).
fn robot_table(r: &LatencyReport) -> String {
    let mut t = table::new([
        "per robot (µs)",
        "e2e p50",
        "e2e p99",
        "e2e max",
        "s→c p99",
        "c→a p99",
        "compute p99",
        "jitter p99",
        "misses",
        "commands",
        "",
    ]);
    let n = |x: f64| format!("{x:.1}");
    for x in &r.robots {
        let remote = r.clocks.iter().find(|c| c.robots.contains(&x.robot));
        t.add_row([
            format!("robot {}", x.robot),
            n(x.end_to_end.p50_us),
            n(x.end_to_end.p99_us),
            n(x.end_to_end.max_us),
            n(x.sensor_to_command.p99_us),
            n(x.command_to_actuation.p99_us),
            n(x.compute.p99_us),
            n(x.jitter.p99_us),
            x.deadline_misses.to_string(),
            x.end_to_end.count.to_string(),
            remote.map_or(String::new(), |c| {
                format!("s→c, c→a ± {:.1} (clock of {})", c.uncertainty_ns as f64 * 1e-3, c.host)
            }),
        ]);
    }
    table::render(t, 1..10)
}

/// `swarm compare`'s table: per seed each controller's ∫|d_t,all| dt, collisions, boundary
/// violation and when all passed (or how many did), whether robust did better (a smaller
/// ∫|d_t,all| dt); then the mean row. `rows` per seed `[original, robust]`.
pub fn compare_table(scenario: &str, rows: &[Vec<Summary>]) -> String {
    let mut out = format!(
        "{scenario} · {} seeds · ∫|d_t,all| dt (m·s), collisions, boundary violation %, all passed at (s)\n",
        rows.len()
    );
    let mut t =
        table::new(["seed", "original", "col", "viol%", "passed", "robust", "col", "viol%", "passed", "robust better"]);
    let at = |s: &Summary| {
        s.all_passed_at_s.map(|x| format!("{x:.2}")).unwrap_or_else(|| format!("{}/{}", s.passed, s.robots))
    };
    let cells = |s: &Summary| {
        [
            format!("{:.4}", s.dt_all_integral),
            s.collisions.to_string(),
            format!("{:.2}", 100.0 * s.boundary_violation_fraction),
            at(s),
        ]
    };
    let (mut better, mut mo, mut mr) = (0, 0.0, 0.0);
    for p in rows {
        let (o, r) = (&p[0], &p[1]);
        let b = r.dt_all_integral < o.dt_all_integral;
        better += b as usize;
        mo += o.dt_all_integral;
        mr += r.dt_all_integral;
        let mut row = vec![o.seed.to_string()];
        row.extend(cells(o));
        row.extend(cells(r));
        row.push(if b { "yes" } else { "no" }.to_string());
        t.add_row(row);
    }
    let n = rows.len().max(1) as f64;
    let mean = |x: f64| format!("{:.4}", x / n);
    t.add_row(
        ["mean".to_string(), mean(mo), "".into(), "".into(), "".into(), mean(mr), "".into(), "".into(), "".into()]
            .into_iter()
            .chain([format!("{better}/{}", rows.len())]),
    );
    out.push_str(&table::render(t, 0..9));
    out
}

/// CPU seconds a process used (user + system).
pub fn cpu_s(p: &ProcessStats) -> f64 {
    p.cpu_user_s + p.cpu_sys_s
}

/// Per-process statistics: loops, misses, jitter, CPU (s and % of one core over its wall
/// time), peak memory.
pub fn process_table(processes: &[ProcessStats], wall_s: Option<f64>) -> String {
    let mut t = table::new([
        "processes",
        "loops",
        "misses",
        "late",
        "jitter mean/max µs",
        "CPU s",
        "CPU %core",
        "RSS MiB",
        "published",
        "received",
    ]);
    let mut total = 0.0;
    for p in processes {
        let c = cpu_s(p);
        total += c;
        let pct = if p.wall_s > 0.0 { 100.0 * c / p.wall_s } else { 0.0 };
        t.add_row([
            p.name.clone(),
            p.loops.to_string(),
            p.deadline_misses.to_string(),
            p.late.to_string(),
            format!("{:.1} / {:.1}", p.jitter_mean_us, p.jitter_max_us),
            format!("{c:.3}"),
            format!("{pct:.1}"),
            format!("{:.1}", p.max_rss_kib as f64 / 1024.0),
            p.published.to_string(),
            p.received.to_string(),
        ]);
    }
    let mut out = table::render(t, 1..);
    let wall =
        wall_s.map(|w| format!(" over {w:.2} s of wall time ({:.1} % of one core)", 100.0 * total / w.max(1e-9)));
    let _ = writeln!(out, "  all processes: {total:.3} CPU s{}", wall.unwrap_or_default());
    out
}

/// Everything but the summary (which `swarm` prints with its own summary printer).
pub fn render(run: &Run) -> String {
    let mut out = String::new();
    match &run.latency {
        Some(l) => out.push_str(&latency_table(l)),
        None => {
            let _ =
                writeln!(out, "latency: no latency.json in {} (a run from before latency figures?)", run.dir.display());
        }
    }
    if run.processes.is_empty() {
        let _ = writeln!(out, "processes: no stats.json in {}", run.dir.display());
    } else {
        out.push_str(&process_table(&run.processes, run.wall_s));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(seed: u64, dt_all: f64, passed_at: Option<f64>) -> Summary {
        Summary {
            scenario: "s".into(),
            controller: "robust".into(),
            seed,
            robots: 6,
            duration_s: 33.0,
            mode: "sim".into(),
            dt_all_integral: dt_all,
            dt_all_min: 0.0,
            min_separation_m: None,
            collisions: 2,
            boundary_violation_fraction: 0.0123,
            passed: 4,
            all_passed_at_s: passed_at,
            median_progress_m: 0.0,
            median_progress_fraction: 0.0,
            mean_speed_along_tube_mps: 0.0,
            progress: Vec::new(),
            trajectory_digest: String::new(),
        }
    }

    #[test]
    fn the_compare_table_aligns_its_columns_and_counts_robust_wins() {
        let rows = vec![
            vec![summary(1, 0.5, Some(30.25)), summary(1, 0.25, None)],
            vec![summary(12, 0.125, None), summary(12, 1.5, Some(9.5))],
        ];
        let text = compare_table("paper-sim", &rows);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "paper-sim · 2 seeds · ∫|d_t,all| dt (m·s), collisions, boundary violation %, all passed at (s)"
        );
        assert_eq!(lines.len(), 5, "{text}");
        let words = |l: &str| l.split_whitespace().map(str::to_string).collect::<Vec<_>>();
        assert_eq!(words(lines[2]), ["1", "0.5000", "2", "1.23", "30.25", "0.2500", "2", "1.23", "4/6", "yes"]);
        assert_eq!(words(lines[3]), ["12", "0.1250", "2", "1.23", "4/6", "1.5000", "2", "1.23", "9.50", "no"]);
        assert_eq!(words(lines[4]), ["mean", "0.3125", "0.8750", "1/2"]);
        // right-aligned numbers: every row's cells end where the header's do
        let end = |l: &str, w: &str| l.find(w).map(|i| i + w.len());
        assert_eq!(end(lines[1], "seed"), end(lines[3], "12"));
        assert_eq!(end(lines[1], "original"), end(lines[2], "0.5000"));
        assert_eq!(end(lines[2], "30.25"), end(lines[3], "4/6"));
    }
}
