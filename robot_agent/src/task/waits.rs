//! When the agent reads its inputs and how long it waits for them (docs/MODEL.md §5, §5.1,
//! §8.4): the policy of the process's loops, decided by the task, so that the process only
//! sleeps, wakes and drains as told.
//!
//! - **Lock-step**, at a tick t ([`Agent::pending_tick`]): per stream, [`Agent::begin_wait`]
//!   then [`Agent::waited`] after every wait, until [`WaitAction::Done`]. A simulated stream is
//!   waited for without a deadline (the world is the clock). An outside one gets
//!   `timing.lockstep_input_timeout_s` of wall time, in slices of [`LIVENESS_EVERY_NS`] after
//!   each of which its publisher must still live; one found without a living publisher is *lost*
//!   ([`Agent::stream_lost`]: the tick closes with it silent), and a lost stream whose publisher
//!   is still gone is not waited for. An outside stream's samples are judged against the world's
//!   clock as the agent's simulated stream tells it ([`Agent::clock_stream`]).
//! - **Realtime**, at each timer wake-up for tick t ([`Agent::on_timer`]): idle past the end
//!   of the run; a stalled agent acts without reading; otherwise it waits up to
//!   [`timer_lead_ns`] + 2·dt for the neighbours of t, reading its clock before each read
//!   ([`Agent::on_time`]).

use swarm_runtime::model::scenario::RobotTopic;

use super::Agent;

/// Lock-step: how often (wall ns) a wait for an outside stream checks that the stream's
/// publisher lives.
pub const LIVENESS_EVERY_NS: u64 = 20_000_000;

/// How far (ns) robot `robot`'s realtime timer runs ahead of its control ticks, in a swarm of
/// `robots`: the agents' wake-ups are spread evenly over the middle half of the physics step
/// before each tick, dt/4 + robot·(dt/2)/robots, robot 0 last (docs/MODEL.md §5.1). Each agent is
/// then asleep on its neighbours before the world publishes the state they come from; its
/// timer's wake-up falls between two of the world's (and the sensor's), and not at the same
/// instant as the other agents' (which would take the cores in turn, the last ones close to the
/// tick).
pub fn timer_lead_ns(dt_ns: u64, robot: usize, robots: usize) -> u64 {
    let robots = robots.max(1) as u64;
    let robot = (robot as u64).min(robots - 1);
    dt_ns / 4 + robot * (dt_ns / 2) / robots
}

/// One lock-step wait for an input stream at a tick ([`Agent::begin_wait`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputWait {
    /// The stream waited for.
    pub stream: RobotTopic,
    /// The tick (ns of simulated time) it must deliver for.
    pub t_ns: u64,
    /// The wall time (ns) the wait may take; `None`: no deadline (a simulated stream).
    timeout_ns: Option<u64>,
}

/// What the process does next in a lock-step wait for an input stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitAction {
    /// Sleep until a sample of the stream arrives (drain it to the agent) and the stream has
    /// what the tick needs ([`Agent::ready`]), for at most `for_ns` of wall time (`None`: no
    /// deadline; a stop request still ends it); then tell [`Agent::waited`].
    Wait { for_ns: Option<u64> },
    /// The stream has what the tick needs, or the tick closes without it (timed out, lost).
    Done,
}

/// What the realtime process does at a timer wake-up ([`Agent::on_timer`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The tick lies at or past the end of the run (the world has no step for it): nothing.
    Idle,
    /// Act now without reading the inputs (an injected stall).
    Act,
    /// Wait up to `for_ns` of wall time for the neighbours of the tick ([`Agent::ready`]),
    /// draining them as they come, then drain the odometry, then act. Tell [`Agent::on_time`]
    /// the clock before each drain.
    Read { for_ns: u64 },
}

impl Agent<'_> {
    /// Has `stream` delivered what tick `t_ns` needs (or a rejected sample)?
    pub(crate) fn ready(&self, stream: RobotTopic, t_ns: u64) -> bool {
        match stream {
            RobotTopic::Odometry => self.odometry_ready(t_ns),
            _ => self.neighbors_ready(t_ns),
        }
    }

    /// Does `stream` come from an outside publisher (not the run's world or relative sensor)?
    pub(crate) fn is_outside(&self, stream: RobotTopic) -> bool {
        match stream {
            RobotTopic::Odometry => !self.sim_odometry,
            _ => !self.sim_neighbors,
        }
    }

    /// Lock-step: the stream to drain before each sample of `stream` is offered, if any — the
    /// agent's other stream when `stream` is an outside one and the other is simulated. So the
    /// stamp window ([`Agent::horizon_ns`]) is measured from the world's clock as it was when
    /// the sample arrived, not as it was when a preempted agent last looked. The world
    /// publishes a step's odometry before its truth, and an outside sensor answers the truth,
    /// so its sample of tick t never finds the agent without the odometry of t — which matters
    /// once the robot passed: the world no longer waits for its agent and may be ticks ahead of
    /// it. (An outside odometry stream is judged against the simulated neighbours, which the
    /// relative sensor publishes after the truth: that clock may lag by the sensor's latency.)
    pub(crate) fn clock_stream(&self, stream: RobotTopic) -> Option<RobotTopic> {
        let other = match stream {
            RobotTopic::Odometry => RobotTopic::Neighbors,
            _ => RobotTopic::Odometry,
        };
        (self.lockstep && self.is_outside(stream) && !self.is_outside(other)).then_some(other)
    }

    /// Lock-step, tick `t_ns`: the wait for `stream` begins. `alive` tells whether the stream's
    /// publisher lives (asked only of a lost outside stream). Returns the wait and its first
    /// action (always a [`WaitAction::Wait`], of 0 ns for a lost stream still without a
    /// publisher: what is there is taken, no wait).
    pub(crate) fn begin_wait(
        &self,
        stream: RobotTopic,
        t_ns: u64,
        alive: impl FnOnce() -> bool,
    ) -> (InputWait, WaitAction) {
        let timeout_ns = match self.is_outside(stream) {
            false => None,
            true if self.is_lost(stream) && !alive() => Some(0),
            true => Some(self.input_timeout_ns),
        };
        let w = InputWait { stream, t_ns, timeout_ns };
        (w, WaitAction::Wait { for_ns: timeout_ns.map(|t| t.min(LIVENESS_EVERY_NS)) })
    }

    /// Lock-step: the process waited for `w`'s stream, `waited_ns` of wall time since the wait
    /// began. Ready: done. An outside stream without a living publisher (`alive`, asked only
    /// then) is lost: done ([`Agent::stream_lost`]). Out of time: done, the timeout counted.
    /// Otherwise: wait on, the next slice.
    pub(crate) fn waited(&mut self, w: &InputWait, waited_ns: u64, alive: impl FnOnce() -> bool) -> WaitAction {
        let Some(timeout_ns) = w.timeout_ns else { return WaitAction::Done };
        if self.ready(w.stream, w.t_ns) {
            return WaitAction::Done;
        }
        if !alive() {
            self.stream_lost(w.stream, w.t_ns);
            return WaitAction::Done;
        }
        if waited_ns >= timeout_ns {
            if timeout_ns > 0 {
                self.input_timed_out(w.stream);
            }
            return WaitAction::Done;
        }
        WaitAction::Wait { for_ns: Some((timeout_ns - waited_ns).min(LIVENESS_EVERY_NS)) }
    }

    /// How far (ns) this agent's realtime timer runs ahead of its ticks ([`timer_lead_ns`]).
    pub(crate) fn timer_lead_ns(&self) -> u64 {
        timer_lead_ns(self.dt_ns, self.robot, self.robots)
    }

    /// Realtime: the timer woke the agent for tick `t_ns`: what to do ([`Wake`]).
    pub(crate) fn on_timer(&mut self, t_ns: u64) -> Wake {
        if !self.in_run(t_ns) {
            return Wake::Idle;
        }
        self.timer_tick_ns = t_ns;
        // a stalled agent does not even read its inputs
        if self.is_stalled(t_ns) {
            return Wake::Act;
        }
        Wake::Read { for_ns: self.timer_lead_ns() + 2 * self.dt_ns }
    }

    /// Realtime: the agent's clock now, `since_start_ns` of monotonic time since the run's
    /// common start, read before each drain of its inputs. The current tick by its clock is
    /// never before the tick it is closing ([`Agent::on_timer`]): an agent woken late or
    /// preempted on a loaded machine reads the world's newer samples, which are not from the
    /// future.
    pub(crate) fn on_time(&mut self, since_start_ns: u64) {
        self.set_clock(self.timer_tick_ns.max(since_start_ns));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_agents_timers_spread_over_the_middle_half_of_the_step_before_the_tick() {
        let dt = 1_000_000;
        let leads: Vec<u64> = (0..10).map(|i| timer_lead_ns(dt, i, 10)).collect();
        assert_eq!(leads[0], 250_000);
        assert_eq!(leads[9], 700_000);
        assert!(leads.windows(2).all(|w| w[1] - w[0] == 50_000), "{leads:?}");
        for n in [1, 2, 6, 128] {
            for i in 0..n {
                let l = timer_lead_ns(dt, i, n);
                assert!((dt / 4..3 * dt / 4).contains(&l), "robot {i} of {n}: {l}");
            }
        }
        assert_eq!(timer_lead_ns(dt, 0, 1), 250_000);
    }

    use swarm_runtime::model::faults::Window;
    use swarm_runtime::model::scenario::{Prepared, Scenario, Source};
    use swarm_runtime::wire::msg::{Header, Neighbors, Odometry, FLAG_ACTIVE, FLAG_FALLBACK_BRAKE};

    use swarm_runtime::model::Stepping;

    const T: u64 = 20_000_000;
    const TIMEOUT_NS: u64 = 5_000_000_000; // paper-sim: timing.lockstep_input_timeout_s = 5

    fn prep(edit: impl FnOnce(&mut Scenario)) -> Prepared {
        let mut sc = Scenario::paper_sim();
        edit(&mut sc);
        sc.prepare().unwrap()
    }

    fn outside_neighbours() -> Prepared {
        prep(|sc| sc.set_source(RobotTopic::Neighbors, 0, Source::External))
    }

    fn od(t: u64) -> Odometry {
        let header = Header { sample_time_ns: t, ..Default::default() };
        Odometry { header, flags: FLAG_ACTIVE, ..Default::default() }
    }

    fn nb(t: u64) -> Neighbors {
        Neighbors { header: Header { sample_time_ns: t, ..Default::default() }, ..Default::default() }
    }

    #[test]
    fn a_simulated_stream_is_waited_for_without_a_deadline() {
        let p = prep(|_| {});
        let mut a = Agent::new(&p, 0, Stepping::Lockstep);
        let (w, first) =
            a.begin_wait(RobotTopic::Neighbors, 0, || panic!("a simulated stream's publisher is not asked"));
        assert_eq!(first, WaitAction::Wait { for_ns: None });
        // a wait without a deadline ends with the sample (or a stop): done either way
        assert_eq!(a.waited(&w, 10 * TIMEOUT_NS, || panic!("not asked")), WaitAction::Done);
        assert_eq!(a.counters().neighbors.timed_out, 0);
        assert!((a.clock_stream(RobotTopic::Odometry), a.clock_stream(RobotTopic::Neighbors)) == (None, None));
    }

    #[test]
    fn an_outside_stream_is_waited_for_in_liveness_slices_until_the_timeout() {
        let p = outside_neighbours();
        let mut a = Agent::new(&p, 0, Stepping::Lockstep);
        assert!(a.is_outside(RobotTopic::Neighbors) && !a.is_outside(RobotTopic::Odometry));
        // its samples are judged against the simulated odometry, the world's clock
        assert_eq!(a.clock_stream(RobotTopic::Neighbors), Some(RobotTopic::Odometry));
        assert_eq!(a.clock_stream(RobotTopic::Odometry), None);
        let (w, first) = a.begin_wait(RobotTopic::Neighbors, T, || panic!("not lost: not asked"));
        assert_eq!(first, WaitAction::Wait { for_ns: Some(LIVENESS_EVERY_NS) });
        let slice = |left: u64| WaitAction::Wait { for_ns: Some(left.min(LIVENESS_EVERY_NS)) };
        assert_eq!(a.waited(&w, LIVENESS_EVERY_NS, || true), slice(TIMEOUT_NS - LIVENESS_EVERY_NS));
        assert_eq!(a.waited(&w, TIMEOUT_NS - 5, || true), slice(5));
        assert_eq!(a.waited(&w, TIMEOUT_NS, || true), WaitAction::Done);
        assert_eq!(a.counters().neighbors.timed_out, 1, "the timeout is counted");
        // the sample arrives: done at once
        a.offer_neighbors(&nb(T));
        let (w, _) = a.begin_wait(RobotTopic::Neighbors, T, || true);
        assert_eq!(a.waited(&w, 0, || panic!("ready: not asked")), WaitAction::Done);
        assert!(a.events().is_empty());
    }

    #[test]
    fn an_outside_stream_without_a_living_publisher_is_lost_and_then_not_waited_for() {
        let p = outside_neighbours();
        let mut a = Agent::new(&p, 0, Stepping::Lockstep);
        a.offer_odometry(&od(T));
        let (w, _) = a.begin_wait(RobotTopic::Neighbors, T, || true);
        assert_eq!(a.waited(&w, 1_000, || false), WaitAction::Done);
        assert!(a.is_lost(RobotTopic::Neighbors));
        assert_eq!(a.events()[0].event, swarm_runtime::model::faults::FaultKind::StreamLost);
        // the tick closes with it silent: brake at once
        assert_eq!(a.tick(T).unwrap().flags, FLAG_FALLBACK_BRAKE);
        // next tick, still no publisher: take what is there, no wait, no timeout counted
        a.offer_odometry(&od(2 * T));
        let (w, first) = a.begin_wait(RobotTopic::Neighbors, 2 * T, || false);
        assert_eq!(first, WaitAction::Wait { for_ns: Some(0) });
        assert_eq!(a.waited(&w, 0, || true), WaitAction::Done);
        assert_eq!(a.counters().neighbors.timed_out, 0);
        // a publisher is back: the full wait again
        let (_, first) = a.begin_wait(RobotTopic::Neighbors, 2 * T, || true);
        assert_eq!(first, WaitAction::Wait { for_ns: Some(LIVENESS_EVERY_NS) });
        assert_eq!(a.events().len(), 1, "one loss, one event");
    }

    #[test]
    fn the_realtime_timer_idles_past_the_end_and_a_stalled_agent_acts_without_reading() {
        let p = prep(|sc| {
            sc.duration_s = 0.1;
            sc.faults.agent_stall = vec![Window { robot: 3, start_s: 0.04, duration_s: 0.02 }];
        });
        let mut a = Agent::new(&p, 3, Stepping::Realtime);
        let read = Wake::Read { for_ns: timer_lead_ns(1_000_000, 3, 6) + 2_000_000 };
        let wakes: Vec<Wake> = (0..7).map(|k| a.on_timer(k * T)).collect();
        assert_eq!(wakes, [read, read, Wake::Act, read, read, Wake::Idle, Wake::Idle]);
        assert_eq!(a.timer_lead_ns(), timer_lead_ns(1_000_000, 3, 6));
    }

    #[test]
    fn the_realtime_clock_is_never_before_the_tick_being_closed() {
        let p = prep(|_| {});
        let mut a = Agent::new(&p, 0, Stepping::Realtime);
        assert_eq!(a.horizon_ns(false), None, "no clock yet: no window");
        a.on_timer(3 * T);
        // woken early (the timer's lead): the clock is the tick
        a.on_time(3 * T - 400_000);
        assert_eq!(a.horizon_ns(false), Some(4 * T));
        // woken late, a loaded machine: the clock is now
        a.on_time(3 * T + 7_000_000);
        assert_eq!(a.horizon_ns(false), Some(4 * T + 7_000_000));
    }
}
