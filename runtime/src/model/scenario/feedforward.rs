//! The feed-forward v̇_c of the acceleration law a_c = k_v·(v_c − v̂) + v̇_c (docs/MODEL.md §4.6):
//! which mode, and its time constant. A scenario file may also give the old boolean
//! (`true` = `backward`, `false` = `off`).

use serde::{Deserialize, Serialize};

use super::{err, Scenario, ScenarioError};

/// How the agent forms v̇_c.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", try_from = "FeedForwardRepr", into = "String")]
pub enum FeedForward {
    /// v̇_c = 0.
    Off,
    /// Backward difference over the control period T: (v_c[k] − v_c[k−1])/T.
    Backward,
    /// The backward difference through a first-order low-pass of time constant τ
    /// (`feedforward_tau_s`): y[k] = (τ·y[k−1] + v_c[k] − v_c[k−1])/(τ + T).
    Filtered,
    /// The algebraic loop through u5 solved: the part of v̇_c that depends on the robot's own
    /// acceleration is moved to the left-hand side, (I + k5·N·J)·a_c = k_v·(v_c − v̂) − J·Ṡ₀.
    Implicit,
}

impl FeedForward {
    /// The names a scenario accepts.
    pub const NAMES: [&'static str; 4] = ["off", "backward", "filtered", "implicit"];

    pub fn as_str(self) -> &'static str {
        match self {
            FeedForward::Off => "off",
            FeedForward::Backward => "backward",
            FeedForward::Filtered => "filtered",
            FeedForward::Implicit => "implicit",
        }
    }
}

impl std::str::FromStr for FeedForward {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "off" => Ok(Self::Off),
            "backward" => Ok(Self::Backward),
            "filtered" => Ok(Self::Filtered),
            "implicit" => Ok(Self::Implicit),
            other => Err(format!("unknown feed-forward mode `{other}` (expected one of {})", Self::NAMES.join(", "))),
        }
    }
}

impl From<FeedForward> for String {
    fn from(f: FeedForward) -> String {
        f.as_str().to_string()
    }
}

/// What a scenario file may write: a mode name or the old on/off boolean.
#[derive(Deserialize)]
#[serde(untagged)]
enum FeedForwardRepr {
    Bool(bool),
    Name(String),
}

impl TryFrom<FeedForwardRepr> for FeedForward {
    type Error = String;
    fn try_from(r: FeedForwardRepr) -> Result<Self, String> {
        match r {
            FeedForwardRepr::Bool(true) => Ok(Self::Backward),
            FeedForwardRepr::Bool(false) => Ok(Self::Off),
            FeedForwardRepr::Name(n) => n.parse(),
        }
    }
}

/// Default time constant τ of the filtered feed-forward (s), chosen from the measurements in the
/// docs/PAPER.md.
pub fn default_tau_s() -> f64 {
    0.2
}

/// A file that leaves `feedforward` out gets the filtered difference, like the built-ins.
pub fn default_mode() -> FeedForward {
    FeedForward::Filtered
}

impl Scenario {
    /// Checks the feed-forward parameters (τ finite and > 0).
    pub fn validate_feedforward(&self) -> Result<(), ScenarioError> {
        let tau = self.controller.feedforward_tau_s;
        if !(tau.is_finite() && tau > 0.0) {
            return Err(err(
                "controller.feedforward_tau_s",
                format!("must be a positive number of seconds, got {tau}"),
            ));
        }
        Ok(())
    }
}
