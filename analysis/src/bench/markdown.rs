//! The bench report as Markdown tables (so they can go into the docs as they are): the machine,
//! its floor, the realtime rows, each row against the floor, the lock-step speed. Only text
//! here; [`super`] measures.

use std::fmt::Write;

use super::{BenchReport, VsFloor};
use crate::floor::Floor;

/// The bench as tables (Markdown, so they can go into the README as they are).
pub fn table(r: &BenchReport) -> String {
    let m = &r.machine;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Machine: {}, {} cores, {:.0} GiB, Linux {} (load average {:.2} at start); real-time settings of the swarm: {}\n",
        m.cpu_model, m.cores, m.memory_gib, m.kernel, m.load_average_at_start, r.rt_settings
    );
    out += &floor_table(&r.floor);
    out += &realtime_table(r);
    out += &vs_floor_table(r);
    out += &lockstep_line(r);
    out
}

/// The floor of the machine, measured in this bench.
pub fn floor_table(f: &Floor) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "Floor of this machine ({} s each, load average {:.2}):\n", f.seconds, f.load_average);
    let _ = writeln!(out, "| bare loop | CPU cores | wake lateness p50 µs | p99 µs | max µs | misses |");
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|");
    for (name, l) in [("1 kHz", &f.loop_1khz), ("50 Hz", &f.loop_50hz)] {
        let _ = writeln!(
            out,
            "| {name} | {:.4} | {:.1} | {:.1} | {:.1} | {} |",
            l.cpu_s_per_s, l.lateness_p50_us, l.lateness_p99_us, l.lateness_max_us, l.misses
        );
    }
    let h = &f.hop;
    let _ = writeln!(
        out,
        "\niceoryx2 publish + event hop between two processes: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs ({} hops, {} lost).\n",
        h.p50_us, h.p99_us, h.max_us, h.hops, h.lost
    );
    out
}

fn realtime_table(r: &BenchReport) -> String {
    let mut out = String::new();
    let rec = if r.record { "on" } else { "off" };
    let _ = writeln!(out, "Realtime {}, {} s per swarm size, recording {rec}:\n", r.scenario, r.realtime_duration_s);
    let _ = writeln!(
        out,
        "| M | load | end-to-end p50 µs | p99 µs | max µs | end-to-state p50 µs | s→c p50 µs | s→c p99 µs | c→a p99 µs | world misses | sensor misses | agent misses | CPU s / sim s (loops) | CPU s / sim s (all) | start-up CPU ms per process (mean / max) |"
    );
    let _ = writeln!(out, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for x in &r.realtime {
        let _ = writeln!(
            out,
            "| {} | {:.1} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {} | {} | {} | {:.3} | {:.3} | {:.0} / {:.0} ({}) |",
            x.robots,
            x.load_average,
            x.end_to_end_p50_us,
            x.end_to_end_p99_us,
            x.end_to_end_max_us,
            x.end_to_state_p50_us,
            x.sensor_to_command_p50_us,
            x.sensor_to_command_p99_us,
            x.command_to_actuation_p99_us,
            x.world_deadline_misses,
            x.relative_sensor_deadline_misses,
            x.agent_deadline_misses,
            x.loop_cpu_s_per_sim_s,
            x.cpu_s_per_sim_s,
            x.startup_cpu_ms_mean,
            x.startup_cpu_ms_max,
            x.startup_cpu_max_process
        );
    }
    out
}

/// `swarm / floor = ratio×`.
fn cell(v: &VsFloor, digits: usize) -> String {
    let ratio = v.ratio.map_or("—".to_string(), |x| format!("{x:.1}×"));
    format!("{:.digits$} / {:.digits$} = {ratio}", v.swarm, v.floor)
}

fn vs_floor_table(r: &BenchReport) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "\nThe same against the floor (swarm / floor = ratio):\n");
    let _ = writeln!(
        out,
        "| M | end-to-end p50 µs | end-to-end p99 µs | s→c p50 µs | s→c p99 µs | CPU cores (loops) | world misses |"
    );
    let _ = writeln!(out, "|---:|---:|---:|---:|---:|---:|---:|");
    for v in &r.vs_floor {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} |",
            v.robots,
            cell(&v.end_to_end_p50_us, 0),
            cell(&v.end_to_end_p99_us, 0),
            cell(&v.sensor_to_command_p50_us, 0),
            cell(&v.sensor_to_command_p99_us, 0),
            cell(&v.loop_cpu, 3),
            cell(&v.world_deadline_misses, 0)
        );
    }
    out
}

fn lockstep_line(r: &BenchReport) -> String {
    let l = &r.lockstep;
    format!(
        "\nLock-step {} ({} robots, {} simulated s, median of {}, load average {:.1}): world loop {:.3} s = **{:.0}× real time** \
(whole `swarm run` {:.3} s = {:.0}×; exchange per control tick p50 µs against 3 bare hops: {}); `swarm sim` {:.3} s = {:.0}×; digests {}.\n",
        l.scenario,
        l.robots,
        l.simulated_s,
        l.repeats,
        l.load_average,
        l.world_loop_wall_s,
        l.lockstep_x,
        l.run_wall_s,
        l.lockstep_run_x,
        cell(&r.lockstep_exchange_vs_floor, 0),
        l.sim_wall_s,
        l.sim_x,
        if l.digests_equal { "equal" } else { "DIFFER" }
    )
}
