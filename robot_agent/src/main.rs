//! The `robot_agent --robot i` process: robot i's controller at the control period (20 ms).
//! Reads its newest odometry and neighbour set, publishes a command that names the inputs it
//! used (sequence numbers, sample and publish times) and its compute time; idles once its robot
//! has passed the finishing line.

use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

use swarm_robot_agent::inputs::{self, Decision, Input, StreamGuard, StreamState};
use swarm_robot_agent::{control_tick, Controller};
use swarm_runtime::faults::Windows;
use swarm_runtime::ipc::{self, LatePolicy, Pacer};
use swarm_runtime::latency::{ProcessLatency, WakeJitter};
use swarm_runtime::launch::{self, ChildArgs, ProcessStats};
use swarm_runtime::msg::{
    Command, Header, Neighbors, Odometry, FLAG_ACTIVE, FLAG_FALLBACK_BRAKE, FLAG_FALLBACK_HOLD, FLAG_NO_COMMAND,
};
use swarm_runtime::scenario::{RobotTopic, Scenario};

/// Lock-step: the wait for a simulated stream, which always comes (the world is the clock;
/// the wait still ends on a stop request).
const NO_DEADLINE: Duration = Duration::from_secs(24 * 3600);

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
    // injected faults (scenario [faults]): stalls of this agent, and the simulated sensor's
    // delay (a delayed sample carries the sample time t − delay; in lock-step a dropped one comes
    // as a placeholder)
    let mut stalls = Windows::agent_stalls(&sc.faults, sc.robots);
    let mut events = Vec::new();
    let mut stalled_ticks = 0u64;
    let nbr_delay =
        if sc.is_external(RobotTopic::Neighbors, i) { 0 } else { (sc.faults.sensor_delay_s * 1e9).round() as u64 };
    // the newest tick the neighbours stream has passed (a sample of t − delay, or a placeholder)
    let mut nbr_tick: Option<u64> = None;
    let period_ns = (sc.timing.control_period_s * 1e9).round() as u64;
    let dt_ns = sc.timing.dt_ns();
    let k_v = sc.controller.k_v;
    let mut ctrl = Controller::new(sc.controller, sc.timing.control_period_s);
    let mut stats = ProcessStats { name: name.clone(), ..Default::default() };
    let started = ipc::monotonic_ns();
    let mut last_tick_t: Option<u64> = None;
    let (mut compute_sum, mut compute_max) = (0u64, 0u64);
    let mut idle = false;
    // every received sample is validated; the guards keep the newest valid one (inputs.rs)
    let mut og = StreamGuard::<Odometry>::new(i);
    let mut ng = StreamGuard::<Neighbors>::new(i);
    let (mut brakes, mut holds) = (0u64, 0u64);
    // loop jitter for latency.json (swarm_runtime::latency: paced wake − grid time in realtime,
    // wake − neighbours' publish time in lockstep)
    let mut wake = WakeJitter::new(period_ns);

    // One control tick at time t: the controller on the newest valid inputs, or the fallback.
    let mut act = |t: u64,
                   lockstep: bool,
                   og: &mut StreamGuard<Odometry>,
                   ng: &mut StreamGuard<Neighbors>,
                   stats: &mut ProcessStats|
     -> Result<(), String> {
        let need = lockstep.then_some(t);
        let (os, ns) = (og.end_tick(t, need), ng.end_tick(t, need.map(|t| t.saturating_sub(nbr_delay))));
        if !lockstep && (os == StreamState::Missing || ns == StreamState::Missing) {
            // realtime start-up: nothing arrived yet on a stream (for less than the silence
            // deadline); no command, the world holds zero
            return Ok(());
        }
        let decision = inputs::decide(os, ns);
        let (od, nb) = (og.newest().copied().unwrap_or_default(), ng.newest().copied().unwrap_or_default());
        let active = od.flags & FLAG_ACTIVE != 0;
        if decision != Decision::Hold && !active {
            idle = true;
            return Ok(());
        }
        let begin = ipc::monotonic_ns();
        let (out, flags) = match decision {
            Decision::Control => {
                (control_tick(&mut ctrl, &prep.tube, od.p_hat.into(), od.v_hat.into(), nb.valid(), active), 0)
            }
            Decision::Brake => {
                brakes += 1;
                ctrl.reset();
                (inputs::brake(k_v, od.v_hat.into()), FLAG_FALLBACK_BRAKE)
            }
            Decision::Hold => {
                holds += 1;
                ctrl.reset();
                (inputs::hold(), FLAG_FALLBACK_HOLD)
            }
        };
        let compute = ipc::monotonic_ns() - begin;
        compute_sum += compute;
        compute_max = compute_max.max(compute);
        // lock-step: the world waits for the command of tick t; realtime: stamped with the
        // odometry it was computed from
        let sample_time = if lockstep || decision == Decision::Hold { t } else { od.header.sample_time_ns };
        let cmd = Command {
            header: Header { sample_time_ns: sample_time, ..Default::default() },
            a_c: [out.a_c.x, out.a_c.y],
            v_c: [out.v_c.x, out.v_c.y],
            odom_seq: od.header.seq,
            odom_sample_time_ns: od.header.sample_time_ns,
            odom_publish_time_ns: od.header.publish_time_ns,
            nbr_seq: nb.header.seq,
            nbr_sample_time_ns: nb.header.sample_time_ns,
            nbr_publish_time_ns: nb.header.publish_time_ns,
            compute_ns: compute,
            flags,
            _pad: 0,
        };
        cmd_pub.publish_with(cmd, true).map_err(|e| e.to_string())?;
        stats.published += 1;
        Ok(())
    };

    if args.lockstep {
        // Event driven: a control tick starts when either stream brings a valid sample of a new
        // tick time t; then the other stream gets until the timeout to bring its sample of t.
        let listeners = [odom_sub.listener(), nbr_sub.listener()];
        // external streams (a real sensor may die) get a wall-clock deadline; simulated ones none
        let timeout = Duration::from_secs_f64(sc.timing.lockstep_input_timeout_s);
        let deadline = |s| if sc.is_external(s, i) { Some(timeout) } else { None };
        while !stop.load(Ordering::SeqCst) {
            ipc::wait_any(&listeners, Duration::from_millis(100)).map_err(|e| e.to_string())?;
            let woke = ipc::monotonic_ns();
            stats.received +=
                ingest(&odom_sub, &mut og)? + ingest_neighbors(&nbr_sub, &mut ng, &mut nbr_tick, nbr_delay)?;
            let is_new = |t: &u64| t.is_multiple_of(period_ns) && last_tick_t.is_none_or(|l| *t > l);
            let Some(t) = [og.newest_time(), ng.newest_time()].into_iter().flatten().filter(is_new).max() else {
                continue;
            };
            let (n_o, stop_o) = wait_stream(&odom_sub, &mut og, t, deadline(RobotTopic::Odometry))?;
            let t_n = t.saturating_sub(nbr_delay);
            let (n_n, stop_n) =
                wait_neighbors(&nbr_sub, &mut ng, &mut nbr_tick, nbr_delay, t, deadline(RobotTopic::Neighbors))?;
            stats.received += n_o + n_n;
            if stop_o || stop_n {
                break;
            }
            if let Some(nb) = ng.newest().filter(|n| n.header.sample_time_ns == t_n) {
                wake.woke(nb.header.publish_time_ns, woke);
            }
            last_tick_t = Some(t);
            let active = og.newest().is_some_and(|o| o.flags & FLAG_ACTIVE != 0);
            if active && stalls.observe(i, t, &mut events) {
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
            act(t, true, &mut og, &mut ng, &mut stats)?;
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
            // neighbours computed from it, then act on the newest valid inputs
            let t = tick.index * period_ns;
            if stalls.observe(i, t, &mut events) {
                stalled_ticks += 1;
                continue;
            }
            // with an added sensor delay the newest neighbours are those of t − delay
            let t_n = t.saturating_sub(nbr_delay);
            let mut got = 0;
            let w = ipc::wait_until_all(&[nbr_sub.listener()], Duration::from_nanos(2 * dt_ns), |_| {
                got += ingest_neighbors(&nbr_sub, &mut ng, &mut nbr_tick, nbr_delay)
                    .map_err(|e| ipc::IpcError::new(ipc::IpcErrorKind::Receive, e))?;
                Ok(ng.has_time(t_n) || ng.rejected_since_tick())
            })
            .map_err(|e| e.to_string())?;
            if w.stopped {
                break;
            }
            stats.received += got + ingest(&odom_sub, &mut og)?;
            act(t, false, &mut og, &mut ng, &mut stats)?;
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
    stats.extra.insert("stale_inputs".into(), (og.stale_ticks + ng.stale_ticks) as f64);
    stats.extra.insert("fallback_brake_ticks".into(), brakes as f64);
    stats.extra.insert("fallback_hold_ticks".into(), holds as f64);
    og.write_stats(&mut stats.extra);
    ng.write_stats(&mut stats.extra);
    ProcessLatency::new(&name, &wake.hist, wake.misses).write(&args.run_dir)?;
    stats.extra.insert("loop_cpu_s".into(), launch::cpu_since(loop_cpu));
    stats.extra.insert("idle_at_end".into(), idle as u8 as f64);
    stats.faults.agent_stalled_ticks = stalled_ticks;
    stats.events = events;
    stats.finish(wall);
    stats.write(&args.stats_path(&name)).map_err(|e| format!("cannot write statistics: {e}"))?;
    Ok(())
}

/// Offers every newly received sample of `sub` to its guard; returns how many there were.
fn ingest<T: Input>(sub: &ipc::TopicSubscriber<T>, guard: &mut StreamGuard<T>) -> Result<u64, String> {
    let n = sub
        .drain(|s| {
            let _ = guard.offer(s);
        })
        .map_err(|e| e.to_string())?;
    Ok(n as u64)
}

/// [`ingest`] for the neighbours: a lock-step placeholder (the simulated sensor dropped the
/// sample) is not offered to the guard; either kind advances `tick`, the newest tick the stream
/// has passed (a sample of sample time s stands for tick s + `delay`).
fn ingest_neighbors(
    sub: &ipc::TopicSubscriber<Neighbors>,
    guard: &mut StreamGuard<Neighbors>,
    tick: &mut Option<u64>,
    delay: u64,
) -> Result<u64, String> {
    let n = sub
        .drain(|s| {
            let t = if s.is_placeholder() {
                s.header.sample_time_ns
            } else {
                let _ = guard.offer(s);
                s.header.sample_time_ns.saturating_add(delay)
            };
            *tick = Some(tick.map_or(t, |k| k.max(t)));
        })
        .map_err(|e| e.to_string())?;
    Ok(n as u64)
}

/// Lock-step: [`wait_stream`] for the neighbours: until the stream has passed tick `t` (a sample
/// or a placeholder) or brought a rejected sample.
fn wait_neighbors(
    sub: &ipc::TopicSubscriber<Neighbors>,
    guard: &mut StreamGuard<Neighbors>,
    tick: &mut Option<u64>,
    delay: u64,
    t: u64,
    deadline: Option<Duration>,
) -> Result<(u64, bool), String> {
    let timeout = deadline.unwrap_or(NO_DEADLINE);
    let mut got = 0;
    let w = ipc::wait_until_all(&[sub.listener()], timeout, |_| {
        got +=
            ingest_neighbors(sub, guard, tick, delay).map_err(|e| ipc::IpcError::new(ipc::IpcErrorKind::Receive, e))?;
        Ok(tick.is_some_and(|k| k >= t) || guard.rejected_since_tick())
    })
    .map_err(|e| e.to_string())?;
    Ok((got, w.stopped))
}

/// Lock-step: waits until `guard`'s stream brings a sample of tick time `t` (or a rejected one),
/// for at most `deadline` (`None`: until it comes; a silent stream gets the full deadline too,
/// so a slow publisher is never skipped for being slow). Returns the samples received and
/// whether a stop was requested meanwhile.
fn wait_stream<T: Input>(
    sub: &ipc::TopicSubscriber<T>,
    guard: &mut StreamGuard<T>,
    t: u64,
    deadline: Option<Duration>,
) -> Result<(u64, bool), String> {
    let timeout = deadline.unwrap_or(NO_DEADLINE);
    let mut got = 0;
    let w = ipc::wait_until_all(&[sub.listener()], timeout, |_| {
        got += ingest(sub, guard).map_err(|e| ipc::IpcError::new(ipc::IpcErrorKind::Receive, e))?;
        Ok(guard.has_time(t) || guard.rejected_since_tick())
    })
    .map_err(|e| e.to_string())?;
    Ok((got, w.stopped))
}
