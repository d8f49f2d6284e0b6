//! Scenarios: every parameter of a run (SPEC §2–§4), read from TOML, validated with messages that
//! name the offending field, and the built-in scenarios `paper-sim` and `robotarium`.

use serde::{Deserialize, Serialize};
use std::fmt;

use crate::tube::{CurveTube, HalfWidth};
use nalgebra::Vector2;

/// Which of the paper's controllers runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// u1 + u2 + u3 (the paper's eq. VelNoVA).
    Original,
    /// u1 + … + u5 (the paper's eq. vmdf).
    Robust,
}

impl ControllerKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ControllerKind::Original => "original",
            ControllerKind::Robust => "robust",
        }
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "original" => Ok(Self::Original),
            "robust" => Ok(Self::Robust),
            other => Err(format!("unknown controller `{other}` (expected `original` or `robust`)")),
        }
    }
}

/// Switches for each term (ablations). A term runs when its switch is on and the controller
/// kind includes it (`original` never runs u4, u5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Terms {
    /// u1, line approaching term.
    pub u1: bool,
    /// u2, robot avoidance term.
    pub u2: bool,
    /// u3, tube keeping term.
    pub u3: bool,
    /// u4, cohesion term (robust only).
    pub u4: bool,
    /// u5, velocity alignment term (robust only).
    pub u5: bool,
}

impl Default for Terms {
    fn default() -> Self {
        Self { u1: true, u2: true, u3: true, u4: true, u5: true }
    }
}

/// Controller parameters (SPEC §4). Units in each doc line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerParams {
    /// Which controller runs.
    pub kind: ControllerKind,
    /// k2, gain of the robot-avoidance barrier V_m (m²/s).
    pub k2: f64,
    /// k3, gain of the tube-keeping barrier V_t (m²/s).
    pub k3: f64,
    /// k4, gain of the cohesion potential V_a (m/s · m).
    pub k4: f64,
    /// k5, gain of the velocity alignment term (dimensionless).
    pub k5: f64,
    /// k_v, velocity tracking gain of the acceleration law (1/s); not given in the paper.
    pub k_v: f64,
    /// r_s, safety radius of a robot (m).
    pub r_s: f64,
    /// r_a, avoidance radius (m), > r_s.
    pub r_a: f64,
    /// r_c, cohesion radius: no attraction closer than this (m).
    pub r_c: f64,
    /// r_d, detection radius of the relative sensor; attraction ends here (m), > r_c.
    pub r_d: f64,
    /// v_m, maximum permitted speed (m/s).
    pub v_m: f64,
    /// ε_m, keeps the robot barrier's denominator positive (dimensionless).
    pub eps_m: f64,
    /// ε_t, keeps the tube barrier's denominator positive (dimensionless).
    pub eps_t: f64,
    /// ε_s, fillet radius of the smooth saturation s(·) (dimensionless).
    pub eps_s: f64,
    /// Feed-forward v̇_c in the acceleration law on/off.
    #[serde(default = "yes")]
    pub feedforward: bool,
    /// Term switches (ablations).
    #[serde(default)]
    pub terms: Terms,
}

fn yes() -> bool {
    true
}

impl ControllerParams {
    /// Terms that actually run: the switches masked by the controller kind.
    pub fn effective_terms(&self) -> Terms {
        let robust = self.kind == ControllerKind::Robust;
        Terms {
            u1: self.terms.u1,
            u2: self.terms.u2,
            u3: self.terms.u3,
            u4: self.terms.u4 && robust,
            u5: self.terms.u5 && robust,
        }
    }
}

/// Loop periods (s). The control and noise periods must be whole multiples of the physics step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Physics step dt of the world (s), paper: 0.001.
    pub physics_dt_s: f64,
    /// Control period of every agent (s), paper: 0.02.
    pub control_period_s: f64,
    /// Period at which new odometry noise is drawn (s), paper: 0.02.
    pub noise_period_s: f64,
}

impl Timing {
    /// Physics step in integer nanoseconds.
    pub fn dt_ns(&self) -> u64 {
        (self.physics_dt_s * 1e9).round() as u64
    }
    /// Physics steps per control period.
    pub fn control_every(&self) -> u64 {
        (self.control_period_s / self.physics_dt_s).round() as u64
    }
    /// Physics steps per noise period.
    pub fn noise_every(&self) -> u64 {
        (self.noise_period_s / self.physics_dt_s).round() as u64
    }
}

/// Odometry drift model (SPEC §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    /// σ_p, per-axis variance of the position-rate noise n_p ((m/s)²).
    pub sigma_p: f64,
    /// σ_v, per-axis variance of the velocity noise n_v ((m/s)²).
    pub sigma_v: f64,
    /// Noise on/off (off: odometry is exact).
    #[serde(default = "yes")]
    pub enabled: bool,
}

/// The curve virtual tube (SPEC §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TubeSpec {
    /// Waypoints [x, y] (m) the generating curve passes through, in travel order.
    pub waypoints: Vec<[f64; 2]>,
    /// Closed loop (no finishing line) or open tube.
    #[serde(default)]
    pub closed: bool,
    /// Constant half-width r_t (m); exclusive with `half_width_profile`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_width: Option<f64>,
    /// Half-width profile: [s (m of arc length), r_t (m)] knots, s increasing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_width_profile: Option<Vec<[f64; 2]>>,
}

/// Where robots start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "layout", rename_all = "lowercase")]
pub enum StartSpec {
    /// A symmetric rectangular grid in the tube frame: `cols` robots across the tube, rows along
    /// it, `spacing_m` apart, the first row at arc length `s0_m`, the grid centred on the axis.
    Grid { cols: usize, spacing_m: f64, s0_m: f64 },
    /// Explicit start positions [x, y] (m), one per robot.
    Positions { positions: Vec<[f64; 2]> },
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Scenario name (reported in summaries).
    pub name: String,
    /// Seed of every noise stream.
    pub seed: u64,
    /// Number of robots M.
    pub robots: usize,
    /// Simulated duration (s); a run also ends once every robot passed.
    pub duration_s: f64,
    pub timing: Timing,
    pub controller: ControllerParams,
    pub noise: Noise,
    pub tube: TubeSpec,
    pub start: StartSpec,
}

/// A scenario that failed to load or validate; `field` names the offending key.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// Dotted path of the offending field (e.g. `controller.r_a`), or the file.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for ScenarioError {}

fn err(field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError { field: field.into(), message: message.into() }
}
