//! The `world` process: plant and drift at the physics step (1 ms), paced by absolute deadlines
//! (realtime) or as fast as the agents answer (lockstep). Publishes truth and every robot's
//! odometry each step, applies the newest command of each robot (zero-order hold), runs the
//! command watchdog (fallback for robots whose commands stopped), computes the run's metrics and
//! writes `summary.json` (and `summary.partial.json` snapshots while it runs).

use std::process::ExitCode;
use std::time::Duration;

use swarm_runtime::faults::{CommandWatchdog, FaultEvent, OdometryFaults};
use swarm_runtime::ipc::{self, Pacer};
use swarm_runtime::latency::{ActuationLog, Histogram, ProcessLatency};
use swarm_runtime::launch::{self, ChildArgs, Control, ControlInbox, FileWriter, ProcessStats};
use swarm_runtime::metrics::Metrics;
use swarm_runtime::msg::{Command, Header, Odometry, RobotTruth, Truth, FLAG_ACTIVE, FLAG_NO_COMMAND, SOURCE_SWARM};
use swarm_runtime::scenario::{RobotTopic, Scenario};
use swarm_world::{DeferredMetrics, World};

/// How often the world saves its results so far (wall time).
const SNAPSHOT_EVERY: Duration = Duration::from_millis(500);

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if launch::wants_help(&argv) {
        println!("{}", ChildArgs::usage("world", false));
        return ExitCode::SUCCESS;
    }
    let args = match ChildArgs::parse(argv, false) {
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

/// Applies a newly received command of robot `i` (unless it says it has none).
fn take_command(world: &mut World, wd: &mut CommandWatchdog, events: &mut Vec<FaultEvent>, i: usize, c: &Command) {
    if c.flags & FLAG_NO_COMMAND != 0 {
        return;
    }
    if wd.command(i, c.header.sample_time_ns, world.time_ns(), events) {
        world.set_command(i, c.a_c.into());
    }
}

/// Handles the launcher's control lines: dead agents are no longer waited for (lockstep).
fn handle_control(
    inbox: Option<&ControlInbox>,
    gone: &mut [bool],
    wd: &mut CommandWatchdog,
    events: &mut Vec<FaultEvent>,
    t_ns: u64,
) {
    let Some(inbox) = inbox else { return };
    while let Some(c) = inbox.try_recv() {
        match c {
            Control::AgentDied { robot, how } if robot < gone.len() => {
                gone[robot] = true;
                wd.agent_died(robot);
                events.push(FaultEvent::at(t_ns, Some(robot), "agent_died", how));
            }
            Control::AgentRestarted { robot } if robot < gone.len() => {
                events.push(FaultEvent::at(t_ns, Some(robot), "agent_restarted", "a new agent process is running"));
            }
            _ => {}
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
    let inbox = (!args.standalone).then(ControlInbox::spawn);
    let loop_cpu = launch::cpu_times();
    let mode = if args.lockstep { "lockstep" } else { "realtime" };
    // lockstep: a recorder (if one started with us) must receive every sample
    let recording = args.lockstep && gate.detect();
    let mut last_truth_ns = None;
    let mut world = World::new(&prep);
    // lockstep observes the metrics of the steps between two ticks while it waits for commands
    let mut metrics = DeferredMetrics::new(Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, false), n);
    let mut wd = CommandWatchdog::new(&sc.watchdog, &sc.timing, sc.controller.k_v, n);
    let mut odo_faults = OdometryFaults::new(&sc.faults, n);
    let mut events: Vec<FaultEvent> = Vec::new();
    // lockstep: agents reported dead (or unresponsive) are not waited for until they answer again
    let mut gone = vec![false; n];
    let lockstep_wait_ns = sc.lockstep_agent_wait().as_nanos() as u64;
    let mut table = vec![RobotTruth::default(); n];
    let mut truth = Truth { count: n as u32, ..Default::default() };
    let mut last_cmd_id: Vec<Option<(u64, u64)>> = vec![None; n];
    let mut from = vec![0u64; n];
    let mut stats = ProcessStats { name: "world".into(), ..Default::default() };
    let dt = Duration::from_nanos(sc.timing.dt_ns());
    let mut pacer = if args.lockstep { None } else { Some(Pacer::new(t0, dt).map_err(|e| e.to_string())?) };
    let total = sc.total_steps();
    let started = ipc::monotonic_ns();
    let mut jitter_sum = 0u64;
    let mut stopped_early = false;
    let writer = FileWriter::spawn();
    let partial_path = args.run_dir.join("summary.partial.json");
    let stats_path = args.stats_path("world");
    let mut next_snapshot = started + SNAPSHOT_EVERY.as_nanos() as u64;
    // latency figures (swarm_runtime::latency): step clock, applied commands, loop jitter
    let mut actuation = ActuationLog::new(n, sc.timing.dt_ns(), Some(&args.run_dir.join("applied_commands.csv")))?;
    let mut jitter = Histogram::new();

    let fill_stats = |stats: &mut ProcessStats,
                      world: &World,
                      wd: &CommandWatchdog,
                      odo: &OdometryFaults,
                      events: &[FaultEvent],
                      pacer: &Option<Pacer>,
                      jitter_sum: u64,
                      stopped_early: bool,
                      from: &[u64],
                      last_cmd_id: &[Option<(u64, u64)>]| {
        if let Some(p) = pacer {
            stats.deadline_misses = p.misses();
            stats.late = p.late();
            stats.jitter_max_us = p.max_jitter_ns() as f64 * 1e-3;
            stats.jitter_mean_us = if stats.loops > 0 { jitter_sum as f64 / stats.loops as f64 * 1e-3 } else { 0.0 };
        }
        for (i, c) in from.iter().enumerate() {
            stats.extra.insert(format!("commands_from_{i}"), *c as f64);
            if let Some((seq, _)) = last_cmd_id[i] {
                stats.extra.insert(format!("last_command_seq_from_{i}"), seq as f64);
            }
        }
        for (i, r) in world.robots().iter().enumerate() {
            stats.extra.insert(format!("speed_final_{i}"), r.v.norm());
        }
        let progress: f64 = world
            .robots()
            .iter()
            .zip(&prep.starts)
            .map(|(r, s0)| prep.tube.project(&r.p).s - prep.tube.project(s0).s)
            .sum::<f64>()
            / n as f64;
        stats.extra.insert("mean_progress_m".into(), progress);
        stats.extra.insert("stopped_early".into(), stopped_early as u8 as f64);
        stats.extra.insert("simulated_s".into(), world.time_ns() as f64 * 1e-9);
        let mut faults = *wd.counters();
        faults.odometry_frozen_steps = odo.frozen_steps();
        stats.faults = faults;
        stats.events = events.to_vec();
        stats.finish((ipc::monotonic_ns() - started) as f64 * 1e-9);
    };

    'steps: while world.step() < total && world.active_count() > 0 {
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
        handle_control(inbox.as_ref(), &mut gone, &mut wd, &mut events, world.time_ns());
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
            let (p_hat, v_hat) = odo_faults.apply(i, t_ns, [p_hat.x, p_hat.y], [v_hat.x, v_hat.y], &mut events);
            let r = &world.robots()[i];
            let odom = Odometry {
                header: Header { sample_time_ns: t_ns, ..Default::default() },
                p_hat,
                v_hat,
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
            // the world is the clock: every active agent's command for this tick must be in,
            // except from agents reported dead (or silent for lockstep_wait_s of wall time)
            let active: Vec<usize> = (0..n).filter(|&i| world.robots()[i].active).collect();
            let deadline = ipc::monotonic_ns().saturating_add(lockstep_wait_ns);
            loop {
                handle_control(inbox.as_ref(), &mut gone, &mut wd, &mut events, t_ns);
                let waiting: Vec<usize> = active.iter().copied().filter(|&i| !gone[i]).collect();
                let subs: Vec<_> = waiting.iter().map(|&i| &cmd_subs[i]).collect();
                let left = Duration::from_nanos(deadline.saturating_sub(ipc::monotonic_ns()));
                let w = ipc::wait_for_sample_time(&subs, t_ns, left.min(Duration::from_millis(20)))
                    .map_err(|e| e.to_string())?;
                if w.stopped {
                    stopped_early = true;
                    break 'steps;
                }
                if w.all_ready() {
                    break;
                }
                if ipc::monotonic_ns() >= deadline {
                    for k in w.missing() {
                        let i = waiting[k];
                        gone[i] = true;
                        events.push(FaultEvent::at(
                            t_ns,
                            Some(i),
                            "agent_unresponsive",
                            format!(
                                "no command within {:.1} s of wall time; not waited for any more",
                                sc.lockstep_agent_wait().as_secs_f64()
                            ),
                        ));
                    }
                    break;
                }
            }
            let applied_ns = ipc::monotonic_ns();
            for &i in &active {
                let c = if gone[i] {
                    // not waited for: take what is there (a restarted agent answers again)
                    cmd_subs[i].latest().map_err(|e| e.to_string())?.or(cmd_subs[i].last())
                } else {
                    cmd_subs[i].last()
                };
                let Some(c) = c else { continue };
                let id = (c.header.seq, c.header.publish_time_ns);
                if last_cmd_id[i] == Some(id) {
                    continue;
                }
                if !gone[i] && c.header.sample_time_ns != t_ns {
                    return Err(format!(
                        "lockstep: robot {i} answered t = {} ns for tick t = {t_ns} ns",
                        c.header.sample_time_ns
                    ));
                }
                gone[i] = false;
                last_cmd_id[i] = Some(id);
                stats.received += 1;
                from[i] += 1;
                if c.flags & FLAG_NO_COMMAND == 0 {
                    actuation.applied(i, &c, world.step(), applied_ns);
                }
                take_command(&mut world, &mut wd, &mut events, i, &c);
            }
        } else if !args.lockstep {
            // realtime: apply the newest command of each robot as it arrives
            for (i, s) in cmd_subs.iter().enumerate() {
                let mut newest: Option<Command> = None;
                let got = s.drain(|c| newest = Some(*c)).map_err(|e| e.to_string())?;
                stats.received += got as u64;
                from[i] += got as u64;
                if let Some(c) = newest {
                    if c.flags & FLAG_NO_COMMAND == 0 {
                        actuation.applied(i, &c, world.step(), ipc::monotonic_ns());
                    }
                    last_cmd_id[i] = Some((c.header.seq, c.header.publish_time_ns));
                    take_command(&mut world, &mut wd, &mut events, i, &c);
                }
            }
        }
        // command timeout → fallback (brake to standstill by default)
        world.watchdog_step(&mut wd, &mut events);
        // 3. integrate
        world.integrate(&prep.tube);
        world.truth_table(&mut table);
        metrics.push(&table);
        if !args.lockstep {
            metrics.flush(&prep.tube);
        }
        stats.loops += 1;

        if ipc::monotonic_ns() >= next_snapshot {
            next_snapshot = ipc::monotonic_ns() + SNAPSHOT_EVERY.as_nanos() as u64;
            let summary = metrics.observed().summary(&sc.name, sc.controller.kind.as_str(), sc.seed, n, mode);
            writer.write_json(&partial_path, &summary);
            let mut snap = stats.clone();
            fill_stats(&mut snap, &world, &wd, &odo_faults, &events, &pacer, jitter_sum, false, &from, &last_cmd_id);
            writer.write_json(&stats_path, &snap);
        }
    }
    writer.finish();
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
    if stopped_early && inbox.as_ref().is_some_and(|i| i.launcher_gone(Duration::from_millis(500))) {
        events.push(FaultEvent::at(
            world.time_ns(),
            None,
            "launcher_gone",
            "the launcher's pipe closed; the world stopped",
        ));
    }

    let summary = metrics.finish(&prep.tube).summary(&sc.name, sc.controller.kind.as_str(), sc.seed, n, mode);
    let path = args.run_dir.join("summary.json");
    launch::write_atomic(&path, serde_json::to_string_pretty(&summary).expect("summary serialises").as_bytes())
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let _ = std::fs::remove_file(&partial_path);
    fill_stats(&mut stats, &world, &wd, &odo_faults, &events, &pacer, jitter_sum, stopped_early, &from, &last_cmd_id);
    stats.extra.insert("commands_applied".into(), actuation.applied_counts().iter().sum::<u64>() as f64);
    let mut lat = ProcessLatency::new("world", &jitter, stats.deadline_misses);
    actuation.finish(&mut lat)?;
    lat.write(&args.run_dir)?;
    stats.extra.insert("loop_cpu_s".into(), launch::cpu_since(loop_cpu));
    stats.write(&args.stats_path("world")).map_err(|e| format!("cannot write statistics: {e}"))?;
    Ok(())
}
