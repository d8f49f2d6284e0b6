//! The `world` process: plant and drift at the physics step (1 ms), paced by absolute deadlines
//! (realtime) or as fast as the agents answer (lockstep). Publishes truth and every robot's
//! odometry each step, applies the newest command of each robot (zero-order hold), computes
//! the run's metrics and writes `summary.json`.

use std::process::ExitCode;
use std::time::Duration;

use swarm_runtime::ipc::{self, Pacer};
use swarm_runtime::latency::{ActuationLog, Histogram, ProcessLatency};
use swarm_runtime::launch::{self, ChildArgs, ProcessStats};
use swarm_runtime::metrics::Metrics;
use swarm_runtime::msg::{Command, Header, Odometry, RobotTruth, Truth, FLAG_ACTIVE, SOURCE_SWARM};
use swarm_runtime::scenario::{RobotTopic, Scenario};
use swarm_world::{DeferredMetrics, World};

fn main() -> ExitCode {
    let args = match ChildArgs::parse(std::env::args().skip(1), false) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("world: {e}\n{}", ChildArgs::usage("world", false));
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("world: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &ChildArgs) -> Result<(), String> {
    let stop = ipc::install_stop_handler().map_err(|e| e.to_string())?;
    let sc = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    let prep = sc.prepare().map_err(|e| e.to_string())?;
    let n = sc.robots;
    let cfg = ipc::domain_config(&args.domain).map_err(|e| e.to_string())?;
    let node = ipc::create_node(&cfg, "world").map_err(|e| e.to_string())?;
    let truth_pub = ipc::truth_publisher(&node).map_err(|e| e.to_string())?;
    // robots whose odometry is external get none from the world (the outside publisher owns it)
    let odom_pubs = (0..n)
        .map(|i| (!sc.is_external(RobotTopic::Odometry, i)).then(|| ipc::odometry_publisher(&node, i)).transpose())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    let cmd_subs =
        (0..n).map(|i| ipc::command_subscriber(&node, i)).collect::<Result<Vec<_>, _>>().map_err(|e| e.to_string())?;
    let mut gate = ipc::RecorderGate::create(&node, sc.timing.dt_ns()).map_err(|e| e.to_string())?;

    let t0 = launch::ready_and_wait_start(args, ipc::monotonic_ns)?;
    let loop_cpu = launch::cpu_times();
    let mode = if args.lockstep { "lockstep" } else { "realtime" };
    // lockstep: a recorder (if one started with us) must receive every sample
    let recording = args.lockstep && gate.detect();
    let mut last_truth_ns = None;
    let mut world = World::new(&prep);
    // lockstep observes the metrics of the steps between two ticks while it waits for commands
    let mut metrics = DeferredMetrics::new(Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, false), n);
    let mut table = vec![RobotTruth::default(); n];
    let mut truth = Truth { count: n as u32, ..Default::default() };
    let mut last_cmd_seq: Vec<Option<u64>> = vec![None; n];
    let mut from = vec![0u64; n];
    let mut stats = ProcessStats { name: "world".into(), ..Default::default() };
    let dt = Duration::from_nanos(sc.timing.dt_ns());
    let mut pacer = if args.lockstep { None } else { Some(Pacer::new(t0, dt).map_err(|e| e.to_string())?) };
    let total = sc.total_steps();
    // how long lockstep waits for an agent's command before giving up (scenario.rs)
    let command_timeout = sc.timing.lockstep_command_timeout();
    let started = ipc::monotonic_ns();
    let mut jitter_sum = 0u64;
    let mut stopped_early = false;
    // latency figures (swarm_runtime::latency): step clock, applied commands, loop jitter
    let mut actuation = ActuationLog::new(n, sc.timing.dt_ns(), Some(&args.run_dir.join("applied_commands.csv")))?;
    let mut jitter = Histogram::new();

    while world.step() < total && world.active_count() > 0 {
        if let Some(p) = pacer.as_mut() {
            match p.wait_next() {
                Some(tick) => {
                    jitter_sum += tick.jitter_ns;
                    jitter.record_ns(tick.jitter_ns);
                }
                None => {
                    stopped_early = true;
                    break;
                }
            }
        } else if stop.load(std::sync::atomic::Ordering::SeqCst) {
            stopped_early = true;
            break;
        }
        // 1. noise
        world.begin_step();
        let t_ns = world.time_ns();
        let control_tick = world.is_control_tick();
        // Wake-ups: the relative sensor is woken by every truth sample in realtime (only at
        // control ticks in lockstep, where nobody needs the steps between); odometry readers
        // (the agents) only at control ticks, the rate they run at. Data goes out every step.
        let notify_truth = !args.lockstep || control_tick;
        let notify_odom = control_tick;
        actuation.step_published(world.step(), ipc::monotonic_ns());
        // 2. publish odometry(t) then truth(t) (odometry first: an agent woken by its
        //    neighbours, which are computed from the truth, finds its odometry already there)
        for (i, p) in odom_pubs.iter().enumerate().filter_map(|(i, p)| p.as_ref().map(|p| (i, p))) {
            let (p_hat, v_hat) = world.odometry(i);
            let r = &world.robots()[i];
            let odom = Odometry {
                header: Header { sample_time_ns: t_ns, ..Default::default() },
                p_hat: [p_hat.x, p_hat.y],
                v_hat: [v_hat.x, v_hat.y],
                flags: if r.active { FLAG_ACTIVE } else { 0 },
                _pad: 0,
            };
            p.publish_with(odom, notify_odom).map_err(|e| e.to_string())?;
            stats.published += 1;
        }
        world.truth_table(&mut table);
        truth.header = Header { sample_time_ns: t_ns, source: SOURCE_SWARM, ..Default::default() };
        truth.robots[..n].copy_from_slice(&table);
        truth_pub.publish_with(truth, notify_truth).map_err(|e| e.to_string())?;
        stats.published += 1;
        last_truth_ns = Some(t_ns);
        if args.lockstep && control_tick {
            // observe the metrics of the steps since the last tick while the others work
            metrics.flush(&prep.tube);
        }
        if recording && gate.sync(t_ns, control_tick).map_err(|e| e.to_string())? == ipc::GateSync::Stopped {
            stopped_early = true;
            break;
        }

        if args.lockstep && control_tick {
            // the world is the clock: every active agent's command for this tick must be in
            let active: Vec<usize> = (0..n).filter(|&i| world.robots()[i].active).collect();
            let subs: Vec<_> = active.iter().map(|&i| &cmd_subs[i]).collect();
            let w = ipc::wait_for_sample_time(&subs, t_ns, command_timeout).map_err(|e| e.to_string())?;
            if w.stopped {
                stopped_early = true;
                break;
            }
            if w.timed_out {
                let missing: Vec<String> = w.missing().iter().map(|&k| active[k].to_string()).collect();
                return Err(format!(
                    "lockstep: no command for t = {:.3} s from robot(s) {} within {:?}",
                    t_ns as f64 * 1e-9,
                    missing.join(", "),
                    command_timeout
                ));
            }
            let applied_ns = ipc::monotonic_ns();
            for &i in &active {
                let c: Command = cmd_subs[i].last().expect("waited for it");
                if c.header.sample_time_ns != t_ns {
                    return Err(format!(
                        "lockstep: robot {i} answered t = {} ns for tick t = {t_ns} ns",
                        c.header.sample_time_ns
                    ));
                }
                if last_cmd_seq[i] != Some(c.header.seq) {
                    last_cmd_seq[i] = Some(c.header.seq);
                    stats.received += 1;
                    from[i] += 1;
                    actuation.applied(i, &c, world.step(), applied_ns);
                }
                world.set_command(i, c.a_c.into());
            }
        } else if !args.lockstep {
            // realtime: apply the newest command of each robot as it arrives
            for (i, s) in cmd_subs.iter().enumerate() {
                let mut newest: Option<Command> = None;
                let got = s.drain(|c| newest = Some(*c)).map_err(|e| e.to_string())?;
                stats.received += got as u64;
                from[i] += got as u64;
                if let Some(c) = newest {
                    actuation.applied(i, &c, world.step(), ipc::monotonic_ns());
                    last_cmd_seq[i] = Some(c.header.seq);
                    world.set_command(i, c.a_c.into());
                }
            }
        }
        // 3. integrate
        world.integrate(&prep.tube);
        world.truth_table(&mut table);
        metrics.push(&table);
        if !args.lockstep {
            metrics.flush(&prep.tube);
        }
        stats.loops += 1;
    }

    // The state after the last step goes out too, so that a recording holds every state the
    // metrics observed (no wake-up in lockstep: the recorder is asked directly).
    if last_truth_ns != Some(world.time_ns()) {
        truth.header = Header { sample_time_ns: world.time_ns(), source: SOURCE_SWARM, ..Default::default() };
        truth.robots[..n].copy_from_slice(&table);
        truth_pub.publish_with(truth, !args.lockstep).map_err(|e| e.to_string())?;
        stats.published += 1;
        if recording {
            gate.sync(world.time_ns(), true).map_err(|e| e.to_string())?;
        }
    }
    stats.extra.insert("recorder_waits".into(), gate.waits() as f64);
    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    let summary = metrics.finish(&prep.tube).summary(&sc.name, sc.controller.kind.as_str(), sc.seed, n, mode);
    let path = args.run_dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary).expect("summary serialises"))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    if let Some(p) = &pacer {
        stats.deadline_misses = p.misses();
        stats.late = p.late();
        stats.jitter_max_us = p.max_jitter_ns() as f64 * 1e-3;
        stats.jitter_mean_us = if stats.loops > 0 { jitter_sum as f64 / stats.loops as f64 * 1e-3 } else { 0.0 };
    }
    for (i, c) in from.iter().enumerate() {
        stats.extra.insert(format!("commands_from_{i}"), *c as f64);
        if let Some(seq) = last_cmd_seq[i] {
            stats.extra.insert(format!("last_command_seq_from_{i}"), seq as f64);
        }
    }
    let progress: f64 = world
        .robots()
        .iter()
        .zip(&prep.starts)
        .map(|(r, s0)| prep.tube.project(&r.p).s - prep.tube.project(s0).s)
        .sum::<f64>()
        / n as f64;
    stats.extra.insert("mean_progress_m".into(), progress);
    stats.extra.insert("commands_applied".into(), actuation.applied_counts().iter().sum::<u64>() as f64);
    let mut lat = ProcessLatency::new("world", &jitter, stats.deadline_misses);
    actuation.finish(&mut lat)?;
    lat.write(&args.run_dir)?;
    stats.extra.insert("stopped_early".into(), stopped_early as u8 as f64);
    stats.extra.insert("simulated_s".into(), world.time_ns() as f64 * 1e-9);
    stats.extra.insert("loop_cpu_s".into(), launch::cpu_since(loop_cpu));
    stats.finish(wall);
    stats.write(&args.stats_path("world")).map_err(|e| format!("cannot write statistics: {e}"))?;
    Ok(())
}
