//! The `robot_agent --robot i` process: robot i's controller at the control period (20 ms).
//! Reads its newest odometry and neighbour set, publishes a command that names the inputs it
//! used (sequence numbers, sample and publish times) and its compute time; idles once its robot
//! has passed the finishing line.

use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

use swarm_robot_agent::{control_tick, Controller};
use swarm_runtime::faults::Windows;
use swarm_runtime::ipc::{self, LatePolicy, Pacer};
use swarm_runtime::latency::{ProcessLatency, WakeJitter};
use swarm_runtime::launch::{self, ChildArgs, ProcessStats};
use swarm_runtime::msg::{Command, Header, Neighbors, Odometry, FLAG_ACTIVE, FLAG_NO_COMMAND};
use swarm_runtime::scenario::Scenario;

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if launch::wants_help(&argv) {
        println!("{}", ChildArgs::usage("robot_agent", true));
        return ExitCode::SUCCESS;
    }
    let args = match ChildArgs::parse(argv, true) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("robot_agent: {e}\n{}", ChildArgs::usage("robot_agent", true));
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("robot_agent {}: error: {e}", args.robot.unwrap_or(0));
            ExitCode::FAILURE
        }
    }
}

fn run(args: &ChildArgs) -> Result<(), String> {
    let stop = ipc::install_stop_handler().map_err(|e| e.to_string())?;
    let i = args.robot.expect("parse requires --robot");
    let sc = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    let prep = sc.prepare().map_err(|e| e.to_string())?;
    if i >= sc.robots {
        return Err(format!("--robot {i} is out of range: the scenario has {} robots (0..{})", sc.robots, sc.robots));
    }
    let name = format!("robot_agent-{i}");
    let cfg = ipc::domain_config(&args.domain).map_err(|e| e.to_string())?;
    let node = ipc::create_node(&cfg, &name).map_err(|e| e.to_string())?;
    let odom_sub = ipc::odometry_subscriber(&node, i).map_err(|e| e.to_string())?;
    let nbr_sub = ipc::neighbors_subscriber(&node, i).map_err(|e| e.to_string())?;
    let cmd_pub = ipc::command_publisher(&node, i).map_err(|e| e.to_string())?;

    let t0 = launch::ready_and_wait_start(args, ipc::monotonic_ns)?;
    let _inbox = (!args.standalone).then(launch::ControlInbox::spawn);
    let loop_cpu = launch::cpu_times();
    // injected stalls: the agent computes and sends nothing during them
    let mut stalls = Windows::agent_stalls(&sc.faults, sc.robots);
    let mut events = Vec::new();
    let mut stalled_ticks = 0u64;
    let sensor_delay_ns = (sc.faults.sensor_delay_s * 1e9).round() as u64;
    let period_ns = (sc.timing.control_period_s * 1e9).round() as u64;
    let dt_ns = sc.timing.dt_ns();
    let mut ctrl = Controller::new(sc.controller, sc.timing.control_period_s);
    let mut stats = ProcessStats { name: name.clone(), ..Default::default() };
    let started = ipc::monotonic_ns();
    let mut last_tick_t: Option<u64> = None;
    let (mut compute_sum, mut compute_max) = (0u64, 0u64);
    let mut idle = false;
    let mut stale = 0u64;
    // loop jitter for latency.json (swarm_runtime::latency: paced wake − grid time in realtime,
    // wake − neighbours' publish time in lockstep)
    let mut wake = WakeJitter::new(period_ns);

    // One control step from the newest inputs; returns false when there is nothing to do.
    let mut act = |odom: &Odometry, nbrs: &Neighbors, stats: &mut ProcessStats| -> Result<(), String> {
        let active = odom.flags & FLAG_ACTIVE != 0;
        if !active {
            idle = true;
            return Ok(());
        }
        let begin = ipc::monotonic_ns();
        let out = control_tick(&mut ctrl, &prep.tube, odom.p_hat.into(), odom.v_hat.into(), nbrs.valid(), active);
        let compute = ipc::monotonic_ns() - begin;
        compute_sum += compute;
        compute_max = compute_max.max(compute);
        let cmd = Command {
            header: Header { sample_time_ns: odom.header.sample_time_ns, ..Default::default() },
            a_c: [out.a_c.x, out.a_c.y],
            v_c: [out.v_c.x, out.v_c.y],
            odom_seq: odom.header.seq,
            odom_sample_time_ns: odom.header.sample_time_ns,
            odom_publish_time_ns: odom.header.publish_time_ns,
            nbr_seq: nbrs.header.seq,
            nbr_sample_time_ns: nbrs.header.sample_time_ns,
            nbr_publish_time_ns: nbrs.header.publish_time_ns,
            compute_ns: compute,
            flags: 0,
            _pad: 0,
        };
        cmd_pub.publish_with(cmd, true).map_err(|e| e.to_string())?;
        stats.published += 1;
        Ok(())
    };

    if args.lockstep {
        // Event driven: the sensor's wake-up for tick t (with or without new neighbours: a
        // dropped sample still wakes us) says tick t is ready; t is the odometry's, which the
        // world publishes before the truth the sensor works from. Act once per control period.
        let mut signalled = false;
        while !stop.load(Ordering::SeqCst) {
            signalled |= nbr_sub.wait(Duration::from_millis(100)).map_err(|e| e.to_string())?;
            if !signalled {
                continue;
            }
            let woke = ipc::monotonic_ns();
            signalled = false;
            let Some(od) = odom_latest(&odom_sub)? else { continue };
            let t = od.header.sample_time_ns;
            if last_tick_t.is_some_and(|l| t / period_ns <= l / period_ns) {
                continue;
            }
            let fresh = nbr_sub.latest().map_err(|e| e.to_string())?;
            match &fresh {
                Some(nb) => wake.woke(nb.header.publish_time_ns, woke),
                None => {
                    stale += 1;
                    0
                }
            };
            let nb = fresh.or(nbr_sub.last()).unwrap_or_default();
            stats.received += 1 + fresh.is_some() as u64;
            last_tick_t = Some(t);
            if od.flags & FLAG_ACTIVE != 0 && stalls.observe(i, t, &mut events) {
                stalled_ticks += 1;
                // tell the world there is no command for this tick (it keeps ageing the old one)
                let none = Command {
                    header: Header { sample_time_ns: t, ..Default::default() },
                    flags: FLAG_NO_COMMAND,
                    ..Default::default()
                };
                cmd_pub.publish_with(none, true).map_err(|e| e.to_string())?;
                continue;
            }
            act(&od, &nb, &mut stats)?;
            stats.loops += 1;
        }
    } else {
        let mut pacer =
            Pacer::new(t0, Duration::from_nanos(period_ns)).map_err(|e| e.to_string())?.with_policy(LatePolicy::Skip);
        let mut jitter_sum = 0u64;
        // the world's last step is total_steps − 1: a tick at or past the end has no step to act
        // on, so the agent idles there until the launcher stops it
        let end_ns = sc.total_steps() * dt_ns;
        while let Some(tick) = pacer.wait_next() {
            if tick.index * period_ns >= end_ns {
                continue;
            }
            jitter_sum += tick.jitter_ns;
            wake.hist.record_ns(tick.jitter_ns);
            // the world publishes step k·T at this wake-up; wait (≤ 2 physics steps) for the
            // neighbours computed from it, then act on the newest inputs
            let t = tick.index * period_ns;
            if stalls.observe(i, t, &mut events) {
                stalled_ticks += 1;
                continue;
            }
            // with an added sensor delay the newest neighbours are those of t − delay
            let w = ipc::wait_for_sample_time(
                &[&nbr_sub],
                t.saturating_sub(sensor_delay_ns),
                Duration::from_nanos(2 * dt_ns),
            )
            .map_err(|e| e.to_string())?;
            if w.stopped {
                break;
            }
            if w.timed_out {
                stale += 1;
            }
            let (Some(nb), Some(od)) = (nbr_sub.last(), odom_latest(&odom_sub)?) else { continue };
            stats.received += 2;
            act(&od, &nb, &mut stats)?;
            stats.loops += 1;
        }
        stats.deadline_misses = pacer.misses();
        wake.misses = pacer.misses();
        stats.late = pacer.late();
        stats.jitter_max_us = pacer.max_jitter_ns() as f64 * 1e-3;
        if pacer.ticks() > 0 {
            stats.jitter_mean_us = jitter_sum as f64 / pacer.ticks() as f64 * 1e-3;
        }
        stats.extra.insert("skipped_ticks".into(), pacer.skipped() as f64);
    }
    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    if stats.published > 0 {
        stats.extra.insert("compute_mean_us".into(), compute_sum as f64 / stats.published as f64 * 1e-3);
    }
    stats.extra.insert("compute_max_us".into(), compute_max as f64 * 1e-3);
    stats.extra.insert("stale_inputs".into(), stale as f64);
    stats.extra.insert("idle_at_end".into(), idle as u8 as f64);
    stats.faults.agent_stalled_ticks = stalled_ticks;
    stats.events = events;
    ProcessLatency::new(&name, &wake.hist, wake.misses).write(&args.run_dir)?;
    stats.extra.insert("loop_cpu_s".into(), launch::cpu_since(loop_cpu));
    stats.finish(wall);
    stats.write(&args.stats_path(&name)).map_err(|e| format!("cannot write statistics: {e}"))?;
    Ok(())
}

fn odom_latest(sub: &ipc::TopicSubscriber<Odometry>) -> Result<Option<Odometry>, String> {
    Ok(sub.latest().map_err(|e| e.to_string())?.or(sub.last()))
}
