//! The world's task: every per-tick decision of the plant, with no I/O. The `world` process
//! ([`crate::node`]) and the in-process reference simulation (`swarm sim`) both run it.
//!
//! One physics step, in the canonical order (docs/MODEL.md §5), written once in [`Schedule`]:
//!
//! 1. [`Plant::begin_step`]: noise, the odometry the world publishes (injected freezes applied),
//!    the truth sample of the step;
//! 2. the commands of the step, one [`Plant::command`] per command received (lock-step: at a
//!    control tick, one per [`Plant::awaited`] robot, plus what given-up agents sent,
//!    [`Plant::lockstep_take`]; realtime: [`Plant::take_realtime`], each acting from its visible
//!    instant, [`visibility`]);
//! 3. [`Plant::end_step`]: the command watchdog and its fallback, integration, the metrics.
//!
//! The launcher's news about agents arrives through [`Plant::agent_died`],
//! [`Plant::agent_restarted`] and [`Plant::agent_unresponsive`]. The task never touches
//! iceoryx2, clocks, threads or files: wall-clock waits are the caller's, and it reports them.

use swarm_runtime::model::faults::{CommandWatchdog, FaultCounters, FaultEvent, FaultKind, OdometryFaults};
use swarm_runtime::model::metrics::{Metrics, Summary};
use swarm_runtime::model::scenario::{Prepared, RobotTopic};
use swarm_runtime::wire::msg::{Command, Header, Odometry, RobotTruth, Truth, FLAG_ACTIVE, FLAG_NO_COMMAND};

use crate::{DeferredMetrics, World};

mod command_check;
mod realtime;
mod schedule;
pub use command_check::{CommandCheck, CommandRejection};
pub use realtime::{visibility, visible_stamp, StepSpan, Visibility};
pub use schedule::{RealtimeRunner, Runner, Schedule, Take};
use swarm_runtime::model::counters::{CommandRejections, PlantStats};
use swarm_runtime::model::Stepping;

/// What one step publishes (filled by [`Plant::begin_step`]).
#[derive(Debug, Clone, Default)]
pub struct StepSamples {
    /// Simulated time of the step (ns).
    pub t_ns: u64,
    /// Physics step k.
    pub step: u64,
    /// Is the step a control tick?
    pub control_tick: bool,
    /// Per robot: the odometry the world publishes (None for robots whose odometry is external).
    pub odometry: Vec<Option<Odometry>>,
    /// The truth sample of this step (count = robots).
    pub truth: Truth,
}

/// What [`Plant::command`] did with a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandOutcome {
    /// Set as the robot's command (held until the next one).
    Applied,
    /// Older than the newest command the watchdog applied (a past tick): counted
    /// (`commands_past_tick`), not set.
    Stale,
    /// The command already taken (same sequence number and publish time); ignored.
    Duplicate,
    /// The agent says it has no command for this tick (`FLAG_NO_COMMAND`): counted, the held
    /// command stays and keeps ageing.
    NoCommand,
    /// Lock-step: the robot has passed; its agent's commands are not taken.
    Inactive,
    /// The scenario's link lost it (`[link]`): counted, taken as `FLAG_NO_COMMAND` (the held
    /// command stays and keeps ageing).
    Lost,
    /// Failed the world's guard ([`CommandCheck`]): counted, never applied; the held command
    /// stays and keeps ageing.
    Rejected(CommandRejection),
}

/// What [`Plant::command`] refuses.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlantError {
    /// A command for a robot the scenario does not have.
    #[error("command for robot {robot}, but the scenario has {robots} robots")]
    NoSuchRobot { robot: usize, robots: usize },
}

/// The plant of the whole swarm with everything that happens to it each step.
#[derive(Debug, Clone)]
pub struct Plant<'a> {
    prep: &'a Prepared,
    lockstep: bool,
    total_steps: u64,
    world: World,
    watchdog: CommandWatchdog,
    odometry_faults: OdometryFaults,
    /// Lock-step observes the metrics of the steps between two ticks later
    /// ([`Plant::observe_pending`]); realtime at once.
    metrics: DeferredMetrics,
    events: Vec<FaultEvent>,
    /// Per robot: the world publishes its odometry (it is not external).
    own_odometry: Vec<bool>,
    /// Per robot (lock-step): its agent was reported dead or unresponsive; not waited for until
    /// it answers again.
    given_up: Vec<bool>,
    /// Per robot: (seq, publish time) of the newest command taken.
    last_command_id: Vec<Option<(u64, u64)>>,
    commands_from: Vec<u64>,
    /// The truth table after the last integration (scratch for the metrics).
    table: Vec<RobotTruth>,
    /// Time of the newest truth sample [`Plant::begin_step`] gave out.
    last_truth_ns: Option<u64>,
    /// How far into the current step the command being taken became visible (ns; 0 but
    /// inside [`Plant::command_at`]).
    visible_after_ns: u64,
    /// The guard on commands, and per robot what it rejected (and the newest rejected id).
    check: CommandCheck,
    rejected: Vec<CommandRejections>,
    last_rejected_id: Vec<Option<(u64, u64)>>,
    /// Per robot: commands the link lost.
    link_lost: Vec<u64>,
    /// Per robot: commands of a past tick ([`CommandOutcome::Stale`]).
    past_tick: Vec<u64>,
    /// Realtime, per robot: commands visible only after the step being integrated ended
    /// ([`Plant::take_realtime`]), and the buffer they swap with.
    deferred: Vec<Vec<Command>>,
    deferred_spare: Vec<Command>,
}

impl<'a> Plant<'a> {
    /// The plant at step 0, robots at rest at their starts.
    pub fn new(prep: &'a Prepared, stepping: Stepping) -> Self {
        let sc = &prep.scenario;
        let lockstep = stepping.is_lockstep();
        let n = prep.starts.len();
        Self {
            prep,
            lockstep,
            total_steps: sc.total_steps(),
            world: World::new(prep),
            watchdog: CommandWatchdog::new(&sc.watchdog, &sc.timing, sc.controller.k_v, n),
            odometry_faults: OdometryFaults::new(&sc.faults, n),
            metrics: DeferredMetrics::new(Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, false), n),
            events: Vec::new(),
            own_odometry: (0..n).map(|i| !sc.is_external(RobotTopic::Odometry, i)).collect(),
            given_up: vec![false; n],
            last_command_id: vec![None; n],
            commands_from: vec![0; n],
            table: vec![RobotTruth::default(); n],
            last_truth_ns: None,
            visible_after_ns: 0,
            check: CommandCheck::new(sc, stepping),
            rejected: vec![CommandRejections::default(); n],
            last_rejected_id: vec![None; n],
            link_lost: vec![0; n],
            past_tick: vec![0; n],
            deferred: vec![Vec::new(); n],
            deferred_spare: Vec::new(),
        }
    }

    /// Keeps the d_t,all series in the metrics (for plots). Call before the first step.
    pub fn keep_series(mut self, keep: bool) -> Self {
        debug_assert_eq!(self.world.step(), 0, "keep_series after the start");
        let sc = &self.prep.scenario;
        let n = self.robots();
        self.metrics = DeferredMetrics::new(Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, keep), n);
        self
    }

    fn robots(&self) -> usize {
        self.table.len()
    }

    /// Has the run ended (duration reached, or every robot of an open tube passed)?
    pub fn done(&self) -> bool {
        self.world.step() >= self.total_steps || self.world.active_count() == 0
    }

    /// Canonical step 1: the noise of the step; fills `out` with the odometry the world
    /// publishes (freezes applied, only for robots whose odometry is not external) and the truth.
    pub fn begin_step(&mut self, out: &mut StepSamples) {
        let n = self.robots();
        self.world.begin_step();
        let t_ns = self.world.time_ns();
        out.t_ns = t_ns;
        out.step = self.world.step();
        out.control_tick = self.world.is_control_tick();
        out.odometry.resize(n, None);
        for i in 0..n {
            out.odometry[i] = self.own_odometry[i].then(|| self.odometry(i, t_ns));
        }
        self.world.truth_table(&mut out.truth.robots[..n]);
        out.truth.header = Header { sample_time_ns: t_ns, ..Default::default() };
        out.truth.count = n as u32;
        self.last_truth_ns = Some(t_ns);
    }

    fn odometry(&mut self, i: usize, t_ns: u64) -> Odometry {
        let (p, v) = self.world.odometry(i);
        let (p_hat, v_hat) = self.odometry_faults.apply(i, t_ns, [p.x, p.y], [v.x, v.y], &mut self.events);
        let active = self.world.robots()[i].active;
        Odometry {
            header: Header { sample_time_ns: t_ns, ..Default::default() },
            p_hat,
            v_hat,
            flags: if active { FLAG_ACTIVE } else { 0 },
            _pad: 0,
        }
    }

    /// Lock-step, at a control tick: the robots whose command the world waits for (active, agent
    /// not given up). Empty otherwise.
    pub fn awaited(&self) -> impl Iterator<Item = usize> + '_ {
        let tick = self.lockstep && self.world.is_control_tick();
        (0..self.robots()).filter(move |&i| tick && self.world.robots()[i].active && !self.given_up[i])
    }

    /// Was robot `robot`'s agent given up (reported dead or unresponsive, no command since)?
    pub fn is_given_up(&self, robot: usize) -> bool {
        self.given_up.get(robot).copied().unwrap_or(false)
    }

    /// The launcher reported robot `robot`'s agent dead (`how`: its exit): not waited for; its
    /// next command counts as resumed. Unknown robots are ignored.
    pub fn agent_died(&mut self, robot: usize, how: &str) {
        if robot < self.robots() {
            self.given_up[robot] = true;
            self.watchdog.agent_died(robot);
            self.events.push(FaultEvent::at(self.world.time_ns(), Some(robot), FaultKind::AgentDied, how));
        }
    }

    /// The launcher restarted robot `robot`'s agent. Unknown robots are ignored.
    pub fn agent_restarted(&mut self, robot: usize) {
        if robot < self.robots() {
            let e = FaultEvent::at(
                self.world.time_ns(),
                Some(robot),
                FaultKind::AgentRestarted,
                "a new agent process is running",
            );
            self.events.push(e);
        }
    }

    /// Lock-step: robot `robot`'s agent did not answer within `waited_s` of wall time; it is not
    /// waited for any more (until it answers again).
    pub fn agent_unresponsive(&mut self, robot: usize, waited_s: f64) {
        if robot < self.robots() {
            self.given_up[robot] = true;
            let detail = format!("no command within {waited_s:.1} s of wall time; not waited for any more");
            self.events.push(FaultEvent::at(self.world.time_ns(), Some(robot), FaultKind::AgentUnresponsive, detail));
        }
    }

    /// A command from robot `robot`'s agent at the current step. Ignores the command already
    /// taken (same seq and publish time). One the scenario's link lost is counted and taken as
    /// `FLAG_NO_COMMAND` ([`CommandOutcome::Lost`]). Rejects (counts, never applies) what fails the guard
    /// ([`CommandCheck`]): in lock-step an agent waited for must answer the current tick; a
    /// given-up one is taken as it comes and waited for again. A `FLAG_NO_COMMAND` command keeps
    /// the held one. Otherwise the watchdog ages it by its tick and the robot's command is set.
    pub fn command(&mut self, robot: usize, c: &Command) -> Result<CommandOutcome, PlantError> {
        if robot >= self.robots() {
            return Err(PlantError::NoSuchRobot { robot, robots: self.robots() });
        }
        if self.lockstep && !self.world.robots()[robot].active {
            return Ok(CommandOutcome::Inactive);
        }
        let id = (c.header.seq, c.header.publish_time_ns);
        if self.last_command_id[robot] == Some(id) || self.last_rejected_id[robot] == Some(id) {
            return Ok(CommandOutcome::Duplicate);
        }
        if self.prep.link.loses(RobotTopic::Command, robot, c) {
            // lost before anybody could check it; nothing was heard from the agent
            self.last_command_id[robot] = Some(id);
            self.link_lost[robot] += 1;
            return Ok(CommandOutcome::Lost);
        }
        let t_ns = self.world.time_ns();
        if let Err(why) = self.check.check(c, t_ns, self.lockstep && !self.given_up[robot]) {
            return Ok(self.reject(robot, id, why));
        }
        self.given_up[robot] = false;
        self.last_command_id[robot] = Some(id);
        self.commands_from[robot] += 1;
        if c.flags & FLAG_NO_COMMAND != 0 {
            return Ok(CommandOutcome::NoCommand);
        }
        if self.watchdog.command(robot, c.header.sample_time_ns, t_ns, &mut self.events) {
            self.world.set_command_at(robot, c.a_c.into(), self.visible_after_ns);
            Ok(CommandOutcome::Applied)
        } else {
            self.past_tick[robot] += 1;
            Ok(CommandOutcome::Stale)
        }
    }

    /// Realtime: a command that became visible `after_ns` into the current step (docs/MODEL.md
    /// §5.1): taken as by [`Plant::command`], but it acts from that instant on — the step is
    /// integrated piecewise, exactly ([`crate::zoh::step`]). `after_ns` beyond the step acts
    /// from its end; 0 is [`Plant::command`].
    pub fn command_at(&mut self, robot: usize, c: &Command, after_ns: u64) -> Result<CommandOutcome, PlantError> {
        self.visible_after_ns = after_ns;
        let outcome = self.command(robot, c);
        self.visible_after_ns = 0;
        outcome
    }

    /// Counts a rejected command (event `command_rejected` for the first of each robot and reason).
    fn reject(&mut self, robot: usize, id: (u64, u64), (why, detail): (CommandRejection, String)) -> CommandOutcome {
        self.last_rejected_id[robot] = Some(id);
        if why.count(&mut self.rejected[robot]) == 1 {
            let detail = format!("{}: {detail}; the robot keeps its last good command", why.key());
            self.events.push(FaultEvent::at(self.world.time_ns(), Some(robot), FaultKind::CommandRejected, detail));
        }
        CommandOutcome::Rejected(why)
    }

    /// `count` commands on robot `robot`'s command topic came from a process the launcher did not
    /// register for it (`detail` names it): counted as [`CommandRejection::Unauthorised`] (event
    /// `command_rejected` for the first), never applied. Unknown robots are ignored.
    pub fn unauthorised(&mut self, robot: usize, count: u64, detail: &str) {
        if robot >= self.robots() || count == 0 {
            return;
        }
        let why = CommandRejection::Unauthorised;
        let id = self.last_rejected_id[robot].unwrap_or((u64::MAX, u64::MAX));
        self.reject(robot, id, (why, detail.to_string()));
        for _ in 1..count {
            why.count(&mut self.rejected[robot]);
        }
    }

    /// Realtime: `count` more commands of robot `robot` arrived during the step and were
    /// superseded by a newer one before they were taken (counted only).
    pub fn superseded(&mut self, robot: usize, count: u64) {
        if let Some(c) = self.commands_from.get_mut(robot) {
            *c += count;
        }
    }

    /// Canonical steps 2 (end) and 3: the watchdog's fallback for robots whose commands stopped,
    /// integration (robots that crossed the finishing line retire), the metrics of the new state
    /// (realtime: observed now; lock-step: at the next [`Plant::observe_pending`]).
    pub fn end_step(&mut self) {
        let tube = &self.prep.tube;
        self.world.watchdog_step(&mut self.watchdog, &mut self.events);
        self.world.integrate(tube);
        self.world.truth_table(&mut self.table);
        self.metrics.push(&self.table);
        if !self.lockstep {
            self.metrics.flush(tube);
        }
    }

    /// Observes the metrics of the steps since the last call (lock-step: at a control tick,
    /// while the agents compute). Also before reading [`Plant::metrics`] at the end of a run.
    pub fn observe_pending(&mut self) {
        self.metrics.flush(&self.prep.tube);
    }

    /// The truth sample of the state after the last step, if no [`Plant::begin_step`] gave it
    /// out yet (so that a recording holds every state the metrics observed).
    pub fn final_truth(&self) -> Option<Truth> {
        let t_ns = self.world.time_ns();
        if self.last_truth_ns == Some(t_ns) {
            return None;
        }
        let n = self.robots();
        let mut truth = Truth { count: n as u32, ..Default::default() };
        truth.header.sample_time_ns = t_ns;
        self.world.truth_table(&mut truth.robots[..n]);
        Some(truth)
    }

    /// The world state.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The metrics observed so far (not the steps pending in lock-step).
    pub fn metrics(&self) -> &Metrics {
        self.metrics.observed()
    }

    /// Steps whose metrics are not observed yet.
    pub fn pending_steps(&self) -> usize {
        self.metrics.pending_steps()
    }

    /// The summary of everything so far (pending steps included) for run mode `mode`.
    pub fn summary(&self, mode: &str) -> Summary {
        let sc = &self.prep.scenario;
        let of = |m: &Metrics| {
            m.summary(&self.prep.tube, &sc.name, sc.controller.kind.as_str(), sc.seed, self.robots(), mode)
        };
        if self.metrics.pending_steps() == 0 {
            of(self.metrics.observed())
        } else {
            of(&self.metrics.clone().finish(&self.prep.tube))
        }
    }

    /// The world's fault counters: the watchdog's, the odometry freezes', the rejected and lost
    /// commands.
    pub fn fault_counters(&self) -> FaultCounters {
        let mut c = *self.watchdog.counters();
        c.odometry_frozen_steps = self.odometry_faults.frozen_steps();
        c.commands_rejected = self.rejected.iter().map(|r| r.total).sum();
        c.link_lost_commands = self.link_lost.iter().sum();
        c
    }

    /// The fault events so far, in the order they happened.
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    /// The figures of the world's statistics.
    pub fn stats(&self) -> PlantStats {
        let robots = self.world.robots();
        let tube = &self.prep.tube;
        let progress: f64 =
            robots.iter().zip(&self.prep.starts).map(|(r, s0)| tube.project(&r.p).s - tube.project(s0).s).sum();
        PlantStats {
            commands_from: self.commands_from.clone(),
            last_command_seq: self.last_command_id.iter().map(|id| id.map(|(seq, _)| seq)).collect(),
            speed_final: robots.iter().map(|r| r.v.norm()).collect(),
            mean_progress_m: progress / self.robots() as f64,
            simulated_s: self.world.time_ns() as f64 * 1e-9,
            commands_rejected: self.rejected.clone(),
            commands_link_lost: self.link_lost.clone(),
            commands_past_tick: self.past_tick.clone(),
        }
    }
}

#[cfg(test)]
mod tests;
