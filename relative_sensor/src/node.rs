//! The `relative_sensor` process side: woken by each truth sample (iceoryx2), feeds the newest
//! one to the [`Sensor`] task and publishes every served robot's neighbour set; measures the
//! wake-up latency and CPU, and writes the statistics.

use std::sync::atomic::Ordering;

use anyhow::Context;
use swarm_runtime::ipc;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::protocol;
use swarm_runtime::protocol::ChildArgs;
use swarm_runtime::report;
use swarm_runtime::report::latency::{ProcessLatency, WakeJitter};
use swarm_runtime::report::stats::{NodeStats, SensorStats};
use swarm_runtime::report::ProcessStats;

use crate::task::Sensor;

/// Runs the sensor process until the stop signal (launcher or Ctrl-C).
pub fn run(args: &ChildArgs) -> anyhow::Result<()> {
    args.apply_realtime("relative_sensor")?; // before any thread: every thread inherits it
    let stop = ipc::install_stop_handler()?;
    let sc = Scenario::load(&args.scenario)?;
    sc.prepare()?;
    let n = sc.robots;
    let cfg = args.ipc_config()?;
    let node = ipc::create_node(&cfg, "relative_sensor")?;
    let truth_sub = ipc::truth_subscriber(&node)?;
    let mut sensor = Sensor::new(&sc, args.stepping);
    // robots whose neighbours are external are skipped (the outside sensor owns their service)
    let pubs = (0..n)
        .map(|i| sensor.serves(i).then(|| ipc::neighbors_publisher(&node, i)).transpose())
        .collect::<Result<Vec<_>, _>>()?;

    // told to connect (before the start): every port to its peers, so that the first truth
    // sample costs no set-up
    let mut connect = || -> Result<(), String> {
        truth_sub.connect().map_err(|e| e.to_string())?;
        pubs.iter().flatten().try_for_each(|p| p.connect()).map_err(|e| e.to_string())
    };
    protocol::ready_and_wait_start_armed(args, ipc::monotonic_ns, &mut connect)?;
    let _inbox = (!args.standalone).then(protocol::ControlInbox::spawn);
    let loop_cpu = report::cpu_times();
    let started = ipc::monotonic_ns();
    let mut stats = ProcessStats::new("relative_sensor", NodeStats::Sensor(SensorStats::default()));
    let (mut lat_sum, mut lat_max) = (0u64, 0u64);
    let mut skipped = 0u64;
    // wake − truth publish time, late after one physics step (swarm_runtime::report::latency)
    let mut wake = WakeJitter::new(sc.timing.dt_ns());
    while !stop.load(Ordering::SeqCst) {
        // sleep until a truth sample is announced (or check the stop flag every STOP_POLL)
        truth_sub.wait(ipc::STOP_POLL)?;
        let woke = ipc::monotonic_ns();
        let mut newest = None;
        let got = truth_sub.drain(|t| newest = Some(t.header))?;
        let Some(h) = newest else {
            // idle (lock-step: the world waits at a tick): a program that subscribed to a
            // neighbours service after its sample went out gets it now (the start rule)
            for p in pubs.iter().flatten() {
                p.serve_late_subscribers()?;
            }
            continue;
        };
        if !sensor.accepts(h.sample_time_ns) {
            continue;
        }
        skipped += got.saturating_sub(1) as u64;
        stats.received += got as u64;
        let truth = truth_sub.last_ref().expect("just received");
        let lat = wake.woke(h.publish_time_ns, woke);
        lat_sum += lat;
        lat_max = lat_max.max(lat);
        let table = &truth.robots[..(truth.count as usize).min(n)];
        // neighbours go out for every truth sample; the agents are woken at their control ticks
        let notify = sensor.is_control_tick(h.sample_time_ns);
        let mut failed = None;
        sensor.tick(h.sample_time_ns, table, |i, nb| {
            if failed.is_some() {
                return;
            }
            let p = pubs[i].as_ref().expect("the sensor only senses served robots");
            match p.publish_with(*nb, notify) {
                Ok(_) => stats.published += 1,
                Err(e) => failed = Some(anyhow::Error::new(e).context(format!("publishing robot {i}'s neighbours"))),
            }
        });
        if let Some(e) = failed {
            return Err(e);
        }
        stats.loops += 1;
    }
    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    if stats.loops > 0 {
        stats.jitter_mean_us = lat_sum as f64 / stats.loops as f64 * 1e-3;
        stats.jitter_max_us = lat_max as f64 * 1e-3;
    }
    stats.faults = *sensor.counters();
    let loop_cpu_s = report::cpu_since(loop_cpu);
    stats.node = NodeStats::Sensor(SensorStats { truth_samples_skipped: skipped, loop_cpu_s });
    stats.deadline_misses = wake.misses;
    ProcessLatency::new("relative_sensor", &wake.hist, wake.misses).write(&args.run_dir)?;
    stats.finish(wall);
    stats.write(&args.stats_path("relative_sensor")).context("cannot write statistics")?;
    Ok(())
}
