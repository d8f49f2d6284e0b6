//! The `world` process around [`Plant`]: plant and drift at the physics step (1 ms), paced by
//! absolute deadlines (realtime) or as fast as the agents answer (lockstep). Publishes every
//! robot's odometry and the truth each step, feeds the robots' commands to the plant (realtime:
//! the newest as it arrives; lockstep: at each control tick, after waiting for the awaited
//! agents), and measures what only a process can: loop jitter, actuation latency, CPU. Writes
//! `summary.json` (and `summary.partial.json` / statistics snapshots while it runs).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use swarm_runtime::ipc::{self, GateSync, Pacer, RecorderGate, TopicPublisher, TopicSubscriber};
use swarm_runtime::model::faults::{FaultEvent, FaultKind};
use swarm_runtime::model::scenario::{Prepared, RobotTopic, Scenario};
use swarm_runtime::protocol;
use swarm_runtime::protocol::{ChildArgs, Control, ControlInbox};
use swarm_runtime::report;
use swarm_runtime::report::latency::{ActuationLog, Histogram, ProcessLatency};
use swarm_runtime::report::stats::{NodeStats, WorldStats};
use swarm_runtime::report::{FileWriter, ProcessStats};
use swarm_runtime::wire::msg::{Command, Odometry, Truth};

use crate::task::{CommandOutcome, Plant, RealtimeRunner, Runner, Schedule, StepSamples, StepSpan, Take};

/// How long the world waits, once per process, for the launcher to register a publisher it does
/// not know yet (a restarted agent whose first command overtook its registration).
const REGISTRATION_WAIT: Duration = Duration::from_millis(200);

/// How often the world saves its results so far (wall time).
const SNAPSHOT_EVERY: Duration = Duration::from_millis(500);

/// Runs the world process with the launcher's arguments until the run ends or is stopped.
pub fn run(args: &ChildArgs) -> anyhow::Result<()> {
    args.apply_realtime("world")?; // before any thread: every thread inherits it
    let stop = ipc::install_stop_handler()?;
    let prep = Scenario::load(&args.scenario)?.prepare()?;
    let sc = &prep.scenario;
    let cfg = args.ipc_config()?;
    let node = ipc::create_node(&cfg, "world")?;
    // (the node outlives the ports; they are opened here, where its iceoryx2 type need not be named)
    let ports = Ports {
        truth: ipc::truth_publisher(&node)?,
        odometry: (0..sc.robots)
            .map(|i| (!sc.is_external(RobotTopic::Odometry, i)).then(|| ipc::odometry_publisher(&node, i)).transpose())
            .collect::<Result<_, _>>()?,
        // launched: robot i's commands only from the process the launcher registers for it
        commands: (0..sc.robots)
            .map(|i| match args.standalone {
                true => ipc::command_subscriber(&node, i),
                false => ipc::guarded_command_subscriber(&node, i),
            })
            .collect::<Result<_, _>>()?,
        gate: RecorderGate::create(&node, sc.timing.dt_ns())?,
    };
    // everything but the pacer is set up before the start (the launcher chooses the start time
    // once every process is connected and waits on nothing else)
    let mut world = WorldNode::new(args, &prep, ports, stop)?;
    let (t0, publishers) =
        protocol::ready_and_wait_world_start(args, ipc::monotonic_ns, &mut || world.ports.connect())?;
    for (i, sub) in world.ports.commands.iter().enumerate() {
        sub.admit(publishers.as_ref().and_then(|p| p.get(i).copied().flatten()));
    }
    world.begin(t0)?;
    world.run_steps()?;
    world.finish()
}

/// The world's iceoryx2 ports.
struct Ports {
    truth: TopicPublisher<Truth>,
    /// Per robot; none for robots whose odometry is external (the outside publisher owns it).
    odometry: Vec<Option<TopicPublisher<Odometry>>>,
    commands: Vec<TopicSubscriber<Command>>,
    gate: RecorderGate,
}

impl Ports {
    /// Connects every port to its peers before the start (`ToChild::Connect`): the truth's and
    /// the odometry's subscribers, the commands' publishers.
    fn connect(&self) -> Result<(), String> {
        let publishers =
            std::iter::once(self.truth.connect()).chain(self.odometry.iter().flatten().map(|p| p.connect()));
        publishers
            .chain(self.commands.iter().map(|s| s.connect()))
            .collect::<Result<(), _>>()
            .map_err(|e| e.to_string())
    }
}

/// The running process: the plant, its ports and the process-side measurements.
struct WorldNode<'a> {
    args: &'a ChildArgs,
    stop: &'static AtomicBool,
    ports: Ports,
    plant: Plant<'a>,
    samples: StepSamples,
    inbox: Option<ControlInbox>,
    /// Lock-step with a recorder: it must receive every sample (the recorder gate).
    recording: bool,
    /// Realtime: absolute deadlines of the physics steps (from the start on).
    pacer: Option<Pacer>,
    dt_ns: u64,
    lockstep_wait: Duration,
    stats: ProcessStats,
    /// Events only the process sees (the launcher gone).
    events: Vec<FaultEvent>,
    /// Unknown command publishers the world waited for a registration of (once each).
    waited_for: Vec<u32>,
    stopped_early: bool,
    started_ns: u64,
    loop_cpu: (f64, f64),
    jitter_sum_ns: u64,
    jitter: Histogram,
    actuation: Option<ActuationLog>,
    /// Realtime: the commands drained from one robot's subscriber (reused).
    scratch: Vec<Command>,
    writer: Option<FileWriter>,
    next_snapshot_ns: u64,
    partial_path: PathBuf,
}

impl<'a> WorldNode<'a> {
    /// The world of the run before its start ([`Self::begin`] starts it).
    fn new(args: &'a ChildArgs, prep: &'a Prepared, ports: Ports, stop: &'static AtomicBool) -> anyhow::Result<Self> {
        let sc = &prep.scenario;
        let loop_cpu = report::cpu_times();
        let started_ns = ipc::monotonic_ns();
        let writer = Some(FileWriter::spawn());
        let csv = args.run_dir.join("applied_commands.csv");
        let actuation = ActuationLog::new(sc.robots, sc.timing.dt_ns(), Some(&csv))?;
        Ok(Self {
            args,
            stop,
            ports,
            plant: Plant::new(prep, args.stepping),
            samples: StepSamples::default(),
            inbox: None,
            recording: false,
            pacer: None,
            dt_ns: sc.timing.dt_ns(),
            lockstep_wait: sc.lockstep_agent_wait(),
            stats: ProcessStats::new("world", NodeStats::World(WorldStats::default())),
            events: Vec::new(),
            waited_for: Vec::new(),
            stopped_early: false,
            started_ns,
            loop_cpu,
            jitter_sum_ns: 0,
            jitter: Histogram::new(),
            actuation: Some(actuation),
            scratch: Vec::new(),
            writer,
            // the first snapshot at once: it holds the room the summary takes at the end
            next_snapshot_ns: started_ns,
            partial_path: args.run_dir.join("summary.partial.json"),
        })
    }

    /// The start at `t0` (CLOCK_MONOTONIC ns): the launcher's inbox, the recorder gate, the
    /// pacer (realtime), the loop's CPU and wall time from now.
    fn begin(&mut self, t0: u64) -> anyhow::Result<()> {
        let args = self.args;
        self.inbox = (!args.standalone).then(ControlInbox::spawn);
        self.loop_cpu = report::cpu_times();
        self.recording = args.stepping.is_lockstep() && self.ports.gate.detect();
        if !args.stepping.is_lockstep() {
            self.pacer = Some(Pacer::new(t0, Duration::from_nanos(self.dt_ns))?);
        }
        self.started_ns = ipc::monotonic_ns();
        self.next_snapshot_ns = self.started_ns;
        Ok(())
    }

    fn mode(&self) -> &'static str {
        self.args.stepping.as_str()
    }

    /// Runs physics steps until the plant is done or the run is stopped.
    fn run_steps(&mut self) -> anyhow::Result<()> {
        // realtime: state 0 goes out at t0, each later one at the end of its step
        let started = self.args.stepping.is_lockstep() || self.pace();
        while started && !self.plant.done() {
            if !self.step()? {
                self.stopped_early = true;
                break;
            }
        }
        self.stopped_early |= !started;
        Ok(())
    }

    /// One physics step; false if the run was stopped during it.
    fn step(&mut self) -> anyhow::Result<bool> {
        let went_on = if self.args.stepping.is_lockstep() { self.lockstep_step()? } else { self.realtime_step()? };
        if went_on {
            self.stats.loops += 1;
            self.snapshot_if_due();
        }
        Ok(went_on)
    }

    /// Realtime step k in the order [`Schedule::realtime_step`] writes (docs/MODEL.md §5.1):
    /// state k goes out at t_k, the step passes, the commands that became visible during it act
    /// from their instants. False if stopped.
    fn realtime_step(&mut self) -> anyhow::Result<bool> {
        self.handle_control();
        Schedule::realtime_step(self)
    }

    /// Lock-step step k in the canonical order ([`Schedule`], the order `swarm sim` runs):
    /// state k goes out; at a control tick the world waits for the awaited agents and takes
    /// their commands (acting from the step's start). False if stopped.
    fn lockstep_step(&mut self) -> anyhow::Result<bool> {
        if !self.pace() {
            return Ok(false);
        }
        self.handle_control();
        Schedule::step(self)
    }

    /// Lock-step with a recorder: hands it the step just published (at a control tick it is
    /// waited for). False if stopped while waiting.
    fn sync_recorder(&mut self) -> anyhow::Result<bool> {
        let (t_ns, tick) = (self.samples.t_ns, self.samples.control_tick);
        if self.recording && self.ports.gate.sync(t_ns, tick)? == GateSync::Stopped {
            return Ok(false);
        }
        self.recorder_gone();
        Ok(true)
    }

    /// A recorder found gone during the last sync: said once; the run goes on without it.
    fn recorder_gone(&mut self) {
        if let Some(t_ns) = self.ports.gate.recorder_gone().filter(|_| self.recording) {
            self.recording = false;
            // (its log may be on a disk the recorder filled: never panic on stderr)
            use std::io::Write;
            let t_s = t_ns as f64 * 1e-9;
            let _ = writeln!(
                std::io::stderr(),
                "world: the recorder is gone at t = {t_s:.3} s; the run goes on without it"
            );
        }
    }

    /// The step's publications, logged as published now; the state describes the instant
    /// `state_wall` (realtime: its grid time; lockstep: now, as it goes out).
    fn publish_step(&mut self, state_wall_ns: Option<u64>) -> anyhow::Result<()> {
        let now = ipc::monotonic_ns();
        let step = self.samples.step;
        self.actuation_log().step_published(step, state_wall_ns.unwrap_or(now), now);
        self.publish()
    }

    /// Realtime: waits for the step's deadline; lockstep: checks the stop flag. False to stop.
    fn pace(&mut self) -> bool {
        let Some(p) = self.pacer.as_mut() else {
            return !self.stop.load(Ordering::SeqCst);
        };
        let Some(tick) = p.wait_next() else { return false };
        self.jitter_sum_ns += tick.jitter_ns;
        self.jitter.record_ns(tick.jitter_ns);
        true
    }

    /// The launcher's news about agents, for the plant and the command guards.
    fn handle_control(&mut self) {
        while let Some(c) = self.inbox.as_ref().and_then(ControlInbox::try_recv) {
            self.handle(c);
        }
    }

    fn handle(&mut self, c: Control) {
        let admit = |robot: usize, pid| self.ports.commands.get(robot).map(|s| s.admit(pid));
        match c {
            Control::AgentDied { robot, how } => {
                // its samples still on the way are neither a resumption nor a stranger's
                admit(robot, None);
                self.plant.agent_died(robot, &how)
            }
            Control::AgentRestarted { robot, pid } => {
                admit(robot, Some(pid));
                self.plant.agent_restarted(robot)
            }
            // a second start, publishers after the start, or a stop (the inbox turns that into a
            // stop request)
            Control::Start { .. }
            | Control::Connect
            | Control::CommandPublishers { .. }
            | Control::InputPublishers(_)
            | Control::Stop => {}
        }
    }

    /// A stranger `pid` published on robot `robot`'s commands: is it the robot's restarted agent
    /// whose registration is still in the pipe? (The launcher registers a restarted agent before
    /// it starts it, so the frame is on its way.) Waits up to [`REGISTRATION_WAIT`] for it, once
    /// per process id: a stranger costs the loop that once.
    fn registered_late(&mut self, robot: usize, pid: u32) -> bool {
        if self.waited_for.contains(&pid) {
            return false;
        }
        self.waited_for.push(pid);
        let deadline = std::time::Instant::now() + REGISTRATION_WAIT;
        while self.ports.commands[robot].admitted() != Some(pid) {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.inbox.as_ref().and_then(|i| i.recv_timeout(left)) {
                Some(c) => self.handle(c),
                None => return false,
            }
        }
        true
    }

    /// Publishes odometry(t) then truth(t): an agent woken by its neighbours (computed from the
    /// truth) finds its odometry already there. Wake-ups: the agents only at control ticks (the
    /// rate they run at); the relative sensor every step in realtime, only at control ticks in
    /// lockstep (nobody needs the steps between). Data goes out every step.
    fn publish(&mut self) -> anyhow::Result<()> {
        let s = &self.samples;
        for (p, o) in self.ports.odometry.iter().zip(&s.odometry) {
            if let (Some(p), Some(o)) = (p, o) {
                p.publish_with(*o, s.control_tick)?;
                self.stats.published += 1;
            }
        }
        self.ports.truth.publish_ref(&s.truth, !self.args.stepping.is_lockstep() || s.control_tick)?;
        self.stats.published += 1;
        Ok(())
    }

    /// Realtime, at the end of step k, [t_k, t_{k+1}]: drains every robot's commands and hands
    /// them to the plant with the instant of the drain, which decides when each acts
    /// ([`Plant::take_realtime`], docs/MODEL.md §5.1).
    fn realtime_commands(&mut self) -> anyhow::Result<()> {
        // a restarted agent's registration before its first command
        self.handle_control();
        let Some(pacer) = self.pacer.as_ref() else { return Ok(()) };
        let step = self.samples.step;
        let span = StepSpan { start_ns: pacer.scheduled_ns(step), end_ns: pacer.scheduled_ns(step + 1) };
        for i in 0..self.ports.commands.len() {
            self.scratch.clear();
            let got = &mut self.scratch;
            self.ports.commands[i].drain(|c| got.push(*c))?;
            self.count_refused(i);
            // after the drain: every stamp of a sample received is at most this
            let drained_ns = ipc::monotonic_ns();
            let log = self.actuation.as_mut().expect("the actuation log lives until finish");
            let acted = |c: &Command, at_ns| {
                log.applied(i, c, step, at_ns);
            };
            self.plant.take_realtime(i, &self.scratch, span, drained_ns, acted)?;
        }
        Ok(())
    }

    /// Lockstep, at a control tick: the world is the clock. Waits until every awaited agent's
    /// command for this tick is in; agents silent for `lockstep_agent_wait` of wall time are
    /// reported unresponsive. False if stopped while waiting.
    fn wait_for_awaited(&mut self) -> anyhow::Result<bool> {
        let t_ns = self.samples.t_ns;
        let deadline = ipc::monotonic_ns().saturating_add(self.lockstep_wait.as_nanos() as u64);
        loop {
            self.handle_control();
            let waiting: Vec<usize> = self.plant.awaited().collect();
            let subs: Vec<_> = waiting.iter().map(|&i| &self.ports.commands[i]).collect();
            let left = Duration::from_nanos(deadline.saturating_sub(ipc::monotonic_ns()));
            let w = ipc::wait_for_sample_time(&subs, t_ns, left.min(Duration::from_millis(20)))?;
            if w.stopped {
                return Ok(false);
            }
            if w.all_ready() {
                return Ok(true);
            }
            self.serve_late_subscribers()?;
            if ipc::monotonic_ns() >= deadline {
                self.plant.wait_ran_out(w.missing().into_iter().map(|k| waiting[k]), self.lockstep_wait.as_secs_f64());
                return Ok(true);
            }
        }
    }

    /// Lockstep, while the world waits at a control tick: a program that subscribed to truth or
    /// to an odometry after this step went out (an outside sensor or controller that opened its
    /// publisher first) gets the step now, with a wake-up (docs/CONTRACT.md, the start rule);
    /// otherwise nobody could answer the tick the world waits at.
    fn serve_late_subscribers(&self) -> anyhow::Result<()> {
        self.ports.truth.serve_late_subscribers()?;
        for p in self.ports.odometry.iter().flatten() {
            p.serve_late_subscribers()?;
        }
        Ok(())
    }

    /// Lockstep: takes the command of every active robot (a given-up agent's if it sent one).
    fn lockstep_commands(&mut self) -> anyhow::Result<()> {
        self.handle_control();
        let applied_ns = ipc::monotonic_ns();
        for i in 0..self.ports.commands.len() {
            let sub = &self.ports.commands[i];
            let c = match self.plant.lockstep_take(i) {
                Take::Nothing => None,
                Take::Last => sub.last(),
                Take::Newest => sub.latest()?.or(sub.last()),
            };
            self.count_refused(i);
            if let Some(c) = c {
                self.apply(i, &c, applied_ns)?;
            }
        }
        Ok(())
    }

    /// Counts the commands robot `i`'s guarded subscriber set aside as strangers' (a dead
    /// agent's own late ones are not counted: they are neither a stranger's nor a resumption).
    fn count_refused(&mut self, i: usize) {
        let r = self.ports.commands[i].take_refused();
        if r.strangers == 0 || r.stranger_pid.is_some_and(|p| self.registered_late(i, p)) {
            return;
        }
        let sub = &self.ports.commands[i];
        let who = r.stranger_pid.map_or("a publisher already gone".to_string(), |p| format!("process {p}"));
        let owner = sub.admitted().map_or("none now".to_string(), |p| format!("process {p}"));
        let detail = format!("from {who}, not robot {i}'s registered publisher ({owner})");
        self.plant.unauthorised(i, r.strangers, &detail);
    }

    /// Lock-step: hands robot `i`'s command to the plant, acting from the step's start (at
    /// `applied_ns` of wall time); logs its actuation latency if it carried one.
    fn apply(&mut self, i: usize, c: &Command, applied_ns: u64) -> anyhow::Result<()> {
        let step = self.samples.step;
        if let CommandOutcome::Applied | CommandOutcome::Stale = self.plant.command(i, c)? {
            self.actuation_log().applied(i, c, step, applied_ns);
        }
        Ok(())
    }

    fn actuation_log(&mut self) -> &mut ActuationLog {
        self.actuation.as_mut().expect("the actuation log lives until finish")
    }

    /// Every [`SNAPSHOT_EVERY`]: the summary and the statistics so far.
    fn snapshot_if_due(&mut self) {
        let now = ipc::monotonic_ns();
        if now < self.next_snapshot_ns {
            return;
        }
        self.next_snapshot_ns = now + SNAPSHOT_EVERY.as_nanos() as u64;
        let mut snap = self.stats.clone();
        self.fill_stats(&mut snap, WorldStats::default());
        let Some(w) = self.writer.as_ref() else { return };
        w.write_json(&self.partial_path, &self.plant.summary(self.mode()));
        w.write_json(&self.args.stats_path("world"), &snap);
    }

    /// Pacing, plant figures (with the process's figures `world` so far), faults and events into
    /// `stats`; CPU and wall time now.
    fn fill_stats(&self, stats: &mut ProcessStats, world: WorldStats) {
        if let Some(p) = &self.pacer {
            stats.deadline_misses = p.misses();
            stats.late = p.late();
            stats.jitter_max_us = p.max_jitter_ns() as f64 * 1e-3;
            stats.jitter_mean_us =
                if stats.loops > 0 { self.jitter_sum_ns as f64 / stats.loops as f64 * 1e-3 } else { 0.0 };
        }
        let plant = self.plant.stats();
        stats.received = plant.commands_from.iter().sum();
        stats.node = NodeStats::World(WorldStats { plant, ..world });
        stats.faults = self.plant.fault_counters();
        stats.events = self.plant.events().iter().chain(&self.events).cloned().collect();
        stats.finish((ipc::monotonic_ns() - self.started_ns) as f64 * 1e-9);
    }

    /// After the loop: the last state out, the summary, statistics and latency files.
    fn finish(mut self) -> anyhow::Result<()> {
        if let Some(w) = self.writer.take() {
            w.finish();
        }
        self.publish_final_truth()?;
        let gone = |i: &ControlInbox| i.launcher_gone(Duration::from_millis(500));
        if self.stopped_early && self.inbox.as_ref().is_some_and(gone) {
            let t_ns = self.plant.world().time_ns();
            let detail = "the launcher's pipe closed; the world stopped";
            self.events.push(FaultEvent::at(t_ns, None, FaultKind::LauncherGone, detail));
        }
        // the summary first (it is small), in the room of the snapshot it replaces: on a full
        // disk it still fits; then the statistics and latency files
        let path = self.args.run_dir.join("summary.json");
        let json = serde_json::to_string_pretty(&self.plant.summary(self.mode())).expect("summary serialises");
        let _ = std::fs::remove_file(&self.partial_path);
        report::write_atomic(&path, json.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
        self.write_stats()
    }

    /// The state after the last step goes out too, so that a recording holds every state the
    /// metrics observed (no wake-up in lockstep: the recorder is asked directly).
    fn publish_final_truth(&mut self) -> anyhow::Result<()> {
        let Some(truth) = self.plant.final_truth() else { return Ok(()) };
        let (step, now) = (self.plant.world().step(), ipc::monotonic_ns());
        let grid_ns = self.pacer.as_ref().map_or(now, |p| p.scheduled_ns(step));
        self.actuation_log().step_published(step, grid_ns, now);
        self.ports.truth.publish_with(truth, !self.args.stepping.is_lockstep())?;
        self.stats.published += 1;
        if self.recording {
            self.ports.gate.sync(truth.header.sample_time_ns, true)?;
        }
        Ok(())
    }

    /// `stats/world.json` and `latency/world.json`.
    fn write_stats(mut self) -> anyhow::Result<()> {
        let mut stats = self.stats.clone();
        let actuation = self.actuation.take().expect("the actuation log lives until finish");
        let world = WorldStats {
            stopped_early: self.stopped_early,
            commands_applied: actuation.applied_counts().iter().sum(),
            commands_without_inputs: actuation.without_inputs(),
            recorder_waits: self.ports.gate.waits(),
            ..Default::default()
        };
        self.fill_stats(&mut stats, world);
        let mut lat = ProcessLatency::new("world", &self.jitter, stats.deadline_misses);
        actuation.finish(&mut lat, ipc::monotonic_ns())?;
        lat.write(&self.args.run_dir)?;
        if let NodeStats::World(w) = &mut stats.node {
            w.loop_cpu_s = report::cpu_since(self.loop_cpu);
        }
        stats.write(&self.args.stats_path("world")).context("cannot write statistics")
    }
}

/// The lock-step world process as a runner of the canonical step order: publications over
/// iceoryx2 (and to the recorder), the wait for the agents, the commands from the subscribers.
impl<'a> Runner<'a> for WorldNode<'a> {
    type Error = anyhow::Error;

    fn parts(&mut self) -> (&mut Plant<'a>, &mut StepSamples) {
        (&mut self.plant, &mut self.samples)
    }

    fn publish(&mut self) -> anyhow::Result<bool> {
        self.publish_step(None)?;
        // at a control tick the recorder is waited for after the metrics (Schedule)
        Ok(self.samples.control_tick || self.sync_recorder()?)
    }

    fn sense_and_act(&mut self) -> anyhow::Result<bool> {
        Ok(self.sync_recorder()? && self.wait_for_awaited()?)
    }

    fn collect(&mut self) -> anyhow::Result<()> {
        self.lockstep_commands()
    }
}

/// The realtime world process as a runner of the realtime step order: publications over
/// iceoryx2, the pacer's absolute deadlines, the commands drained at the step's end.
impl<'a> RealtimeRunner<'a> for WorldNode<'a> {
    type Error = anyhow::Error;

    fn parts(&mut self) -> (&mut Plant<'a>, &mut StepSamples) {
        (&mut self.plant, &mut self.samples)
    }

    fn publish(&mut self) -> anyhow::Result<()> {
        let grid_ns = self.pacer.as_ref().map(|p| p.scheduled_ns(self.samples.step));
        self.publish_step(grid_ns)
    }

    fn wait_step_end(&mut self) -> bool {
        self.pace()
    }

    fn take_commands(&mut self) -> anyhow::Result<()> {
        self.realtime_commands()
    }
}
