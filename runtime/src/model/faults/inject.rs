//! Fault injection: time windows (odometry freeze, agent stall), odometry freezes and the
//! relative sensor's dropout, delay and extra noise.

use std::collections::VecDeque;

use super::*;

/// Per-robot time windows of one fault kind, with start/end detection.
#[derive(Debug, Clone)]
pub struct Windows {
    /// Per robot: [start, end) in ns.
    spans: Vec<Vec<(u64, u64)>>,
    inside: Vec<bool>,
    start_event: FaultKind,
    end_event: FaultKind,
    what: &'static str,
}

impl Windows {
    fn new(list: &[Window], robots: usize, start_event: FaultKind, end_event: FaultKind, what: &'static str) -> Self {
        let mut spans = vec![Vec::new(); robots];
        for w in list {
            if w.robot < robots {
                let s = ns(w.start_s);
                spans[w.robot].push((s, s + ns(w.duration_s)));
            }
        }
        Self { spans, inside: vec![false; robots], start_event, end_event, what }
    }

    /// The agent-stall windows of `spec`.
    pub fn agent_stalls(spec: &FaultSpec, robots: usize) -> Self {
        Self::new(&spec.agent_stall, robots, FaultKind::AgentStalled, FaultKind::AgentResumed, "agent stall")
    }

    /// True if robot `i` has any window.
    pub fn has(&self, i: usize) -> bool {
        self.spans.get(i).is_some_and(|s| !s.is_empty())
    }

    /// Is `t_ns` inside one of robot `i`'s windows? (No state change.)
    pub fn contains(&self, i: usize, t_ns: u64) -> bool {
        self.spans.get(i).is_some_and(|s| s.iter().any(|&(a, b)| t_ns >= a && t_ns < b))
    }

    /// [`Self::contains`], logging the start and the end of each window as events (the first
    /// observation inside, the first outside after it).
    pub fn observe(&mut self, i: usize, t_ns: u64, events: &mut Vec<FaultEvent>) -> bool {
        if !self.has(i) {
            return false;
        }
        let now = self.contains(i, t_ns);
        if now != self.inside[i] {
            self.inside[i] = now;
            let (ev, detail) = if now {
                let (a, b) =
                    self.spans[i].iter().copied().find(|&(a, b)| t_ns >= a && t_ns < b).unwrap_or((t_ns, t_ns));
                (self.start_event, format!("{} of {:.3} s (fault injection)", self.what, (b - a) as f64 * 1e-9))
            } else {
                (self.end_event, format!("{} over", self.what))
            };
            events.push(FaultEvent::at(t_ns, Some(i), ev, detail));
        }
        now
    }
}

/// Odometry freezes: the world publishes (and the simulation feeds the agent) the odometry of
/// the window's first step until it ends. Call [`OdometryFaults::apply`] at every physics step
/// for every robot.
#[derive(Debug, Clone)]
pub struct OdometryFaults {
    windows: Windows,
    held: Vec<Option<([f64; 2], [f64; 2])>>,
    frozen_steps: u64,
}

impl OdometryFaults {
    /// The freezes of `spec`.
    pub fn new(spec: &FaultSpec, robots: usize) -> Self {
        Self {
            windows: Windows::new(
                &spec.odometry_freeze,
                robots,
                FaultKind::OdometryFrozen,
                FaultKind::OdometryResumed,
                "odometry freeze",
            ),
            held: vec![None; robots],
            frozen_steps: 0,
        }
    }

    /// Robot `i`'s odometry (p̂, v̂) at `t_ns` as the fault makes it.
    pub fn apply(
        &mut self,
        i: usize,
        t_ns: u64,
        p_hat: [f64; 2],
        v_hat: [f64; 2],
        events: &mut Vec<FaultEvent>,
    ) -> ([f64; 2], [f64; 2]) {
        if !self.windows.has(i) {
            return (p_hat, v_hat);
        }
        if self.windows.observe(i, t_ns, events) {
            self.frozen_steps += 1;
            *self.held[i].get_or_insert((p_hat, v_hat))
        } else {
            self.held[i] = None;
            (p_hat, v_hat)
        }
    }

    /// Robot-steps of frozen odometry so far.
    pub fn frozen_steps(&self) -> u64 {
        self.frozen_steps
    }
}

/// The relative sensor's faults: dropout, added delay, extra noise.
#[derive(Debug, Clone)]
pub struct SensorFaults {
    seed: u64,
    dropout: f64,
    delay_ns: u64,
    noise_p: f64,
    noise_v: f64,
    period_ns: u64,
    dt_ns: u64,
    /// Truth tables kept for the delay: (sample time, table), oldest first.
    pub(super) ring: VecDeque<(u64, Vec<RobotTruth>)>,
    spare: Vec<Vec<RobotTruth>>,
    counters: FaultCounters,
}

impl SensorFaults {
    /// The sensor faults of `spec` in a run with `seed` and `timing`.
    pub fn new(spec: &FaultSpec, seed: u64, timing: &Timing) -> Self {
        Self {
            seed,
            dropout: spec.sensor_dropout,
            delay_ns: ns(spec.sensor_delay_s),
            noise_p: spec.neighbor_noise_p_m,
            noise_v: spec.neighbor_noise_v_mps,
            period_ns: timing.control_period_ns().max(1),
            dt_ns: timing.dt_ns().max(1),
            ring: VecDeque::new(),
            spare: Vec::new(),
            counters: FaultCounters::default(),
        }
    }

    /// The added delay (ns).
    pub fn delay_ns(&self) -> u64 {
        self.delay_ns
    }

    /// Records the truth of `t_ns` and returns the sample time the neighbours sent now are
    /// sensed from: `t − delay` (or the newest truth kept before it, if a sample was skipped);
    /// `None` while `t < delay` (nothing is old enough yet: the sensor delivers nothing). Without
    /// a delay this is `t_ns` and nothing is copied; with one, [`Self::source`] holds the table.
    pub fn push_truth(&mut self, t_ns: u64, table: &[RobotTruth]) -> Option<u64> {
        if self.delay_ns == 0 {
            return Some(t_ns);
        }
        let mut buf = self.spare.pop().unwrap_or_default();
        buf.clear();
        buf.extend_from_slice(table);
        self.ring.push_back((t_ns, buf));
        let want = t_ns.checked_sub(self.delay_ns)?;
        // drop what is older than the newest entry at or before `want`
        while self.ring.len() > 1 && self.ring[1].0 <= want {
            if let Some((_, b)) = self.ring.pop_front() {
                self.spare.push(b);
            }
        }
        Some(self.ring[0].0)
    }

    /// The truth table chosen by the last [`Self::push_truth`] when there is a delay, else
    /// `None` (sense from the current truth).
    pub fn source(&self) -> Option<&[RobotTruth]> {
        if self.delay_ns == 0 {
            None
        } else {
            self.ring.front().map(|(_, t)| t.as_slice())
        }
    }

    fn draw_dropped(&self, i: usize, t_ns: u64) -> bool {
        if self.dropout <= 0.0 {
            return false;
        }
        let k = t_ns.div_ceil(self.period_ns);
        uniform(hash(&[self.seed, STREAM_DROPOUT, i as u64, k])) < self.dropout
    }

    /// Does robot `i` get nothing from the sample of time `t_ns`? One draw per robot and
    /// control period: period k covers sample times in ((k−1)·T, k·T]. Counts drops of active
    /// robots.
    pub fn dropped(&mut self, i: usize, t_ns: u64, active: bool) -> bool {
        let d = self.draw_dropped(i, t_ns);
        if d && active {
            self.counters.neighbor_samples_dropped += 1;
        }
        d
    }

    /// Will robot `i` get a neighbour sample for (the truth of) time `t_ns`? Not while
    /// `t_ns < delay` and not when the sample is dropped. Pure: a lock-step agent asks it so as
    /// not to wait for a sample that will not come.
    pub fn delivers(&self, i: usize, t_ns: u64) -> bool {
        t_ns >= self.delay_ns && !self.draw_dropped(i, t_ns)
    }

    /// Adds the extra noise to the neighbour table of robot `i`'s sample of time `t_ns` and
    /// counts the delivery (delayed, noised) for an active robot.
    pub fn perturb(&mut self, i: usize, t_ns: u64, active: bool, out: &mut Neighbors) {
        if active {
            if self.delay_ns > 0 {
                self.counters.neighbor_samples_delayed += 1;
            }
            if self.noise_p > 0.0 || self.noise_v > 0.0 {
                self.counters.neighbor_samples_noised += 1;
            }
        }
        if self.noise_p <= 0.0 && self.noise_v <= 0.0 {
            return;
        }
        let step = t_ns / self.dt_ns;
        let n = (out.count as usize).min(out.rel.len());
        for (slot, rel) in out.rel[..n].iter_mut().enumerate() {
            let key = |w: u64| hash(&[self.seed, STREAM_NOISE, i as u64, step, slot as u64, w]);
            if self.noise_p > 0.0 {
                let z = normal2(key(0), key(1));
                rel.p[0] += self.noise_p * z[0];
                rel.p[1] += self.noise_p * z[1];
            }
            if self.noise_v > 0.0 {
                let z = normal2(key(2), key(3));
                rel.v[0] += self.noise_v * z[0];
                rel.v[1] += self.noise_v * z[1];
            }
        }
    }

    /// Counters so far (dropped, delayed, noised).
    pub fn counters(&self) -> &FaultCounters {
        &self.counters
    }
}
