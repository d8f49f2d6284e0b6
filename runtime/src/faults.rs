//! Fault handling and fault injection, as pure logic. The `world`, `relative_sensor` and
//! `robot_agent` processes and the reference simulation (`swarm sim`) call these same types, so a
//! lockstep run with faults stays bit-identical to the simulation with the same faults.
//!
//! * [`WatchdogSpec`] / [`CommandWatchdog`] — the world's command timeout: a robot whose newest
//!   command is `command_timeout_periods` control periods old gets the fallback (default: brake
//!   to standstill, `a_c = −k_v·v`) until a newer command arrives.
//! * [`FaultSpec`] — the scenario's `[faults]` table (all off by default): relative-sensor
//!   dropout, added delay and extra noise ([`SensorFaults`]), odometry freezes
//!   ([`OdometryFaults`]) and agent stalls ([`Windows`]).
//! * [`FaultEvent`] / [`FaultCounters`] — what happened, for `events.json` and the statistics.
//!
//! Random decisions (dropout, noise) are a hash of (scenario seed, stream, robot, time index),
//! SplitMix64-finalised: no generator state, the same in every process and build, independent of
//! the order in which processes evaluate them.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::msg::{Neighbors, RobotTruth};
use crate::scenario::Timing;

/// What the world does with a robot whose commands stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fallback {
    /// Brake to standstill: `a_c = −k_v·v` (k_v of the controller), re-evaluated every physics step.
    Brake,
    /// Coast: `a_c = 0`.
    Coast,
    /// Keep applying the last command (no fallback; the timeout is only reported).
    Hold,
}

impl Fallback {
    /// Lower-case name as in the scenario file.
    pub fn as_str(self) -> &'static str {
        match self {
            Fallback::Brake => "brake",
            Fallback::Coast => "coast",
            Fallback::Hold => "hold",
        }
    }
}

/// The scenario's `[watchdog]` table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogSpec {
    /// Control periods without a newer command after which the fallback applies (≥ 1).
    pub command_timeout_periods: u32,
    /// The fallback.
    pub fallback: Fallback,
    /// Lockstep only: wall-clock seconds the world waits at a control tick for an agent that
    /// neither answers nor is reported dead before it stops waiting for it.
    pub lockstep_wait_s: f64,
}

impl Default for WatchdogSpec {
    fn default() -> Self {
        Self { command_timeout_periods: 5, fallback: Fallback::Brake, lockstep_wait_s: 10.0 }
    }
}

/// A time window of one robot (`[[faults.odometry_freeze]]`, `[[faults.agent_stall]]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// Robot index.
    pub robot: usize,
    /// Start (s of simulated time).
    pub start_s: f64,
    /// Length (s).
    pub duration_s: f64,
}

/// The scenario's `[faults]` table: fault injection, everything off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSpec {
    /// Probability, per robot and control period, that the relative sensor delivers nothing to
    /// that robot (its agent acts on the last neighbour set it got).
    pub sensor_dropout: f64,
    /// Added delay of the relative sensor (s, a whole number of control periods): the neighbours
    /// delivered at t are sensed from the truth of t − delay (sample time t − delay).
    pub sensor_delay_s: f64,
    /// Extra zero-mean Gaussian noise on every neighbour's relative position (std. dev. per
    /// axis, m).
    pub neighbor_noise_p_m: f64,
    /// Extra zero-mean Gaussian noise on every neighbour's relative velocity (std. dev. per
    /// axis, m/s).
    pub neighbor_noise_v_mps: f64,
    /// Odometry freezes: the robot's odometry repeats the value of the window's first step
    /// (fresh timestamps) until the window ends.
    pub odometry_freeze: Vec<Window>,
    /// Agent stalls: the robot's agent computes and sends nothing during the window.
    pub agent_stall: Vec<Window>,
}

impl Default for FaultSpec {
    fn default() -> Self {
        Self {
            sensor_dropout: 0.0,
            sensor_delay_s: 0.0,
            neighbor_noise_p_m: 0.0,
            neighbor_noise_v_mps: 0.0,
            odometry_freeze: Vec::new(),
            agent_stall: Vec::new(),
        }
    }
}

impl FaultSpec {
    /// True if any fault is configured.
    pub fn any(&self) -> bool {
        self.sensor_dropout > 0.0
            || self.sensor_delay_s > 0.0
            || self.neighbor_noise_p_m > 0.0
            || self.neighbor_noise_v_mps > 0.0
            || !self.odometry_freeze.is_empty()
            || !self.agent_stall.is_empty()
    }
}

/// A validation problem: (dotted field, message).
pub type FieldError = (String, String);

fn finite_nonneg(field: &str, v: f64) -> Result<(), FieldError> {
    if !v.is_finite() || v < 0.0 {
        return Err((field.into(), format!("must be a finite number ≥ 0, got {v}")));
    }
    Ok(())
}

/// Checks `[watchdog]`.
pub fn validate_watchdog(w: &WatchdogSpec) -> Result<(), FieldError> {
    if w.command_timeout_periods == 0 {
        return Err(("watchdog.command_timeout_periods".into(), "must be at least 1".into()));
    }
    if !(w.lockstep_wait_s.is_finite() && w.lockstep_wait_s > 0.0) {
        return Err((
            "watchdog.lockstep_wait_s".into(),
            format!("must be a positive number, got {}", w.lockstep_wait_s),
        ));
    }
    Ok(())
}

/// Checks `[faults]` against the robot count and loop periods.
pub fn validate_faults(f: &FaultSpec, robots: usize, timing: &Timing) -> Result<(), FieldError> {
    if !(f.sensor_dropout.is_finite() && (0.0..=1.0).contains(&f.sensor_dropout)) {
        return Err((
            "faults.sensor_dropout".into(),
            format!("must be a probability in [0, 1], got {}", f.sensor_dropout),
        ));
    }
    finite_nonneg("faults.sensor_delay_s", f.sensor_delay_s)?;
    let periods = f.sensor_delay_s / timing.control_period_s;
    if (periods - periods.round()).abs() > 1e-6 {
        return Err((
            "faults.sensor_delay_s".into(),
            format!(
                "must be a whole number of control periods (timing.control_period_s = {} s), got {} s",
                timing.control_period_s, f.sensor_delay_s
            ),
        ));
    }
    if periods.round() > 10_000.0 {
        return Err(("faults.sensor_delay_s".into(), format!("is too long ({} s)", f.sensor_delay_s)));
    }
    finite_nonneg("faults.neighbor_noise_p_m", f.neighbor_noise_p_m)?;
    finite_nonneg("faults.neighbor_noise_v_mps", f.neighbor_noise_v_mps)?;
    for (name, list) in [("odometry_freeze", &f.odometry_freeze), ("agent_stall", &f.agent_stall)] {
        for (k, w) in list.iter().enumerate() {
            let at = format!("faults.{name}[{k}]");
            if w.robot >= robots {
                return Err((
                    format!("{at}.robot"),
                    format!("robot {} does not exist (the scenario has {robots} robots: 0..{robots})", w.robot),
                ));
            }
            finite_nonneg(&format!("{at}.start_s"), w.start_s)?;
            if !(w.duration_s.is_finite() && w.duration_s > 0.0) {
                return Err((format!("{at}.duration_s"), format!("must be a positive number, got {}", w.duration_s)));
            }
            if w.start_s + w.duration_s > 1e9 {
                return Err((at, "ends too late (after 1e9 s)".into()));
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// deterministic randomness

/// Stream tags keeping the decisions of different faults independent.
const STREAM_DROPOUT: u64 = 0x6472_6f70_6f75_7401; // "dropout"
const STREAM_NOISE: u64 = 0x6e6f_6973_6502; // "noise"

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A 64-bit hash of the key words (order matters).
fn hash(words: &[u64]) -> u64 {
    words.iter().fold(0x243F_6A88_85A3_08D3, |h, &w| splitmix(h ^ w))
}

/// Uniform in [0, 1) from 53 bits.
fn uniform(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Two independent standard normal numbers (Box–Muller) from two hashes.
fn normal2(h1: u64, h2: u64) -> [f64; 2] {
    let u1 = 1.0 - uniform(h1); // (0, 1]
    let u2 = uniform(h2);
    let r = (-2.0 * u1.ln()).sqrt();
    let th = std::f64::consts::TAU * u2;
    [r * th.cos(), r * th.sin()]
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

// ---------------------------------------------------------------------------------------------
// events and counters

/// One thing that happened during a run (a line of `events.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultEvent {
    /// When (s): simulated time for events of the world, sensor and agents; for events only the
    /// launcher saw (a process failing), wall-clock seconds since the common start.
    pub t_s: f64,
    /// The robot concerned, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<usize>,
    /// What happened: `agent_died`, `agent_restarted`, `agent_unresponsive`, `fallback`,
    /// `command_resumed`, `odometry_frozen`, `odometry_resumed`, `agent_stalled`,
    /// `agent_resumed`, `process_failed`, `restart_failed`, `launcher_gone`.
    pub event: String,
    /// Details for people.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

impl FaultEvent {
    /// An event at `t_ns` of simulated time.
    pub fn at(t_ns: u64, robot: Option<usize>, event: &str, detail: impl Into<String>) -> Self {
        Self { t_s: t_ns as f64 / 1e9, robot, event: event.into(), detail: detail.into() }
    }
}

impl std::fmt::Display for FaultEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "t = {:8.3} s  ", self.t_s)?;
        match self.robot {
            Some(r) => write!(f, "robot {r:<3} ")?,
            None => write!(f, "          ")?,
        }
        write!(f, "{}", self.event)?;
        if !self.detail.is_empty() {
            write!(f, " ({})", self.detail)?;
        }
        Ok(())
    }
}

/// Sorts events by time, then robot, then name (the order of `events.json`).
pub fn sort_events(events: &mut [FaultEvent]) {
    events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s).then(a.robot.cmp(&b.robot)).then_with(|| a.event.cmp(&b.event)));
}

/// Fault counters of a run (each process fills its part; the launcher sums them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct FaultCounters {
    /// Neighbour samples of active robots the sensor dropped.
    pub neighbor_samples_dropped: u64,
    /// Neighbour samples of active robots delivered with the added delay.
    pub neighbor_samples_delayed: u64,
    /// Neighbour samples of active robots delivered with extra noise.
    pub neighbor_samples_noised: u64,
    /// Robot-steps of frozen odometry.
    pub odometry_frozen_steps: u64,
    /// Control ticks an agent spent stalled.
    pub agent_stalled_ticks: u64,
    /// Times the fallback engaged.
    pub fallbacks: u64,
    /// Robot-steps under the fallback.
    pub fallback_steps: u64,
    /// Times commands resumed after a fallback or an agent's death.
    pub commands_resumed: u64,
    /// Agent processes that died during the run (launcher).
    pub agent_deaths: u64,
    /// Agent processes restarted (launcher).
    pub agent_restarts: u64,
}

impl FaultCounters {
    /// Adds `o` into `self`.
    pub fn add(&mut self, o: &FaultCounters) {
        self.neighbor_samples_dropped += o.neighbor_samples_dropped;
        self.neighbor_samples_delayed += o.neighbor_samples_delayed;
        self.neighbor_samples_noised += o.neighbor_samples_noised;
        self.odometry_frozen_steps += o.odometry_frozen_steps;
        self.agent_stalled_ticks += o.agent_stalled_ticks;
        self.fallbacks += o.fallbacks;
        self.fallback_steps += o.fallback_steps;
        self.commands_resumed += o.commands_resumed;
        self.agent_deaths += o.agent_deaths;
        self.agent_restarts += o.agent_restarts;
    }

    /// True if every counter is 0.
    pub fn is_zero(&self) -> bool {
        *self == Self::default()
    }

    /// `(name, value)` of every counter, in declaration order.
    pub fn entries(&self) -> [(&'static str, u64); 10] {
        [
            ("neighbor_samples_dropped", self.neighbor_samples_dropped),
            ("neighbor_samples_delayed", self.neighbor_samples_delayed),
            ("neighbor_samples_noised", self.neighbor_samples_noised),
            ("odometry_frozen_steps", self.odometry_frozen_steps),
            ("agent_stalled_ticks", self.agent_stalled_ticks),
            ("fallbacks", self.fallbacks),
            ("fallback_steps", self.fallback_steps),
            ("commands_resumed", self.commands_resumed),
            ("agent_deaths", self.agent_deaths),
            ("agent_restarts", self.agent_restarts),
        ]
    }
}

// ---------------------------------------------------------------------------------------------
// the world's command watchdog

/// The world's command timeout and fallback, per robot.
///
/// Ages are measured in simulated time against the sample time of the newest command (the
/// control tick it is for), in both modes, so realtime and lockstep mean the same thing.
/// Initially every robot counts as commanded at t = 0.
#[derive(Debug, Clone)]
pub struct CommandWatchdog {
    timeout_ns: u64,
    fallback: Fallback,
    k_v: f64,
    period_s: f64,
    last_ns: Vec<u64>,
    engaged: Vec<bool>,
    /// Set by [`CommandWatchdog::agent_died`]: the next command counts as resumed.
    orphaned: Vec<bool>,
    counters: FaultCounters,
}

impl CommandWatchdog {
    /// A watchdog for `robots` robots; `k_v` is the controller's velocity gain (brake).
    pub fn new(spec: &WatchdogSpec, timing: &Timing, k_v: f64, robots: usize) -> Self {
        let period_ns = ns(timing.control_period_s);
        Self {
            timeout_ns: period_ns * spec.command_timeout_periods.max(1) as u64,
            fallback: spec.fallback,
            k_v,
            period_s: timing.control_period_s,
            last_ns: vec![0; robots],
            engaged: vec![false; robots],
            orphaned: vec![false; robots],
            counters: FaultCounters::default(),
        }
    }

    /// A command of robot `i` for the control tick `sample_ns` arrived at world time `now_ns`.
    /// Returns whether the world applies it (it is not older than the newest applied one). Ends
    /// the fallback (event `command_resumed`).
    pub fn command(&mut self, i: usize, sample_ns: u64, now_ns: u64, events: &mut Vec<FaultEvent>) -> bool {
        let sample = sample_ns.min(now_ns);
        if sample < self.last_ns[i] {
            return false;
        }
        if self.engaged[i] || self.orphaned[i] {
            let gap = (now_ns.saturating_sub(self.last_ns[i])) as f64 * 1e-9;
            let why = if self.engaged[i] { "fallback ended" } else { "new agent" };
            events.push(FaultEvent::at(
                now_ns,
                Some(i),
                "command_resumed",
                format!("{why}; {gap:.3} s after the previous command"),
            ));
            self.counters.commands_resumed += 1;
            self.engaged[i] = false;
            self.orphaned[i] = false;
        }
        self.last_ns[i] = sample;
        true
    }

    /// The launcher reported robot `i`'s agent dead: its next command counts as resumed.
    pub fn agent_died(&mut self, i: usize) {
        if i < self.orphaned.len() {
            self.orphaned[i] = true;
        }
    }

    /// At world time `now_ns`: engages the fallback of every active robot whose newest command is
    /// a timeout old (event `fallback`) and counts the robot-steps under fallback.
    pub fn check(&mut self, now_ns: u64, active: impl Fn(usize) -> bool, events: &mut Vec<FaultEvent>) {
        for i in 0..self.last_ns.len() {
            if !active(i) {
                continue;
            }
            if !self.engaged[i] && now_ns.saturating_sub(self.last_ns[i]) >= self.timeout_ns {
                self.engaged[i] = true;
                self.counters.fallbacks += 1;
                let periods = self.timeout_ns as f64 * 1e-9 / self.period_s;
                events.push(FaultEvent::at(
                    now_ns,
                    Some(i),
                    "fallback",
                    format!(
                        "{}: no command for {periods:.0} control periods (newest from t = {:.3} s)",
                        self.fallback.as_str(),
                        self.last_ns[i] as f64 * 1e-9
                    ),
                ));
            }
            if self.engaged[i] {
                self.counters.fallback_steps += 1;
            }
        }
    }

    /// Is robot `i` under the fallback?
    pub fn engaged(&self, i: usize) -> bool {
        self.engaged[i]
    }

    /// Sample time of robot `i`'s newest applied command (ns).
    pub fn last_command_ns(&self, i: usize) -> u64 {
        self.last_ns[i]
    }

    /// The acceleration the fallback applies to a robot of true velocity `v` (m/s); `None` for
    /// [`Fallback::Hold`] (the held command stays).
    pub fn fallback_accel(&self, v: [f64; 2]) -> Option<[f64; 2]> {
        match self.fallback {
            Fallback::Brake => Some([-self.k_v * v[0], -self.k_v * v[1]]),
            Fallback::Coast => Some([0.0, 0.0]),
            Fallback::Hold => None,
        }
    }

    /// Counters so far (fallbacks, fallback steps, resumed).
    pub fn counters(&self) -> &FaultCounters {
        &self.counters
    }
}

// ---------------------------------------------------------------------------------------------
// windows (odometry freeze, agent stall)

/// Per-robot time windows of one fault kind, with start/end detection.
#[derive(Debug, Clone)]
pub struct Windows {
    /// Per robot: [start, end) in ns.
    spans: Vec<Vec<(u64, u64)>>,
    inside: Vec<bool>,
    start_event: &'static str,
    end_event: &'static str,
    what: &'static str,
}

impl Windows {
    fn new(
        list: &[Window],
        robots: usize,
        start_event: &'static str,
        end_event: &'static str,
        what: &'static str,
    ) -> Self {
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
        Self::new(&spec.agent_stall, robots, "agent_stalled", "agent_resumed", "agent stall")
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
                "odometry_frozen",
                "odometry_resumed",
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
    ring: VecDeque<(u64, Vec<RobotTruth>)>,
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
            period_ns: ns(timing.control_period_s).max(1),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::NeighborRel;

    fn timing() -> Timing {
        Timing { physics_dt_s: 0.001, control_period_s: 0.02, noise_period_s: 0.02, lockstep_input_timeout_s: 1.0 }
    }

    #[test]
    fn defaults_are_off_and_valid() {
        let f = FaultSpec::default();
        assert!(!f.any());
        validate_faults(&f, 6, &timing()).unwrap();
        validate_watchdog(&WatchdogSpec::default()).unwrap();
        assert_eq!(WatchdogSpec::default().command_timeout_periods, 5);
        assert_eq!(WatchdogSpec::default().fallback, Fallback::Brake);
    }

    #[test]
    fn validation_names_the_field() {
        let t = timing();
        let bad = |f: FaultSpec| validate_faults(&f, 6, &t).unwrap_err().0;
        assert_eq!(bad(FaultSpec { sensor_dropout: 1.5, ..Default::default() }), "faults.sensor_dropout");
        assert_eq!(bad(FaultSpec { sensor_dropout: f64::NAN, ..Default::default() }), "faults.sensor_dropout");
        assert_eq!(bad(FaultSpec { sensor_delay_s: 0.03, ..Default::default() }), "faults.sensor_delay_s");
        assert_eq!(bad(FaultSpec { sensor_delay_s: -0.02, ..Default::default() }), "faults.sensor_delay_s");
        assert_eq!(bad(FaultSpec { neighbor_noise_p_m: -1.0, ..Default::default() }), "faults.neighbor_noise_p_m");
        let w = |robot, start_s, duration_s| vec![Window { robot, start_s, duration_s }];
        assert_eq!(
            bad(FaultSpec { odometry_freeze: w(6, 1.0, 1.0), ..Default::default() }),
            "faults.odometry_freeze[0].robot"
        );
        assert_eq!(
            bad(FaultSpec { agent_stall: w(0, -1.0, 1.0), ..Default::default() }),
            "faults.agent_stall[0].start_s"
        );
        assert_eq!(
            bad(FaultSpec { agent_stall: w(0, 1.0, 0.0), ..Default::default() }),
            "faults.agent_stall[0].duration_s"
        );
        let wd = WatchdogSpec { command_timeout_periods: 0, ..Default::default() };
        assert_eq!(validate_watchdog(&wd).unwrap_err().0, "watchdog.command_timeout_periods");
        validate_faults(&FaultSpec { sensor_delay_s: 0.06, ..Default::default() }, 6, &t).unwrap();
    }

    #[test]
    fn dropout_is_seeded_per_control_period_and_has_the_right_rate() {
        let f = FaultSpec { sensor_dropout: 0.25, ..Default::default() };
        let mut a = SensorFaults::new(&f, 7, &timing());
        let mut b = SensorFaults::new(&f, 7, &timing());
        let mut c = SensorFaults::new(&f, 8, &timing());
        let period = 20_000_000u64;
        assert!((0..100u64).all(|k| a.delivers(3, k * period) != b.clone().dropped(3, k * period, false)));
        let (mut drops, mut differ) = (0, 0);
        for k in 0..20_000u64 {
            let t = k * period;
            let da = a.dropped(3, t, true);
            assert_eq!(da, b.dropped(3, t, true));
            // every sample time of the window ((k−1)T, kT] shares the draw
            if k > 0 {
                assert_eq!(da, a.dropped(3, t - period + 1_000_000, false));
            }
            drops += da as u32;
            differ += (da != c.dropped(3, t, true)) as u32;
        }
        let rate = drops as f64 / 20_000.0;
        assert!((rate - 0.25).abs() < 0.02, "rate {rate}");
        assert!(differ > 1000, "other seed, other draws");
        assert_eq!(a.counters().neighbor_samples_dropped, drops as u64);
        let never = FaultSpec::default();
        assert!(!SensorFaults::new(&never, 1, &timing()).dropped(0, 0, true));
        let always = FaultSpec { sensor_dropout: 1.0, ..Default::default() };
        assert!(SensorFaults::new(&always, 1, &timing()).dropped(0, 5, true));
    }

    #[test]
    fn delay_senses_the_truth_of_t_minus_d() {
        let f = FaultSpec { sensor_delay_s: 0.04, ..Default::default() };
        let mut s = SensorFaults::new(&f, 1, &timing());
        let table = |x: f64| vec![RobotTruth { p: [x, 0.0], ..Default::default() }];
        // lockstep: only control ticks; nothing before the delay has passed
        for k in 0..10u64 {
            let t = k * 20_000_000;
            let src = s.push_truth(t, &table(k as f64));
            assert_eq!(s.delivers(0, t), k >= 2);
            let Some(want) = t.checked_sub(40_000_000) else {
                assert_eq!(src, None);
                continue;
            };
            assert_eq!(src, Some(want));
            assert_eq!(s.source().unwrap()[0].p[0], (want / 20_000_000) as f64);
        }
        // realtime: every physics step
        let mut s = SensorFaults::new(&f, 1, &timing());
        for k in 0..200u64 {
            let t = k * 1_000_000;
            assert_eq!(s.push_truth(t, &table(k as f64)), t.checked_sub(40_000_000));
        }
        assert!(s.ring.len() <= 42);
        let none = SensorFaults::new(&FaultSpec::default(), 1, &timing());
        assert!(none.source().is_none());
    }

    #[test]
    fn noise_is_deterministic_and_of_the_configured_size() {
        let f = FaultSpec { neighbor_noise_p_m: 0.1, neighbor_noise_v_mps: 0.0, ..Default::default() };
        let mut s = SensorFaults::new(&f, 3, &timing());
        let (mut sum, mut sq, mut n) = (0.0, 0.0, 0.0);
        for k in 0..5000u64 {
            let mut out = Neighbors { count: 2, ..Default::default() };
            out.rel[0] = NeighborRel { p: [1.0, 2.0], v: [0.5, 0.5] };
            let mut again = out;
            s.perturb(1, k * 1_000_000, true, &mut out);
            s.perturb(1, k * 1_000_000, true, &mut again);
            assert_eq!(out, again);
            assert_eq!(out.rel[0].v, [0.5, 0.5], "velocity noise is off");
            assert_eq!(out.rel[2], NeighborRel::default(), "entries past count stay zero");
            let d = out.rel[0].p[0] - 1.0;
            sum += d;
            sq += d * d;
            n += 1.0;
        }
        let std = (sq / n - (sum / n).powi(2)).sqrt();
        assert!((std - 0.1).abs() < 0.01, "std {std}");
        assert_eq!(s.counters().neighbor_samples_noised, 10_000);
    }

    #[test]
    fn odometry_freeze_holds_the_first_value_and_logs_start_and_end() {
        let f = FaultSpec {
            odometry_freeze: vec![Window { robot: 1, start_s: 0.010, duration_s: 0.005 }],
            ..Default::default()
        };
        let mut o = OdometryFaults::new(&f, 2);
        let mut ev = Vec::new();
        let mut seen = Vec::new();
        for k in 0..20u64 {
            let x = k as f64;
            assert_eq!(o.apply(0, k * 1_000_000, [x, 0.0], [x, 0.0], &mut ev).0[0], x, "robot 0 is not frozen");
            seen.push(o.apply(1, k * 1_000_000, [x, 0.0], [x, 1.0], &mut ev).0[0]);
        }
        assert_eq!(&seen[9..17], &[9.0, 10.0, 10.0, 10.0, 10.0, 10.0, 15.0, 16.0]);
        assert_eq!(o.frozen_steps(), 5);
        let names: Vec<_> = ev.iter().map(|e| (e.event.as_str(), e.robot, e.t_s)).collect();
        assert_eq!(names, vec![("odometry_frozen", Some(1), 0.010), ("odometry_resumed", Some(1), 0.015)]);
    }

    #[test]
    fn watchdog_engages_after_the_timeout_brakes_and_resumes() {
        let wd = WatchdogSpec { command_timeout_periods: 3, ..Default::default() };
        let mut w = CommandWatchdog::new(&wd, &timing(), 2.0, 2);
        let mut ev = Vec::new();
        let p = 20_000_000u64;
        assert!(w.command(0, 0, 0, &mut ev));
        w.check(0, |_| true, &mut ev);
        // robot 0 keeps commanding; robot 1 never does after t = 0
        for step in 1..=(3 * 20) {
            let t = step * 1_000_000;
            if t % p == 0 {
                assert!(w.command(0, t, t, &mut ev));
            }
            w.check(t, |_| true, &mut ev);
            assert!(!w.engaged(0));
            assert_eq!(w.engaged(1), t >= 3 * p, "at {t}");
        }
        assert_eq!(ev.len(), 1);
        assert_eq!((ev[0].event.as_str(), ev[0].robot, ev[0].t_s), ("fallback", Some(1), 0.06));
        assert_eq!(w.fallback_accel([1.0, -0.5]), Some([-2.0, 1.0]));
        assert_eq!(w.counters().fallbacks, 1);
        assert_eq!(w.counters().fallback_steps, 1);
        // an old command is not applied; a new one ends the fallback
        assert!(!w.command(0, 0, 70_000_000, &mut ev));
        assert!(w.command(1, 70_000_000, 70_500_000, &mut ev));
        assert!(!w.engaged(1));
        assert_eq!(ev.last().unwrap().event, "command_resumed");
        // a dead agent's successor is reported as resumed even without a fallback
        w.agent_died(0);
        assert!(w.command(0, 80_000_000, 80_000_000, &mut ev));
        assert_eq!(ev.last().unwrap().robot, Some(0));
        assert_eq!(w.counters().commands_resumed, 2);
        // retired robots are not watched
        let mut w = CommandWatchdog::new(&wd, &timing(), 2.0, 1);
        w.check(10 * p, |_| false, &mut ev);
        assert!(!w.engaged(0));
        let hold = WatchdogSpec { fallback: Fallback::Hold, ..Default::default() };
        assert_eq!(CommandWatchdog::new(&hold, &timing(), 2.0, 1).fallback_accel([1.0, 1.0]), None);
    }

    #[test]
    fn stall_windows_log_start_and_end_once() {
        let f =
            FaultSpec { agent_stall: vec![Window { robot: 0, start_s: 0.04, duration_s: 0.04 }], ..Default::default() };
        let mut w = Windows::agent_stalls(&f, 1);
        let mut ev = Vec::new();
        let inside: Vec<bool> = (0..6u64).map(|k| w.observe(0, k * 20_000_000, &mut ev)).collect();
        assert_eq!(inside, vec![false, false, true, true, false, false]);
        assert_eq!(ev.iter().map(|e| e.event.as_str()).collect::<Vec<_>>(), vec!["agent_stalled", "agent_resumed"]);
    }

    #[test]
    fn spec_round_trips_through_toml() {
        let f = FaultSpec {
            sensor_dropout: 0.1,
            odometry_freeze: vec![Window { robot: 1, start_s: 2.0, duration_s: 0.5 }],
            ..Default::default()
        };
        #[derive(Serialize, Deserialize)]
        struct Doc {
            faults: FaultSpec,
            watchdog: WatchdogSpec,
        }
        let text = toml::to_string(&Doc { faults: f.clone(), watchdog: WatchdogSpec::default() }).unwrap();
        let back: Doc = toml::from_str(&text).unwrap();
        assert_eq!(back.faults, f);
        let err = toml::from_str::<Doc>("[faults]\nsensor_drop = 0.1\n[watchdog]\n").err().unwrap();
        assert!(err.to_string().contains("sensor_drop"));
    }
}
