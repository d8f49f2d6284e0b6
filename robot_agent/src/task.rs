//! Robot i's agent as a pure task: everything the agent decides at a control tick, run the same
//! way by the `robot_agent` process ([`crate::node`]) and by the in-process simulation
//! (`swarm sim`).
//!
//! Its runner tells it what happened and does what it answers:
//!
//! - everything that reaches the agent comes in by one door, [`Agent::offer`] with an [`Input`]:
//!   a sample of a stream, or a stranger's samples a guarded subscriber set aside;
//! - [`Agent::tick`] at a control tick t answers the command to publish (or none);
//! - when to read and how long to wait for the inputs (`task/waits.rs`): in lock-step
//!   [`Agent::pending_tick`] says a tick is due, then `begin_wait`/`waited` answer "wait for
//!   stream S for at most T" until done; in realtime `on_timer` answers idle, act or read, and
//!   `on_time` takes the clock before each read.
//!
//! The process only sleeps, wakes, drains and publishes as told; `swarm sim` offers the samples
//! and ticks the agent in the canonical order. The task
//! validates the inputs ([`crate::inputs::StreamGuard`]), applies the simulated sensor's delay
//! (a neighbour set of sample time s stands for tick s + delay; a lock-step placeholder only says
//! that the stream passed a tick), the injected agent stalls, decides control / brake / hold
//! ([`crate::inputs::decide`]), idles once its robot passed the finishing line, and stamps the
//! command: `header.sample_time_ns` = t, the tick the command is for (the odometry's own sample
//! time is in `odom_sample_time_ns`). `seq`, `source`, `publish_time_ns` and `compute_ns` are the
//! publisher's. No iceoryx2, no clock, no files.
//!
//! The scenario's `[link]` loss is decided here, where a sample is received
//! ([`swarm_runtime::model::link`]): a lost sample is counted and never offered to the guard; it only
//! says that its stream passed its tick (a lost neighbour set as a placeholder, a lost odometry
//! sample leaves the tick stale). A bridge in realtime does not deliver it at all; the decision
//! is the same.

use std::time::Duration;
use swarm_runtime::model::faults::{FaultCounters, FaultEvent, FaultKind, Windows};
use swarm_runtime::model::link::Link;
use swarm_runtime::model::scenario::{Prepared, RobotTopic};
use swarm_runtime::model::tube::CurveTube;
use swarm_runtime::wire::msg::{
    Command, Header, Neighbors, Odometry, FLAG_ACTIVE, FLAG_FALLBACK_BRAKE, FLAG_FALLBACK_HOLD, FLAG_NO_COMMAND,
};

use crate::inputs::{self, Decision, StreamGuard, StreamState};
use crate::law::{self, Action, Controller, Tick};

mod waits;
pub use waits::{timer_lead_ns, InputWait, WaitAction, Wake, LIVENESS_EVERY_NS};

use swarm_runtime::model::counters::AgentCounters;
use swarm_runtime::model::Stepping;

/// What reached the agent on one of its input streams ([`Agent::offer`]).
#[derive(Debug, Clone, Copy)]
pub enum Input<'s> {
    /// An odometry sample of its robot.
    Odometry(&'s Odometry),
    /// A neighbours sample of its robot (a lock-step placeholder included).
    Neighbors(&'s Neighbors),
    /// `count` samples of `stream` came from process `pid` (`None`: already gone when looked
    /// at), not from `owner`, the publisher the launcher registered; the subscriber set them
    /// aside unread.
    Strangers { stream: RobotTopic, count: u64, pid: Option<u32>, owner: Option<u32> },
}

/// Robot `robot`'s agent: controller, input guards, neighbour delay, stalls, counters.
#[derive(Debug)]
pub struct Agent<'a> {
    robot: usize,
    prep: &'a Prepared,
    tube: &'a CurveTube,
    ctrl: Box<dyn Controller>,
    k_v: f64,
    lockstep: bool,
    period_ns: u64,
    /// The world's last step is total_steps − 1: a tick at or past this has no step to act on.
    end_ns: u64,
    odometry: StreamGuard<Odometry>,
    neighbors: StreamGuard<Neighbors>,
    /// The simulated sensor's added delay (0 for an external neighbours stream).
    nbr_delay_ns: u64,
    /// The newest tick the neighbours stream has passed (a sample of t − delay, or a placeholder).
    nbr_tick: Option<u64>,
    /// The newest control tick whose odometry sample the link lost.
    odom_lost_tick: Option<u64>,
    /// The scenario's link: which received samples are lost.
    link: &'a Link,
    /// The newest tick acted on (lock-step: ticks are taken in order, each once).
    last_tick: Option<u64>,
    stalls: Windows,
    /// Realtime: the current tick by the agent's own clock ([`Agent::set_clock`]).
    clock_ns: Option<u64>,
    /// Realtime: the tick the timer woke the agent for ([`Agent::on_timer`]).
    timer_tick_ns: u64,
    /// Lock-step: the wall time (ns) an outside stream is waited for at a tick.
    input_timeout_ns: u64,
    /// Physics step (ns) and swarm size (the realtime timer's lead).
    dt_ns: u64,
    robots: usize,
    /// Per stream: it comes from the run's own (simulated) publisher, a trusted clock in lock-step.
    sim_odometry: bool,
    sim_neighbors: bool,
    events: Vec<FaultEvent>,
    /// The strangers already evented, per stream (one `input_rejected` event each).
    strangers: Vec<(RobotTopic, Option<u32>)>,
    ticks: u64,
    stalled_ticks: u64,
    brakes: u64,
    holds: u64,
    idle: bool,
}

impl<'a> Agent<'a> {
    /// Robot `robot`'s agent for the prepared scenario with the scenario's built-in controller
    /// ([`law::builtin`]), nothing received yet. `lockstep`: the world is the clock (every tick
    /// is answered, a stall answers `FLAG_NO_COMMAND`).
    pub fn new(prep: &'a Prepared, robot: usize, stepping: Stepping) -> Self {
        Self::with_controller(prep, robot, stepping, law::builtin(prep, robot))
    }

    /// [`Agent::new`] around the control law `ctrl` (everything else — guards, fallbacks,
    /// stalls, stamping, counters — unchanged).
    pub fn with_controller(prep: &'a Prepared, robot: usize, stepping: Stepping, ctrl: Box<dyn Controller>) -> Self {
        let sc = &prep.scenario;
        let lockstep = stepping.is_lockstep();
        let external = sc.is_external(RobotTopic::Neighbors, robot);
        Self {
            robot,
            prep,
            tube: &prep.tube,
            ctrl,
            k_v: sc.controller.k_v,
            lockstep,
            period_ns: sc.timing.control_period_ns(),
            end_ns: sc.total_steps() * sc.timing.dt_ns(),
            odometry: StreamGuard::new(robot),
            neighbors: StreamGuard::new(robot),
            nbr_delay_ns: if external { 0 } else { ns(sc.faults.sensor_delay_s) },
            nbr_tick: None,
            odom_lost_tick: None,
            link: &prep.link,
            last_tick: None,
            stalls: Windows::agent_stalls(&sc.faults, sc.robots),
            clock_ns: None,
            timer_tick_ns: 0,
            input_timeout_ns: Duration::from_secs_f64(sc.timing.lockstep_input_timeout_s).as_nanos() as u64,
            dt_ns: sc.timing.dt_ns(),
            robots: sc.robots,
            sim_odometry: !sc.is_external(RobotTopic::Odometry, robot),
            sim_neighbors: !external,
            events: Vec::new(),
            strangers: Vec::new(),
            ticks: 0,
            stalled_ticks: 0,
            brakes: 0,
            holds: 0,
            idle: false,
        }
    }

    /// The robot this agent controls.
    pub fn robot(&self) -> usize {
        self.robot
    }

    /// The name of its control law ([`Controller::name`]).
    pub fn controller_name(&self) -> &str {
        self.ctrl.name()
    }

    /// Realtime: the agent's own clock (simulated time since the common start) when it reads its
    /// inputs; the inputs' stamp window is measured from it.
    pub(crate) fn set_clock(&mut self, t_ns: u64) {
        self.clock_ns = Some(t_ns);
    }

    /// The latest sample time a sample of a stream may carry now (docs/MODEL.md §8.4), `sim`:
    /// the stream comes from the run's own publisher. The current tick plus
    /// [`inputs::AHEAD_PERIODS`] control periods, the current tick being, in realtime, the
    /// agent's clock ([`Agent::set_clock`]; no window without it); in lock-step, where the world
    /// is the clock, the newest tick the agent acted on or a simulated stream announced (0 before
    /// any). A simulated stream in lock-step is that clock and has no window.
    pub(crate) fn horizon_ns(&self, sim: bool) -> Option<u64> {
        let now = match self.clock_ns {
            Some(t) => t,
            None if !self.lockstep || sim => return None,
            None => {
                let odom = self.odometry.newest_time().filter(|_| self.sim_odometry);
                let nbr = self.nbr_tick.filter(|_| self.sim_neighbors);
                [self.last_tick, odom, nbr].into_iter().flatten().max().unwrap_or(0)
            }
        };
        Some(now.saturating_add(inputs::AHEAD_PERIODS * self.period_ns))
    }

    /// What reached the agent: a sample is validated and kept (or counted as rejected or lost
    /// on the link); a stranger's samples are counted as `unauthorised`, never used.
    pub fn offer(&mut self, input: Input<'_>) {
        match input {
            Input::Odometry(o) => self.offer_odometry(o),
            Input::Neighbors(n) => self.offer_neighbors(n),
            Input::Strangers { stream, count, pid, owner } => {
                self.unauthorised(stream, count, pid, owner);
            }
        }
    }

    /// A received odometry sample: validated by the guard (a rejection is counted, never used).
    /// One the link lost is not offered; lost at a control tick, it is counted and says that the
    /// stream passed that tick (which then finds the odometry stale).
    fn offer_odometry(&mut self, o: &Odometry) {
        let h = self.horizon_ns(self.sim_odometry);
        if self.link.loses(RobotTopic::Odometry, self.robot, o) {
            let t = o.header.sample_time_ns;
            if t.is_multiple_of(self.period_ns) && h.is_none_or(|h| t <= h) {
                self.odometry.link_lost += 1;
                self.odom_lost_tick = Some(self.odom_lost_tick.map_or(t, |k| k.max(t)));
            }
            return;
        }
        let _ = self.odometry.offer_within(o, h);
    }

    /// A received neighbours sample. A lock-step placeholder (the simulated sensor dropped the
    /// sample, or its delay has nothing yet) and a sample the link lost (counted) are not offered
    /// to the guard; every kind advances
    /// the newest tick the stream has passed (a sample of sample time s stands for s + delay).
    fn offer_neighbors(&mut self, n: &Neighbors) {
        let h = self.horizon_ns(self.sim_neighbors);
        let ahead = |t: u64| h.is_some_and(|h| t > h);
        let t = if n.is_placeholder() {
            if ahead(n.header.sample_time_ns) {
                return; // a stamp from the future announces no tick
            }
            n.header.sample_time_ns
        } else if self.link.loses(RobotTopic::Neighbors, self.robot, n) {
            // lost on the link: a placeholder for the tick it stood for
            if ahead(n.header.sample_time_ns) {
                return;
            }
            self.neighbors.link_lost += 1;
            n.header.sample_time_ns.saturating_add(self.nbr_delay_ns)
        } else if self.neighbors.offer_within(n, h).is_err_and(|r| r == inputs::Rejection::Ahead) {
            return;
        } else {
            n.header.sample_time_ns.saturating_add(self.nbr_delay_ns)
        };
        self.nbr_tick = Some(self.nbr_tick.map_or(t, |k| k.max(t)));
    }

    /// Lock-step: the newest control tick the inputs announce (a valid sample's time on a
    /// control tick, or an odometry sample of one the link lost) that has not been acted on.
    pub fn pending_tick(&self) -> Option<u64> {
        let is_new = |t: &u64| t.is_multiple_of(self.period_ns) && self.last_tick.is_none_or(|l| *t > l);
        [self.odometry.newest_time(), self.neighbors.newest_time(), self.odom_lost_tick]
            .into_iter()
            .flatten()
            .filter(is_new)
            .max()
    }

    /// Has the odometry stream brought a sample of tick `t_ns` (or later), a rejected one, or
    /// passed the tick with a sample the link lost?
    pub(crate) fn odometry_ready(&self, t_ns: u64) -> bool {
        self.odometry.has_time(t_ns)
            || self.odometry.rejected_since_tick()
            || self.odom_lost_tick.is_some_and(|k| k >= t_ns)
    }

    /// Has the neighbours stream delivered what tick `t_ns` needs, or a rejected sample? In
    /// lock-step: it passed tick t (a sample of t − delay or a placeholder); realtime: it brought
    /// a sample of t − delay or later.
    pub(crate) fn neighbors_ready(&self, t_ns: u64) -> bool {
        let passed = if self.lockstep {
            self.nbr_tick.is_some_and(|k| k >= t_ns)
        } else {
            self.neighbors.has_time(t_ns.saturating_sub(self.nbr_delay_ns))
        };
        passed || self.neighbors.rejected_since_tick()
    }

    /// The newest valid neighbour set if it is the one tick `t_ns` is computed from (sample time
    /// t − delay).
    pub(crate) fn neighbors_of_tick(&self, t_ns: u64) -> Option<&Neighbors> {
        let t_n = t_ns.saturating_sub(self.nbr_delay_ns);
        self.neighbors.newest().filter(|n| n.header.sample_time_ns == t_n)
    }

    /// Lock-step: `stream` (odometry or neighbours, an outside one) has no living publisher and
    /// brought nothing for tick `t_ns`: the tick closes with it silent, so the fallback applies
    /// from this tick (neighbours: brake; odometry: hold) until a valid sample of it comes
    /// again. Returns the `stream_lost` event when this starts a loss (None if already lost).
    pub(crate) fn stream_lost(&mut self, stream: RobotTopic, t_ns: u64) -> Option<FaultEvent> {
        let started = match stream {
            RobotTopic::Odometry => self.odometry.mark_lost(t_ns),
            RobotTopic::Neighbors => self.neighbors.mark_lost(t_ns),
            RobotTopic::Command => false,
        };
        if !started {
            return None;
        }
        // the fallback of an unusable stream (inputs::decide)
        let what = if stream == RobotTopic::Odometry { "holds" } else { "brakes" };
        let detail = format!("{}: its outside publisher is gone; the agent stops waiting and {what}", stream.suffix());
        let e = FaultEvent::at(t_ns, Some(self.robot), FaultKind::StreamLost, detail);
        self.events.push(e.clone());
        Some(e)
    }

    /// Lock-step: was `stream` found without a living publisher, no valid sample since?
    pub(crate) fn is_lost(&self, stream: RobotTopic) -> bool {
        match stream {
            RobotTopic::Odometry => self.odometry.is_lost(),
            RobotTopic::Neighbors => self.neighbors.is_lost(),
            RobotTopic::Command => false,
        }
    }

    /// `n` samples of `stream` came from process `pid` (`None`: already gone when looked at),
    /// not from `owner`, the one the launcher registered: rejected as `unauthorised` and
    /// counted; they never reach the stream's guard, so they neither set its reference nor
    /// close or announce a tick. Returns the `input_rejected` event the first time a process
    /// is refused on the stream.
    fn unauthorised(&mut self, stream: RobotTopic, n: u64, pid: Option<u32>, owner: Option<u32>) -> Option<FaultEvent> {
        match stream {
            RobotTopic::Odometry => self.odometry.refuse_unauthorised(n),
            RobotTopic::Neighbors => self.neighbors.refuse_unauthorised(n),
            RobotTopic::Command => return None,
        }
        if self.strangers.contains(&(stream, pid)) {
            return None;
        }
        self.strangers.push((stream, pid));
        let who = pid.map_or("a publisher already gone".to_string(), |p| format!("process {p}"));
        let registered = owner.map_or("none".to_string(), |p| format!("process {p}"));
        let detail = format!(
            "unauthorised: {} from {who}, not robot {}'s registered publisher ({registered}); its samples are dropped",
            stream.suffix(),
            self.robot
        );
        let t_ns = self.clock_ns.or(self.last_tick).unwrap_or(0);
        let e = FaultEvent::at(t_ns, Some(self.robot), FaultKind::InputRejected, detail);
        self.events.push(e.clone());
        Some(e)
    }

    /// Lock-step: the wait for `stream` at this tick ran out the input timeout.
    pub(crate) fn input_timed_out(&mut self, stream: RobotTopic) {
        match stream {
            RobotTopic::Odometry => self.odometry.timed_out += 1,
            RobotTopic::Neighbors => self.neighbors.timed_out += 1,
            RobotTopic::Command => {}
        }
    }

    /// Is tick `t_ns` inside one of this agent's injected stall windows? (No state change; the
    /// process does not even read its inputs then, in realtime.)
    pub(crate) fn is_stalled(&self, t_ns: u64) -> bool {
        self.stalls.contains(self.robot, t_ns)
    }

    /// Is tick `t_ns` before the end of the run (the world still has a step for it)?
    pub(crate) fn in_run(&self, t_ns: u64) -> bool {
        t_ns < self.end_ns
    }

    /// One control tick at `t_ns` on the newest valid inputs. `None` when nothing is sent:
    /// tick at or past the end of the run, realtime stall, realtime start-up (a stream has
    /// brought nothing yet), idle (the robot has passed). Lock-step stall of an active robot →
    /// a command with `FLAG_NO_COMMAND` (the world keeps ageing the old one).
    pub fn tick(&mut self, t_ns: u64) -> Option<Command> {
        if !self.in_run(t_ns) {
            return None;
        }
        self.last_tick = Some(t_ns);
        if self.stall(t_ns) {
            self.stalled_ticks += 1;
            return self.lockstep.then(|| Command {
                header: Header { sample_time_ns: t_ns, ..Default::default() },
                flags: FLAG_NO_COMMAND,
                ..Default::default()
            });
        }
        self.ticks += 1;
        if self.passed() {
            // retired for good (docs/MODEL.md §2.5): the agent idles and its streams are no
            // longer judged. In lock-step the world no longer waits for it, so it may lag behind
            // an outside stream's ticks and find no new odometry for them (the world ran ahead,
            // or ended): judged, those ticks made the odometry silent and the agent "hold"
            self.idle = true;
            return None;
        }
        self.act(t_ns)
    }

    /// Has the robot passed the finishing line (its newest valid odometry is not active)? An
    /// open tube's robot never comes back, so this is for good.
    fn passed(&self) -> bool {
        self.odometry.newest().is_some_and(|o| o.flags & FLAG_ACTIVE == 0)
    }

    /// Observes the stall windows at tick `t_ns` (events at their start and end); lock-step
    /// stalls only an active robot's agent.
    fn stall(&mut self, t_ns: u64) -> bool {
        let active = self.odometry.newest().is_some_and(|o| o.flags & FLAG_ACTIVE != 0);
        (!self.lockstep || active) && self.stalls.observe(self.robot, t_ns, &mut self.events)
    }

    /// Closes tick `t_ns` on both guards, decides, computes and stamps the command.
    fn act(&mut self, t_ns: u64) -> Option<Command> {
        let need = self.lockstep.then_some(t_ns);
        let silent_before = (self.odometry.silent_events, self.neighbors.silent_events);
        let os = self.odometry.end_tick(t_ns, need);
        let ns = self.neighbors.end_tick(t_ns, need.map(|t| t.saturating_sub(self.nbr_delay_ns)));
        if self.odometry.silent_events > silent_before.0 && !self.odometry.is_lost() {
            self.went_silent(RobotTopic::Odometry, t_ns);
        }
        if self.neighbors.silent_events > silent_before.1 && !self.neighbors.is_lost() {
            self.went_silent(RobotTopic::Neighbors, t_ns);
        }
        if !self.lockstep && (os == StreamState::Missing || ns == StreamState::Missing) {
            // realtime start-up: nothing arrived yet on a stream (for less than the silence
            // deadline); no command, the world holds zero
            return None;
        }
        let decision = inputs::decide(os, ns);
        let od = self.odometry.newest().copied().unwrap_or_default();
        let nb = self.neighbors.newest().copied().unwrap_or_default();
        let active = od.flags & FLAG_ACTIVE != 0;
        if decision != Decision::Hold && !active {
            self.idle = true;
            return None;
        }
        let (out, flags) = self.output(t_ns, decision, &od, &nb, active);
        Some(stamp(t_ns, &out, flags, &od, &nb))
    }

    /// The `stream_silent` event of `stream` going silent at tick `t_ns` (a lost stream has its
    /// `stream_lost` event instead).
    fn went_silent(&mut self, stream: RobotTopic, t_ns: u64) {
        let what = if stream == RobotTopic::Odometry { "holds" } else { "brakes" };
        let detail = format!(
            "{}: no valid sample for {} control periods; the agent {what}",
            stream.suffix(),
            inputs::SILENT_AFTER_PERIODS
        );
        self.events.push(FaultEvent::at(t_ns, Some(self.robot), FaultKind::StreamSilent, detail));
    }

    /// The controller's output, or the fallback's (which resets the controller's history).
    fn output(&mut self, t_ns: u64, decision: Decision, od: &Odometry, nb: &Neighbors, active: bool) -> (Action, u32) {
        match decision {
            Decision::Control => {
                let p_hat = od.p_hat.into();
                let frame = self.tube.project(&p_hat);
                let tick = Tick {
                    robot: self.robot,
                    t_ns,
                    p_hat,
                    v_hat: od.v_hat.into(),
                    frame: &frame,
                    neighbors: nb.valid(),
                    active,
                    prep: self.prep,
                };
                (self.ctrl.step(&tick), 0)
            }
            Decision::Brake => {
                self.brakes += 1;
                self.ctrl.reset();
                let out = inputs::brake(self.k_v, od.v_hat.into());
                (Action { a_c: out.a_c, v_c: out.v_c }, FLAG_FALLBACK_BRAKE)
            }
            Decision::Hold => {
                self.holds += 1;
                self.ctrl.reset();
                let out = inputs::hold();
                (Action { a_c: out.a_c, v_c: out.v_c }, FLAG_FALLBACK_HOLD)
            }
        }
    }

    /// Counters for the statistics.
    pub fn counters(&self) -> AgentCounters {
        AgentCounters {
            ticks: self.ticks,
            stalled_ticks: self.stalled_ticks,
            fallback_brake_ticks: self.brakes,
            fallback_hold_ticks: self.holds,
            stale_inputs: self.odometry.stale_ticks + self.neighbors.stale_ticks,
            idle_at_end: self.idle,
            odometry: self.odometry.counters(),
            neighbors: self.neighbors.counters(),
        }
    }

    /// The faults counters this agent fills: stalled ticks, samples the link lost.
    pub fn fault_counters(&self) -> FaultCounters {
        FaultCounters {
            agent_stalled_ticks: self.stalled_ticks,
            link_lost_neighbors: self.neighbors.link_lost,
            link_lost_odometry: self.odometry.link_lost,
            ..Default::default()
        }
    }

    /// The fault events so far (stall start and end, lost and silent streams, strangers).
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }
}

/// The command of tick `t_ns`, naming the inputs it was computed from.
fn stamp(t_ns: u64, out: &Action, flags: u32, od: &Odometry, nb: &Neighbors) -> Command {
    Command {
        header: Header { sample_time_ns: t_ns, ..Default::default() },
        a_c: [out.a_c.x, out.a_c.y],
        v_c: [out.v_c.x, out.v_c.y],
        odom_seq: od.header.seq,
        odom_sample_time_ns: od.header.sample_time_ns,
        odom_publish_time_ns: od.header.publish_time_ns,
        nbr_seq: nb.header.seq,
        nbr_sample_time_ns: nb.header.sample_time_ns,
        nbr_publish_time_ns: nb.header.publish_time_ns,
        compute_ns: 0,
        flags,
        _pad: 0,
    }
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

#[cfg(test)]
mod tests;
