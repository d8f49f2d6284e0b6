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

use swarm_runtime::scenario::RobotTopic;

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
    pub fn ready(&self, stream: RobotTopic, t_ns: u64) -> bool {
        match stream {
            RobotTopic::Odometry => self.odometry_ready(t_ns),
            _ => self.neighbors_ready(t_ns),
        }
    }

    /// Does `stream` come from an outside publisher (not the run's world or relative sensor)?
    pub fn is_outside(&self, stream: RobotTopic) -> bool {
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
    pub fn clock_stream(&self, stream: RobotTopic) -> Option<RobotTopic> {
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
    pub fn begin_wait(&self, stream: RobotTopic, t_ns: u64, alive: impl FnOnce() -> bool) -> (InputWait, WaitAction) {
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
    pub fn waited(&mut self, w: &InputWait, waited_ns: u64, alive: impl FnOnce() -> bool) -> WaitAction {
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
    pub fn timer_lead_ns(&self) -> u64 {
        timer_lead_ns(self.dt_ns, self.robot, self.robots)
    }

    /// Realtime: the timer woke the agent for tick `t_ns`: what to do ([`Wake`]).
    pub fn on_timer(&mut self, t_ns: u64) -> Wake {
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
    pub fn on_time(&mut self, since_start_ns: u64) {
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
}
