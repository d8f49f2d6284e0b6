//! What an agent does with its inputs before the controller sees them: validation of every
//! odometry and neighbours sample (a real sensor may publish anything), a deadline on each
//! stream, and the safe fallback when an input cannot be used. Pure computation; the
//! `robot_agent` process feeds it the samples it receives.
//!
//! # Validation ([`check_odometry`], [`check_neighbors`])
//! A sample is rejected — counted, never used — when
//! * `header.source` is not the agent's robot index ([`Rejection::WrongSource`]);
//! * a neighbours `count` exceeds [`NEIGHBOR_CAPACITY`] ([`Rejection::CountAboveCapacity`]);
//! * any number the controller would read is NaN or ±∞: p̂, v̂, or p̃/ṽ of the first `count`
//!   neighbours ([`Rejection::NonFinite`]);
//! * its `header.sample_time_ns` is earlier than that of the last accepted sample of the same
//!   stream ([`Rejection::TimeBackwards`]; an equal time is a repeat and accepted);
//! * its `header.sample_time_ns` is past the receiver's acceptance horizon
//!   ([`Rejection::Ahead`], [`StreamGuard::offer_within`], checked first): the agent's current
//!   tick plus [`AHEAD_PERIODS`] control periods (`crate::task::Agent::horizon_ns` says what its
//!   current tick is). So a sample from the future never becomes the reference the next samples
//!   are checked against, nor announces a tick.
//!
//! # Deadline ([`StreamGuard::end_tick`])
//! At every control tick each stream is *fresh* (a valid sample arrived since the last tick — in
//! lock-step: one for this tick's time), *stale* (no new sample, the last valid one is used),
//! *silent* (no new valid sample for [`SILENT_AFTER_PERIODS`] control periods in a row),
//! *rejected* (the newest arrival was malformed) or *missing* (nothing valid ever arrived).
//!
//! # Fallback ([`decide`])
//! * odometry fresh or stale, neighbours fresh or stale → the controller runs;
//! * odometry usable, neighbours rejected, silent or missing → **brake**: v_c = 0, so the
//!   acceleration law gives a_c = k_v·(0 − v̂) = −k_v·v̂ ([`brake`], `FLAG_FALLBACK_BRAKE`);
//! * odometry rejected, silent or missing → **hold**: a_c = 0, v_c = 0 ([`hold`],
//!   `FLAG_FALLBACK_HOLD`) — without a trustworthy v̂ braking against it could accelerate.
//!
//! After a fallback tick the controller's history is reset, so the next controlled tick has no
//! feed-forward jump.

use std::collections::BTreeMap;

use nalgebra::Vector2;
use swarm_runtime::model::counters::StreamCounters;
use swarm_runtime::wire::msg::Message;
use swarm_runtime::wire::msg::{Neighbors, Odometry, NEIGHBOR_CAPACITY};

use crate::controller::ControlOutput;
use crate::terms::TermValues;

/// A stream without a new valid sample for this many control periods in a row is silent.
pub const SILENT_AFTER_PERIODS: u32 = 3;

/// The acceptance window ahead of the receiver's current tick, in control periods: a sample of
/// the next tick may come before the agent has closed the current one, nothing later can.
pub const AHEAD_PERIODS: u64 = 1;

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Rejection {
    /// A number the controller would read is NaN or infinite.
    NonFinite,
    /// `count` is above the capacity of the neighbour table.
    CountAboveCapacity,
    /// `header.sample_time_ns` is before the last accepted sample's.
    TimeBackwards,
    /// `header.source` is not this agent's robot index.
    WrongSource,
    /// `header.sample_time_ns` is past the acceptance horizon (a stamp from the future).
    Ahead,
    /// Published by a process the launcher did not register for the stream (a stranger in the
    /// freed slot of a dead publisher); counted by [`StreamGuard::refuse_unauthorised`], the
    /// sample itself never reaches the guard.
    Unauthorised,
}

impl Rejection {
    /// Every reason, in report order.
    pub const ALL: [Rejection; 6] = [
        Rejection::NonFinite,
        Rejection::CountAboveCapacity,
        Rejection::TimeBackwards,
        Rejection::WrongSource,
        Rejection::Ahead,
        Rejection::Unauthorised,
    ];

    /// Short name (`nonfinite`, …), as `StreamCounters::rejections` names the reasons.
    pub fn key(self) -> &'static str {
        match self {
            Rejection::NonFinite => "nonfinite",
            Rejection::CountAboveCapacity => "over_capacity",
            Rejection::TimeBackwards => "backwards",
            Rejection::WrongSource => "wrong_source",
            Rejection::Ahead => "ahead",
            Rejection::Unauthorised => "unauthorised",
        }
    }
}

fn finite2(v: &[f64; 2]) -> bool {
    v[0].is_finite() && v[1].is_finite()
}

fn check_time(sample_time: u64, last: Option<u64>) -> Result<(), Rejection> {
    if last.is_some_and(|l| sample_time < l) {
        return Err(Rejection::TimeBackwards);
    }
    Ok(())
}

/// Checks an odometry sample for robot `robot`; `last_sample_time` is the sample time of the
/// last accepted odometry sample.
pub fn check_odometry(o: &Odometry, robot: usize, last_sample_time: Option<u64>) -> Result<(), Rejection> {
    if o.header.source as usize != robot {
        return Err(Rejection::WrongSource);
    }
    if !(finite2(&o.p_hat) && finite2(&o.v_hat)) {
        return Err(Rejection::NonFinite);
    }
    check_time(o.header.sample_time_ns, last_sample_time)
}

/// Checks a neighbours sample for robot `robot`; `last_sample_time` is the sample time of the
/// last accepted neighbours sample.
pub fn check_neighbors(n: &Neighbors, robot: usize, last_sample_time: Option<u64>) -> Result<(), Rejection> {
    if n.header.source as usize != robot {
        return Err(Rejection::WrongSource);
    }
    if n.count as usize > NEIGHBOR_CAPACITY {
        return Err(Rejection::CountAboveCapacity);
    }
    if !n.rel[..n.count as usize].iter().all(|r| finite2(&r.p) && finite2(&r.v)) {
        return Err(Rejection::NonFinite);
    }
    check_time(n.header.sample_time_ns, last_sample_time)
}

/// An input stream of an agent: how to check one of its samples.
pub trait Input: Message {
    /// `odometry` or `neighbors`.
    const STREAM: &'static str;
    /// [`check_odometry`] / [`check_neighbors`].
    fn check(&self, robot: usize, last_sample_time: Option<u64>) -> Result<(), Rejection>;
}

impl Input for Odometry {
    const STREAM: &'static str = "odometry";
    fn check(&self, robot: usize, last: Option<u64>) -> Result<(), Rejection> {
        check_odometry(self, robot, last)
    }
}

impl Input for Neighbors {
    const STREAM: &'static str = "neighbors";
    fn check(&self, robot: usize, last: Option<u64>) -> Result<(), Rejection> {
        check_neighbors(self, robot, last)
    }
}

/// A stream's condition at one control tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamState {
    /// A valid sample arrived since the last tick (lock-step: one of this tick's time).
    Fresh,
    /// No new valid sample, fewer than [`SILENT_AFTER_PERIODS`] ticks in a row: the last valid
    /// one is used.
    Stale,
    /// The newest arrival since the last tick was rejected.
    Rejected,
    /// No new valid sample for [`SILENT_AFTER_PERIODS`] ticks in a row or more.
    Silent,
    /// No valid sample ever arrived.
    Missing,
}

impl StreamState {
    /// The controller may use the stream's newest valid sample.
    pub fn usable(self) -> bool {
        matches!(self, StreamState::Fresh | StreamState::Stale)
    }
}

/// Validation and deadline state of one input stream of robot `robot`'s agent.
#[derive(Debug, Clone)]
pub struct StreamGuard<T: Input> {
    robot: usize,
    newest: Option<T>,
    arrived: bool,
    newest_rejected: bool,
    missed: u32,
    silent: bool,
    /// Lock-step, an outside stream: found without a living publisher, no valid sample since.
    lost: bool,
    /// Samples offered (valid or not).
    pub received: u64,
    /// Rejected samples per reason.
    pub rejected: BTreeMap<Rejection, u64>,
    /// Times the stream went silent.
    pub silent_events: u64,
    /// Tick time (ns) at which it first went silent.
    pub first_silent_ns: Option<u64>,
    /// Times it was found without a living publisher.
    pub lost_events: u64,
    /// Tick time (ns) at which it was first found so.
    pub first_lost_ns: Option<u64>,
    /// Lock-step, an outside stream: ticks whose wait ran out the input timeout.
    pub timed_out: u64,
    /// Ticks that used a stale sample.
    pub stale_ticks: u64,
    /// Ticks at which the stream was not usable (rejected, silent or missing).
    pub unusable_ticks: u64,
    /// Samples the link lost (counted by the agent, never offered).
    pub link_lost: u64,
}

impl<T: Input> StreamGuard<T> {
    /// A guard for robot `robot`'s stream, nothing received yet.
    pub fn new(robot: usize) -> Self {
        Self {
            robot,
            newest: None,
            arrived: false,
            newest_rejected: false,
            missed: 0,
            silent: false,
            lost: false,
            received: 0,
            rejected: BTreeMap::new(),
            silent_events: 0,
            first_silent_ns: None,
            lost_events: 0,
            first_lost_ns: None,
            timed_out: 0,
            stale_ticks: 0,
            unusable_ticks: 0,
            link_lost: 0,
        }
    }

    /// Offers a received sample: accepted (it becomes the newest valid one) or rejected and
    /// counted. No acceptance horizon ([`StreamGuard::offer_within`]).
    pub fn offer(&mut self, sample: &T) -> Result<(), Rejection> {
        self.offer_within(sample, None)
    }

    /// [`StreamGuard::offer`] with an acceptance horizon: a sample whose time is past
    /// `horizon_ns` is rejected ([`Rejection::Ahead`]) before the other checks.
    pub fn offer_within(&mut self, sample: &T, horizon_ns: Option<u64>) -> Result<(), Rejection> {
        self.received += 1;
        let last = self.newest.as_ref().map(|s| s.header().sample_time_ns);
        let ahead = horizon_ns.is_some_and(|h| sample.header().sample_time_ns > h);
        let checked = if ahead { Err(Rejection::Ahead) } else { sample.check(self.robot, last) };
        match checked {
            Ok(()) => {
                self.newest = Some(*sample);
                self.arrived = true;
                self.newest_rejected = false;
                self.lost = false;
                Ok(())
            }
            Err(r) => {
                *self.rejected.entry(r).or_insert(0) += 1;
                // A stamp from the future says nothing about the tick being closed: the honest
                // sample of this tick may still come, so only the other reasons mark the tick's
                // sample as rejected (which lets lock-step close the tick without waiting).
                self.newest_rejected |= r != Rejection::Ahead;
                Err(r)
            }
        }
    }

    /// `n` samples from a process not registered for the stream (a stranger): counted as
    /// received and rejected ([`Rejection::Unauthorised`]), nothing else. They never become the
    /// reference for later samples, and they neither close nor announce a tick.
    pub fn refuse_unauthorised(&mut self, n: u64) {
        self.received += n;
        *self.rejected.entry(Rejection::Unauthorised).or_insert(0) += n;
    }

    /// The newest accepted sample.
    pub fn newest(&self) -> Option<&T> {
        self.newest.as_ref()
    }

    /// Sample time of the newest accepted sample.
    pub fn newest_time(&self) -> Option<u64> {
        self.newest.as_ref().map(|s| s.header().sample_time_ns)
    }

    /// The newest accepted sample is of time `t_ns` or later.
    pub fn has_time(&self, t_ns: u64) -> bool {
        self.newest_time().is_some_and(|s| s >= t_ns)
    }

    /// The newest arrival since the last tick was rejected (no valid sample came after it).
    pub fn rejected_since_tick(&self) -> bool {
        self.newest_rejected
    }

    /// The stream is currently silent.
    pub fn is_silent(&self) -> bool {
        self.silent
    }

    /// Lock-step, at tick `t_ns`: the stream has no living publisher (an outside program ended
    /// or was killed) and nothing for the tick arrived. The tick closes with the stream silent
    /// at once ([`StreamGuard::end_tick`]), not after [`SILENT_AFTER_PERIODS`]: nothing more
    /// can come. Returns true when this starts a loss (the stream was not lost already); a
    /// valid sample ends it (a publisher is back).
    pub fn mark_lost(&mut self, t_ns: u64) -> bool {
        if self.lost {
            return false;
        }
        self.lost = true;
        self.lost_events += 1;
        self.first_lost_ns.get_or_insert(t_ns);
        true
    }

    /// Was the stream found without a living publisher, with no valid sample since?
    pub fn is_lost(&self) -> bool {
        self.lost
    }

    /// Total rejected samples.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }

    /// Closes control tick `t_ns`: the stream's state for it. `need_time`: lock-step requires a
    /// sample of that time to be fresh; realtime passes `None` (any new valid sample is fresh).
    pub fn end_tick(&mut self, t_ns: u64, need_time: Option<u64>) -> StreamState {
        let fresh = self.arrived && need_time.is_none_or(|t| self.has_time(t));
        let state = if self.newest_rejected {
            self.missed += 1;
            StreamState::Rejected
        } else if fresh {
            self.missed = 0;
            self.silent = false;
            StreamState::Fresh
        } else {
            if self.lost {
                // no publisher: silent from this tick on (see `mark_lost`)
                self.missed = self.missed.max(SILENT_AFTER_PERIODS - 1);
            }
            self.missed += 1;
            if self.missed >= SILENT_AFTER_PERIODS {
                if !self.silent {
                    self.silent = true;
                    self.silent_events += 1;
                    self.first_silent_ns.get_or_insert(t_ns);
                }
                StreamState::Silent
            } else if self.newest.is_none() {
                StreamState::Missing
            } else {
                self.stale_ticks += 1;
                StreamState::Stale
            }
        };
        if !state.usable() {
            self.unusable_ticks += 1;
        }
        self.arrived = false;
        self.newest_rejected = false;
        state
    }

    /// The guard's counters, as the statistics hold them.
    pub fn counters(&self) -> StreamCounters {
        let by = |r| *self.rejected.get(&r).unwrap_or(&0);
        StreamCounters {
            received: self.received,
            rejected: self.rejected_total(),
            rejected_nonfinite: by(Rejection::NonFinite),
            rejected_over_capacity: by(Rejection::CountAboveCapacity),
            rejected_backwards: by(Rejection::TimeBackwards),
            rejected_wrong_source: by(Rejection::WrongSource),
            rejected_ahead: by(Rejection::Ahead),
            rejected_unauthorised: by(Rejection::Unauthorised),
            silent: self.silent_events,
            silent_first_s: self.first_silent_ns.map(|t| t as f64 * 1e-9),
            lost: self.lost_events,
            lost_first_s: self.first_lost_ns.map(|t| t as f64 * 1e-9),
            timed_out: self.timed_out,
            stale: self.stale_ticks,
            unusable: self.unusable_ticks,
            link_lost: self.link_lost,
        }
    }
}

/// What the agent does at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Run the controller on the newest valid inputs.
    Control,
    /// Brake: v_c = 0, a_c = −k_v·v̂ (neighbours unusable).
    Brake,
    /// Hold: a_c = 0 (odometry unusable).
    Hold,
}

/// The tick's decision from the two streams' states (see the module doc).
pub fn decide(odometry: StreamState, neighbors: StreamState) -> Decision {
    if !odometry.usable() {
        Decision::Hold
    } else if !neighbors.usable() {
        Decision::Brake
    } else {
        Decision::Control
    }
}

/// The braking fallback: v_c = 0, a_c = k_v·(0 − v̂).
pub fn brake(k_v: f64, v_hat: Vector2<f64>) -> ControlOutput {
    let z = Vector2::zeros();
    ControlOutput { v_c: z, a_c: (z - v_hat) * k_v, v_c_dot: z, terms: TermValues::default() }
}

/// The holding fallback: a_c = 0, v_c = 0.
pub fn hold() -> ControlOutput {
    let z = Vector2::zeros();
    ControlOutput { v_c: z, a_c: z, v_c_dot: z, terms: TermValues::default() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::{Header, NeighborRel};

    fn nb(robot: u32, t: u64, count: u32) -> Neighbors {
        let mut n = Neighbors {
            header: Header { sample_time_ns: t, source: robot, ..Default::default() },
            count,
            ..Default::default()
        };
        for k in 0..(count as usize).min(NEIGHBOR_CAPACITY) {
            n.rel[k] = NeighborRel { p: [0.5 + k as f64, 0.1], v: [0.0, -0.2] };
        }
        n
    }

    fn od(robot: u32, t: u64) -> Odometry {
        Odometry {
            header: Header { sample_time_ns: t, source: robot, ..Default::default() },
            p_hat: [1.0, 2.0],
            v_hat: [0.5, -0.25],
            flags: 1,
            _pad: 0,
        }
    }

    #[test]
    fn each_malformed_neighbours_case_is_rejected_for_its_reason() {
        assert_eq!(check_neighbors(&nb(3, 100, 5), 3, Some(100)), Ok(()));
        assert_eq!(check_neighbors(&nb(3, 100, NEIGHBOR_CAPACITY as u32), 3, None), Ok(()));
        let mut n = nb(3, 100, 2);
        n.rel[1].v[0] = f64::NAN;
        assert_eq!(check_neighbors(&n, 3, None), Err(Rejection::NonFinite));
        n.rel[1].v[0] = 0.0;
        n.rel[0].p[1] = f64::NEG_INFINITY;
        assert_eq!(check_neighbors(&n, 3, None), Err(Rejection::NonFinite));
        // garbage past count is never read, so it does not matter
        let mut n = nb(3, 100, 2);
        n.rel[5].p[0] = f64::NAN;
        assert_eq!(check_neighbors(&n, 3, None), Ok(()));
        assert_eq!(check_neighbors(&nb(3, 100, 33), 3, None), Err(Rejection::CountAboveCapacity));
        assert_eq!(check_neighbors(&nb(3, 100, u32::MAX), 3, None), Err(Rejection::CountAboveCapacity));
        assert_eq!(check_neighbors(&nb(3, 99, 1), 3, Some(100)), Err(Rejection::TimeBackwards));
        assert_eq!(check_neighbors(&nb(4, 100, 1), 3, None), Err(Rejection::WrongSource));
        assert_eq!(check_neighbors(&nb(u32::MAX, 100, 1), 3, None), Err(Rejection::WrongSource));
    }

    #[test]
    fn a_sample_past_the_horizon_is_rejected_and_never_the_reference() {
        let mut g = StreamGuard::<Neighbors>::new(0);
        assert_eq!(g.offer_within(&nb(0, u64::MAX, 1), Some(40)), Err(Rejection::Ahead));
        let mut nan = nb(0, u64::MAX, 1);
        nan.rel[0].p[0] = f64::NAN;
        assert_eq!(g.offer_within(&nan, Some(40)), Err(Rejection::Ahead), "the window is checked first");
        assert!(!g.rejected_since_tick(), "a stamp from the future does not close the tick");
        g.offer_within(&nb(0, 40, 1), Some(40)).unwrap();
        g.offer_within(&nb(0, 60, 1), None).unwrap();
        assert_eq!(g.newest_time(), Some(60));
        let c = g.counters();
        assert_eq!((c.rejected, c.rejected_ahead, c.rejected_backwards), (2, 2, 0));
    }

    #[test]
    fn a_strangers_samples_are_counted_and_neither_close_nor_set_the_reference() {
        let mut g = StreamGuard::<Neighbors>::new(0);
        g.offer(&nb(0, 20, 1)).unwrap();
        assert_eq!(g.end_tick(20, Some(20)), StreamState::Fresh);
        g.refuse_unauthorised(3);
        assert!(!g.rejected_since_tick(), "a stranger does not close the tick");
        assert_eq!(g.newest_time(), Some(20));
        assert_eq!(g.end_tick(40, Some(40)), StreamState::Stale);
        let c = g.counters();
        assert_eq!((c.received, c.rejected, c.rejected_unauthorised), (4, 3, 3));
        assert_eq!(c.rejections()[5], ("unauthorised", 3));
    }

    #[test]
    fn each_malformed_odometry_case_is_rejected_for_its_reason() {
        assert_eq!(check_odometry(&od(0, 20), 0, Some(20)), Ok(()));
        let mut o = od(0, 20);
        o.v_hat[1] = f64::INFINITY;
        assert_eq!(check_odometry(&o, 0, None), Err(Rejection::NonFinite));
        let mut o = od(0, 20);
        o.p_hat[0] = f64::NAN;
        assert_eq!(check_odometry(&o, 0, None), Err(Rejection::NonFinite));
        assert_eq!(check_odometry(&od(0, 19), 0, Some(20)), Err(Rejection::TimeBackwards));
        assert_eq!(check_odometry(&od(1, 20), 0, None), Err(Rejection::WrongSource));
    }

    #[test]
    fn guard_counts_rejections_and_keeps_the_last_valid_sample() {
        let mut g = StreamGuard::<Neighbors>::new(0);
        assert_eq!(g.end_tick(0, None), StreamState::Missing);
        g.offer(&nb(0, 20, 1)).unwrap();
        assert_eq!(g.offer(&nb(0, 10, 1)), Err(Rejection::TimeBackwards));
        assert_eq!(g.offer(&nb(1, 40, 1)), Err(Rejection::WrongSource));
        assert_eq!(g.newest_time(), Some(20));
        // the newest arrival was rejected: this tick falls back
        assert_eq!(g.end_tick(40, None), StreamState::Rejected);
        g.offer(&nb(0, 60, 40)).unwrap_err();
        g.offer(&nb(0, 60, 2)).unwrap();
        // a valid arrival after a rejected one: usable
        assert_eq!(g.end_tick(60, None), StreamState::Fresh);
        assert_eq!(g.rejected_total(), 3);
        let c = g.counters();
        assert_eq!(c.rejected, 3);
        assert_eq!(c.rejected_backwards, 1);
        assert_eq!(c.rejected_wrong_source, 1);
        assert_eq!(c.rejected_over_capacity, 1);
        assert_eq!(c.rejected_nonfinite, 0);
        assert_eq!(c.received, 5);
    }

    #[test]
    fn silence_after_n_periods_then_recovery() {
        let mut g = StreamGuard::<Odometry>::new(2);
        g.offer(&od(2, 0)).unwrap();
        assert_eq!(g.end_tick(0, Some(0)), StreamState::Fresh);
        for k in 1..SILENT_AFTER_PERIODS as u64 {
            assert_eq!(g.end_tick(20 * k, Some(20 * k)), StreamState::Stale, "tick {k}");
        }
        let t_silent = 20 * SILENT_AFTER_PERIODS as u64;
        assert_eq!(g.end_tick(t_silent, Some(t_silent)), StreamState::Silent);
        assert!(g.is_silent());
        assert_eq!(g.end_tick(t_silent + 20, None), StreamState::Silent);
        assert_eq!(g.silent_events, 1);
        assert_eq!(g.first_silent_ns, Some(t_silent));
        // a sample of an older time is valid but not fresh in lock-step
        g.offer(&od(2, 5)).unwrap();
        assert_eq!(g.end_tick(t_silent + 40, Some(t_silent + 40)), StreamState::Silent);
        g.offer(&od(2, t_silent + 60)).unwrap();
        assert_eq!(g.end_tick(t_silent + 60, Some(t_silent + 60)), StreamState::Fresh);
        assert!(!g.is_silent());
        assert_eq!(g.stale_ticks, SILENT_AFTER_PERIODS as u64 - 1);
        assert_eq!(g.unusable_ticks, 3);
    }

    #[test]
    fn a_lost_stream_is_silent_at_once_and_back_with_a_sample() {
        let mut g = StreamGuard::<Neighbors>::new(1);
        g.offer(&nb(1, 0, 0)).unwrap();
        assert_eq!(g.end_tick(0, Some(0)), StreamState::Fresh);
        assert!(!g.is_lost());
        // tick 20: nothing came and the publisher is gone
        assert!(g.mark_lost(20));
        assert!(!g.mark_lost(20), "one loss, one event");
        assert_eq!(g.end_tick(20, Some(20)), StreamState::Silent);
        assert!(g.is_lost());
        assert_eq!(g.end_tick(40, Some(40)), StreamState::Silent);
        assert_eq!((g.lost_events, g.first_lost_ns, g.silent_events, g.stale_ticks), (1, Some(20), 1, 0));
        // a publisher is back: its sample ends the loss
        g.offer(&nb(1, 60, 0)).unwrap();
        assert!(!g.is_lost());
        assert_eq!(g.end_tick(60, Some(60)), StreamState::Fresh);
        assert!(g.mark_lost(80), "a second loss after the recovery");
        let c = g.counters();
        assert_eq!((c.lost, c.lost_first_s), (2, Some(20e-9)));
    }

    #[test]
    fn decisions_and_fallbacks() {
        use StreamState::*;
        assert_eq!(decide(Fresh, Fresh), Decision::Control);
        assert_eq!(decide(Stale, Stale), Decision::Control);
        for n in [Rejected, Silent, Missing] {
            assert_eq!(decide(Fresh, n), Decision::Brake);
            assert_eq!(decide(n, Fresh), Decision::Hold);
            assert_eq!(decide(n, n), Decision::Hold);
        }
        let b = brake(2.0, Vector2::new(0.5, -1.0));
        assert_eq!(b.v_c, Vector2::zeros());
        assert_eq!(b.a_c, Vector2::new(-1.0, 2.0));
        let h = hold();
        assert_eq!((h.a_c, h.v_c), (Vector2::zeros(), Vector2::zeros()));
    }
}
