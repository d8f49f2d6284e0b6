//! The `relative_sensor` process: woken by each truth sample, publishes every robot's
//! neighbour set (exact relative states within r_d, nearest first).

use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

use swarm_relative_sensor::sense_faulty;
use swarm_runtime::faults::SensorFaults;
use swarm_runtime::ipc;
use swarm_runtime::latency::{ProcessLatency, WakeJitter};
use swarm_runtime::launch::{self, ChildArgs, ProcessStats};
use swarm_runtime::msg::{Header, Neighbors};
use swarm_runtime::scenario::{RobotTopic, Scenario};

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if launch::wants_help(&argv) {
        println!("{}", ChildArgs::usage("relative_sensor", false));
        return ExitCode::SUCCESS;
    }
    let args = match ChildArgs::parse(argv, false) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("relative_sensor: {e}\n{}", ChildArgs::usage("relative_sensor", false));
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("relative_sensor: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &ChildArgs) -> Result<(), String> {
    let stop = ipc::install_stop_handler().map_err(|e| e.to_string())?;
    let sc = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    sc.prepare().map_err(|e| e.to_string())?;
    let n = sc.robots;
    let r_d = sc.controller.r_d;
    let control_period_ns = sc.timing.dt_ns() * sc.timing.control_every();
    let end_ns = sc.total_steps() * sc.timing.dt_ns();
    let cfg = ipc::domain_config(&args.domain).map_err(|e| e.to_string())?;
    let node = ipc::create_node(&cfg, "relative_sensor").map_err(|e| e.to_string())?;
    let truth_sub = ipc::truth_subscriber(&node).map_err(|e| e.to_string())?;
    // robots whose neighbours are external are skipped (the outside sensor owns their service)
    let pubs = (0..n)
        .map(|i| (!sc.is_external(RobotTopic::Neighbors, i)).then(|| ipc::neighbors_publisher(&node, i)).transpose())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;

    launch::ready_and_wait_start(args, ipc::monotonic_ns)?;
    let _inbox = (!args.standalone).then(launch::ControlInbox::spawn);
    let loop_cpu = launch::cpu_times();
    let mut faults = SensorFaults::new(&sc.faults, sc.seed, &sc.timing);
    let started = ipc::monotonic_ns();
    let mut stats = ProcessStats { name: "relative_sensor".into(), ..Default::default() };
    let mut scratch = Vec::with_capacity(n);
    let mut out = Neighbors::default();
    let mut last_t: Option<u64> = None;
    let (mut lat_sum, mut lat_max) = (0u64, 0u64);
    let mut skipped = 0u64;
    // wake − truth publish time, late after one physics step (swarm_runtime::latency)
    let mut wake = WakeJitter::new(sc.timing.dt_ns());
    while !stop.load(Ordering::SeqCst) {
        // sleep until a truth sample is announced (or check the stop flag every 100 ms)
        truth_sub.wait(Duration::from_millis(100)).map_err(|e| e.to_string())?;
        let woke = ipc::monotonic_ns();
        let mut newest = None;
        let got = truth_sub
            .drain(|t| {
                newest = Some(t.header);
            })
            .map_err(|e| e.to_string())?;
        let Some(h) = newest else { continue };
        // lockstep: only control ticks before the end count (a timed-out wait may find a sample
        // in between, or the world's final state, on which no agent acts)
        let off_tick = h.sample_time_ns % control_period_ns != 0 || h.sample_time_ns >= end_ns;
        if last_t.is_some_and(|t| h.sample_time_ns <= t) || (args.lockstep && off_tick) {
            continue;
        }
        skipped += got.saturating_sub(1) as u64;
        stats.received += got as u64;
        let truth = truth_sub.last().expect("just received");
        let lat = wake.woke(h.publish_time_ns, woke);
        lat_sum += lat;
        lat_max = lat_max.max(lat);
        let count = (truth.count as usize).min(n);
        let table = &truth.robots[..count];
        let source_t = faults.push_truth(h.sample_time_ns, table);
        // neighbours go out for every truth sample; the agents are woken at their control ticks
        let notify = h.sample_time_ns % control_period_ns == 0;
        for (i, p) in pubs.iter().enumerate().take(count).filter_map(|(i, p)| p.as_ref().map(|p| (i, p))) {
            if !sense_faulty(&mut faults, table, i, h.sample_time_ns, r_d, &mut scratch, &mut out) {
                // dropped or not due yet: lock-step sends a placeholder, so that the agent knows
                // this tick has passed (and the world waits for the sensor at every tick)
                if args.lockstep {
                    p.publish_with(Neighbors::placeholder(h.sample_time_ns), notify).map_err(|e| e.to_string())?;
                    stats.published += 1;
                }
                continue;
            }
            out.header = Header { sample_time_ns: source_t.unwrap_or(h.sample_time_ns), ..Default::default() };
            p.publish_with(out, notify).map_err(|e| e.to_string())?;
            stats.published += 1;
        }
        last_t = Some(h.sample_time_ns);
        stats.loops += 1;
    }
    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    if stats.loops > 0 {
        stats.jitter_mean_us = lat_sum as f64 / stats.loops as f64 * 1e-3;
        stats.jitter_max_us = lat_max as f64 * 1e-3;
    }
    stats.extra.insert("truth_samples_skipped".into(), skipped as f64);
    stats.faults = *faults.counters();
    stats.extra.insert("loop_cpu_s".into(), launch::cpu_since(loop_cpu));
    stats.deadline_misses = wake.misses;
    ProcessLatency::new("relative_sensor", &wake.hist, wake.misses).write(&args.run_dir)?;
    stats.finish(wall);
    stats.write(&args.stats_path("relative_sensor")).map_err(|e| format!("cannot write statistics: {e}"))?;
    Ok(())
}
