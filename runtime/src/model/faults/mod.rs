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
//! * [`FaultEvent`] (of a [`FaultKind`]) / [`FaultCounters`] — what happened, for `events.json`
//!   and the statistics.
//!
//! Random decisions (dropout, noise) are a hash of (scenario seed, stream, robot, time index),
//! SplitMix64-finalised: no generator state, the same in every process and build, independent of
//! the order in which processes evaluate them.

use serde::{Deserialize, Serialize};

use crate::model::scenario::Timing;
use crate::wire::msg::{Neighbors, RobotTruth};

mod inject;
#[cfg(test)]
mod tests;
mod watchdog;

pub use inject::{OdometryFaults, SensorFaults, Windows};
pub use watchdog::CommandWatchdog;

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
    /// a_max, the physical bound on a command's acceleration |a_c| (m/s²): the world rejects a
    /// command above it (docs/MODEL.md §8.7). Default [`DEFAULT_A_MAX_MPS2`].
    pub a_max_mps2: f64,
}

/// Default a_max (m/s², ≈ 100 g): no wheeled robot accelerates like this, and it is ten times the
/// worst case of the paper's acceleration law with paper-sim's gains (k_v·2v_m + 2v_m/T = 104 m/s²).
pub const DEFAULT_A_MAX_MPS2: f64 = 1000.0;

impl Default for WatchdogSpec {
    fn default() -> Self {
        Self {
            command_timeout_periods: 5,
            fallback: Fallback::Brake,
            lockstep_wait_s: 10.0,
            a_max_mps2: DEFAULT_A_MAX_MPS2,
        }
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
    // bounded: `Duration::from_secs_f64` panics on huge values
    crate::model::scenario::check_wait_s(w.lockstep_wait_s).map_err(|m| ("watchdog.lockstep_wait_s".to_string(), m))?;
    if !(w.a_max_mps2.is_finite() && w.a_max_mps2 > 0.0) {
        return Err(("watchdog.a_max_mps2".into(), format!("must be a positive number, got {}", w.a_max_mps2)));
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
pub(crate) fn hash(words: &[u64]) -> u64 {
    words.iter().fold(0x243F_6A88_85A3_08D3, |h, &w| splitmix(h ^ w))
}

/// Uniform in [0, 1) from 53 bits.
pub(crate) fn uniform(h: u64) -> f64 {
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
    /// launcher saw (a process failing), wall-clock seconds since the children started until the
    /// launcher writes `events.json`, where every entry carries simulated time (and `wall_s`
    /// beside it; docs/MODEL.md §5.1, `launch/src/time_base.rs`).
    pub t_s: f64,
    /// The robot concerned, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<usize>,
    /// What happened (in `events.json` its snake_case name, e.g. `"fallback"`).
    pub event: FaultKind,
    /// Details for people.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

impl FaultEvent {
    /// An event at `t_ns` of simulated time.
    pub fn at(t_ns: u64, robot: Option<usize>, event: FaultKind, detail: impl Into<String>) -> Self {
        Self { t_s: t_ns as f64 / 1e9, robot, event, detail: detail.into() }
    }
}

/// The kind of a [`FaultEvent`]. `events.json` and [`Display`](std::fmt::Display) spell it in
/// snake_case ([`FaultKind::as_str`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The launcher reported robot i's agent dead (world).
    AgentDied,
    /// A new agent process runs in place of a dead one (world).
    AgentRestarted,
    /// Lock-step: robot i's agent missed its answer for too long; the world stops waiting (world).
    AgentUnresponsive,
    /// Robot i's commands stopped; the world applies the fallback (watchdog).
    Fallback,
    /// A command came again after a fallback or from a new agent (watchdog).
    CommandResumed,
    /// An injected odometry freeze started / ended (world).
    OdometryFrozen,
    OdometryResumed,
    /// An injected agent stall started / ended (agent).
    AgentStalled,
    AgentResumed,
    /// The world, sensor or recorder process ended during the run (launcher).
    ProcessFailed,
    /// A dead agent could not be restarted (launcher).
    RestartFailed,
    /// The launcher's pipe closed; the world stopped early (world).
    LauncherGone,
    /// The world rejected a command (non-finite, above a_max, or for a tick that does not
    /// exist); the first of each robot and reason (world).
    CommandRejected,
    /// An outside stream of robot i has no living publisher any more (its program ended or was
    /// killed): the agent stops waiting for it and takes the fallback from that tick (agent).
    StreamLost,
    /// An input sample of robot i came from a process the launcher did not register for the
    /// stream (a stranger); the first of each stream and process (agent).
    InputRejected,
    /// An input stream of robot i brought no valid sample for 3 control periods in a row: the
    /// agent takes the fallback (agent).
    StreamSilent,
}

impl FaultKind {
    /// Every kind, in declaration order.
    pub const ALL: [FaultKind; 16] = [
        FaultKind::AgentDied,
        FaultKind::AgentRestarted,
        FaultKind::AgentUnresponsive,
        FaultKind::Fallback,
        FaultKind::CommandResumed,
        FaultKind::OdometryFrozen,
        FaultKind::OdometryResumed,
        FaultKind::AgentStalled,
        FaultKind::AgentResumed,
        FaultKind::ProcessFailed,
        FaultKind::RestartFailed,
        FaultKind::LauncherGone,
        FaultKind::CommandRejected,
        FaultKind::StreamLost,
        FaultKind::InputRejected,
        FaultKind::StreamSilent,
    ];

    /// The name in `events.json`: `agent_died`, `fallback`, ….
    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::AgentDied => "agent_died",
            FaultKind::AgentRestarted => "agent_restarted",
            FaultKind::AgentUnresponsive => "agent_unresponsive",
            FaultKind::Fallback => "fallback",
            FaultKind::CommandResumed => "command_resumed",
            FaultKind::OdometryFrozen => "odometry_frozen",
            FaultKind::OdometryResumed => "odometry_resumed",
            FaultKind::AgentStalled => "agent_stalled",
            FaultKind::AgentResumed => "agent_resumed",
            FaultKind::ProcessFailed => "process_failed",
            FaultKind::RestartFailed => "restart_failed",
            FaultKind::LauncherGone => "launcher_gone",
            FaultKind::CommandRejected => "command_rejected",
            FaultKind::StreamLost => "stream_lost",
            FaultKind::InputRejected => "input_rejected",
            FaultKind::StreamSilent => "stream_silent",
        }
    }
}

impl std::fmt::Display for FaultKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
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
    events.sort_by(|a, b| {
        a.t_s.total_cmp(&b.t_s).then(a.robot.cmp(&b.robot)).then_with(|| a.event.as_str().cmp(b.event.as_str()))
    });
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
    /// Commands the world rejected (non-finite, above a_max, for a tick that does not exist).
    pub commands_rejected: u64,
    /// Commands the link lost (`[link]`), taken by the world as `FLAG_NO_COMMAND`.
    pub link_lost_commands: u64,
    /// Neighbour samples the link lost, taken by the agents as a placeholder.
    pub link_lost_neighbors: u64,
    /// Odometry samples of control ticks the link lost, taken by the agents as stale.
    pub link_lost_odometry: u64,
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
        self.commands_rejected += o.commands_rejected;
        self.link_lost_commands += o.link_lost_commands;
        self.link_lost_neighbors += o.link_lost_neighbors;
        self.link_lost_odometry += o.link_lost_odometry;
    }

    /// True if every counter is 0.
    pub fn is_zero(&self) -> bool {
        *self == Self::default()
    }

    /// `(name, value)` of every counter, in declaration order.
    pub fn entries(&self) -> [(&'static str, u64); 14] {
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
            ("commands_rejected", self.commands_rejected),
            ("link_lost_commands", self.link_lost_commands),
            ("link_lost_neighbors", self.link_lost_neighbors),
            ("link_lost_odometry", self.link_lost_odometry),
        ]
    }
}
