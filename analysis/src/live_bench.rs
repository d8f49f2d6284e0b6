//! Does the live view slow the world? The same realtime bench run of M robots with and without
//! a Foxglove live session beside the launcher (`swarm bench --live-overhead M`): the world's
//! deadline misses, jitter and the children's CPU, plus the launcher's own CPU (where the live
//! session runs).

use std::net::SocketAddr;
use std::sync::atomic::AtomicBool;

use serde::{Deserialize, Serialize};

use super::bench::{bench_scenario, realtime_row, BenchOptions, RealtimeRow};
use swarm_live::{LiveOptions, Session};

/// One pair of runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveOverhead {
    pub robots: usize,
    pub without: RealtimeRow,
    pub with_foxglove: RealtimeRow,
    /// CPU seconds of the launcher process during each run (the live session is a thread of it).
    pub launcher_cpu_s_without: f64,
    pub launcher_cpu_s_with: f64,
}

fn process_cpu_s() -> f64 {
    let (u, s) = swarm_runtime::report::cpu_times();
    u + s
}

/// Runs M robots without, then with, a Foxglove server (any free port, no client unless one
/// connects) fed by a live session.
pub fn foxglove_overhead(o: &BenchOptions, m: usize, stop: &AtomicBool) -> anyhow::Result<LiveOverhead> {
    let off = BenchOptions { out: o.out.join("live-off"), domain: format!("{}-off", o.domain), ..o.clone() };
    let c = process_cpu_s();
    let without = realtime_row(&off, m, stop)?;
    let launcher_cpu_s_without = process_cpu_s() - c;
    let on = BenchOptions { out: o.out.join("live-on"), domain: format!("{}-on", o.domain), ..o.clone() };
    let prep = bench_scenario(m, o.duration_s)?;
    let addr: SocketAddr = "127.0.0.1:0".parse().expect("static address");
    let lo = LiveOptions { foxglove: Some(addr), last_frame: true, ..Default::default() };
    // realtime_row's run of M robots goes to <out>/rt<M> in domain <prefix>-rt<M>
    let session = Session::start(&prep, on.out.join(format!("rt{m}")), &format!("{}-rt{m}", on.domain), lo)?;
    let c = process_cpu_s();
    let with_foxglove = realtime_row(&on, m, stop);
    let launcher_cpu_s_with = process_cpu_s() - c;
    let seen = session.finish();
    let with_foxglove = with_foxglove?;
    if seen.is_none() {
        anyhow::bail!("the live session saw no frame of the run with --foxglove");
    }
    Ok(LiveOverhead { robots: m, without, with_foxglove, launcher_cpu_s_without, launcher_cpu_s_with })
}

/// The comparison as a Markdown table.
pub fn table(r: &LiveOverhead) -> String {
    let row = |name: &str, x: &RealtimeRow, launcher: f64| {
        format!(
            "| {name} | {} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} |\n",
            x.world_deadline_misses,
            x.world_jitter_p99_us,
            x.end_to_end_p99_us,
            x.loop_cpu_s_per_sim_s,
            x.cpu_s_per_sim_s,
            launcher / x.simulated_s.max(1e-9)
        )
    };
    let mut s = format!(
        "Live view overhead, {} robots:\n\n| run | world misses | world jitter p99 (µs) | end-to-end p99 (µs) | loop CPU/sim s | children CPU/sim s | launcher CPU/sim s |\n|---|---|---|---|---|---|---|\n",
        r.robots
    );
    s.push_str(&row("without live view", &r.without, r.launcher_cpu_s_without));
    s.push_str(&row("with --foxglove", &r.with_foxglove, r.launcher_cpu_s_with));
    s
}
