//! Scenarios: every parameter of a run (docs/MODEL.md §2–§4), read from TOML, validated with messages that
//! name the offending field, and the built-in scenarios `paper-sim` and `robotarium`.

use serde::{Deserialize, Serialize};

use crate::model::faults::{FaultSpec, WatchdogSpec};
use crate::model::link::{Link, LinkSpec};
use crate::model::tube::{CurveTube, HalfWidth};
pub use crate::wire::topics::RobotTopic;
use nalgebra::Vector2;

mod builtins;
mod feedforward;
mod overrides;
mod pairs;
mod streams;
mod validation;

pub use feedforward::FeedForward;
pub use overrides::{parse_value, Assignment};
pub use streams::{ExternalOverride, RobotSet, Source, StreamSpec};
pub use validation::{check_name, check_wait_s, MAX_COORD_M, MAX_NAME_LEN, MAX_TUBE_PATH_M, MAX_WAIT_S, MAX_WAYPOINTS};

/// Which of the paper's controllers runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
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

/// A controller name that is neither `original` nor `robust`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{0}` (expected `original` or `robust`)")]
pub struct UnknownController(pub String);

impl std::str::FromStr for ControllerKind {
    type Err = UnknownController;
    fn from_str(s: &str) -> Result<Self, UnknownController> {
        match s {
            "original" => Ok(Self::Original),
            "robust" => Ok(Self::Robust),
            other => Err(UnknownController(other.to_string())),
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

/// Controller parameters (docs/MODEL.md §4). Units in each doc line.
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
    /// Feed-forward v̇_c in the acceleration law: `off`, `backward`, `filtered` or `implicit`
    /// (docs/MODEL.md §4.6); `true`/`false` are read as `backward`/`off`.
    #[serde(default = "feedforward::default_mode")]
    pub feedforward: FeedForward,
    /// τ, time constant of the `filtered` feed-forward's low-pass (s).
    #[serde(default = "feedforward::default_tau_s")]
    pub feedforward_tau_s: f64,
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
    /// Lock-step only: how long (wall clock, s) an agent waits for an *external* stream's
    /// sample of the current tick before it counts the tick as missed (stale, then silent after
    /// 3 missed ticks: brake). Simulated streams are waited for without a deadline (the world is
    /// the clock). Realtime has its own deadline: 3 control periods without a new sample.
    #[serde(default = "default_input_timeout")]
    pub lockstep_input_timeout_s: f64,
}

fn default_input_timeout() -> f64 {
    5.0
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
    /// The control period T in integer nanoseconds: the spacing of the control ticks on the
    /// physics grid, [`Timing::control_every`] physics steps of [`Timing::dt_ns`] (validated
    /// scenarios: T = dt·k exactly). Every task takes its period from here.
    pub fn control_period_ns(&self) -> u64 {
        self.dt_ns() * self.control_every()
    }
    /// How long (wall clock) the lock-step world waits for an agent's command before it gives
    /// up: 10 s, or longer than an agent may spend waiting for two external input streams.
    pub fn lockstep_command_timeout(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64((2.0 * self.lockstep_input_timeout_s + 5.0).max(10.0))
    }
    /// Physics steps per noise period.
    pub fn noise_every(&self) -> u64 {
        (self.noise_period_s / self.physics_dt_s).round() as u64
    }
}

/// Odometry drift model (docs/MODEL.md §2).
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

/// The curve virtual tube (docs/MODEL.md §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TubeSpec {
    /// Waypoints [x, y] (m) the generating curve passes through, in travel order.
    #[serde(deserialize_with = "pairs::exact")]
    pub waypoints: Vec<[f64; 2]>,
    /// Closed loop (no finishing line) or open tube.
    #[serde(default)]
    pub closed: bool,
    /// Constant half-width r_t (m); exclusive with `half_width_profile`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_width: Option<f64>,
    /// Half-width profile: [s (m of arc length), r_t (m)] knots, s increasing.
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "pairs::exact_opt")]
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
    Positions {
        #[serde(deserialize_with = "pairs::exact")]
        positions: Vec<[f64; 2]>,
    },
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
    /// Command timeout and fallback of the world (`[watchdog]`).
    #[serde(default)]
    pub watchdog: WatchdogSpec,
    /// Fault injection (`[faults]`, all off by default).
    #[serde(default)]
    pub faults: FaultSpec,
    /// Per-robot stream sources (`[[streams]]`): which of robot i's odometry, neighbours and
    /// command come from an outside publisher instead of the simulation. Robots not listed are
    /// all `sim`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub streams: Vec<StreamSpec>,
    /// Link faults on the streams (`[link]`, [`crate::model::link`]): loss modelled by the receiving
    /// tasks (and `swarm sim`), delay, jitter and bandwidth by a bridge in realtime.
    #[serde(default, skip_serializing_if = "LinkSpec::is_empty")]
    pub link: LinkSpec,
    /// The agent binary every robot runs (`[agent]`): the built-in `robot_agent` by default.
    #[serde(default, skip_serializing_if = "AgentSpec::is_default")]
    pub agent: AgentSpec,
}

/// Which program runs each robot's agent (`[agent]`; `swarm run --agent-bin PATH` sets it).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// Path of an agent binary built around a controller of one's own (the template:
    /// `examples/my_controller/`), absolute or relative to the directory `swarm run` starts in;
    /// none: the built-in `robot_agent` beside `swarm`. A host-local choice: not part of the
    /// scenario's fingerprint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bin: Option<String>,
}

impl AgentSpec {
    pub fn is_default(&self) -> bool {
        self.bin.is_none()
    }
}

/// Longest `[agent] bin` path (bytes).
pub const MAX_AGENT_BIN_LEN: usize = 4096;

/// A scenario that failed to load or validate; `field` names the offending key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ScenarioError {
    /// Dotted path of the offending field (e.g. `controller.r_a`), or the file.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

fn err(field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError { field: field.into(), message: message.into() }
}

/// Command-line overrides shared by `swarm sim`, `swarm run` and the process binaries.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    pub controller: Option<ControllerKind>,
    pub seed: Option<u64>,
    pub robots: Option<usize>,
    pub duration_s: Option<f64>,
    /// Turn the odometry noise off.
    pub no_noise: bool,
    /// Streams to take from outside publishers (`--external STREAM:ROBOTS`).
    pub external: Vec<ExternalOverride>,
}

/// A validated scenario with its tube built and its start positions resolved.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub scenario: Scenario,
    pub tube: CurveTube,
    /// Start position of each robot (m).
    pub starts: Vec<Vector2<f64>>,
    /// The `[link]` table resolved: each stream's loss.
    pub link: Link,
}

/// Longest simulated duration a scenario may ask for (s, ≈ 116 days).
pub const MAX_DURATION_S: f64 = 1e7;
/// Shortest physics step (s): the realtime world is paced on absolute deadlines, not below 1 µs.
pub const MIN_PHYSICS_DT_S: f64 = 1e-6;

/// Names of the built-in scenarios; the first is the default.
pub const BUILTIN_NAMES: [&str; 2] = ["paper-sim", "robotarium"];

impl Scenario {
    /// Parses a scenario from TOML (unknown keys are errors).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        toml::from_str::<Scenario>(text).map_err(|e| {
            let msg = e.message().to_string();
            let at = e
                .span()
                .map(|sp| {
                    let line = text[..sp.start.min(text.len())].matches('\n').count() + 1;
                    format!(" (line {line})")
                })
                .unwrap_or_default();
            err(origin, format!("{msg}{at}"))
        })
    }

    /// Loads a built-in scenario by name, or a TOML file by path.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some(s) = Self::builtin(name_or_path) {
            return Ok(s);
        }
        let path = std::path::Path::new(name_or_path);
        if !path.exists() && !name_or_path.contains('/') && !name_or_path.ends_with(".toml") {
            return Err(err(
                name_or_path,
                format!("no such built-in scenario or file (built-ins: {})", BUILTIN_NAMES.join(", ")),
            ));
        }
        let text =
            std::fs::read_to_string(path).map_err(|e| err(name_or_path, format!("cannot read scenario file: {e}")))?;
        Self::from_toml_with_base(&text, name_or_path)
    }

    /// The scenario as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises")
    }

    /// What both hosts of a split run must agree on, as a hash (hex, 16 bytes of SHA-256): the
    /// whole scenario as TOML but its stream sources (a host marks the streams it gets from
    /// outside or from the other host external; that is its own business), and the run's `mode`.
    pub fn fingerprint(&self, mode: &str) -> String {
        use sha2::{Digest, Sha256};
        let shared = Scenario { streams: Vec::new(), agent: AgentSpec::default(), ..self.clone() };
        let mut h = Sha256::new();
        h.update(shared.to_toml().as_bytes());
        h.update(format!("\nmode={mode}\n").as_bytes());
        h.finalize()[..16].iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Applies command-line overrides.
    pub fn apply(&mut self, o: &Overrides) {
        if let Some(c) = o.controller {
            self.controller.kind = c;
        }
        if let Some(s) = o.seed {
            self.seed = s;
        }
        if let Some(m) = o.robots {
            self.robots = m;
        }
        if let Some(d) = o.duration_s {
            self.duration_s = d;
        }
        if o.no_noise {
            self.noise.enabled = false;
        }
        for e in &o.external {
            let robots = match &e.robots {
                RobotSet::All => (0..self.robots).collect(),
                RobotSet::List(l) => l.clone(),
            };
            for r in robots {
                self.set_source(e.stream, r, Source::External);
            }
        }
    }

    /// Where robot `robot`'s `stream` comes from.
    pub fn source(&self, stream: RobotTopic, robot: usize) -> Source {
        self.streams.iter().find(|s| s.robot == robot).map_or(Source::Sim, |s| s.get(stream))
    }

    /// True if robot `robot`'s `stream` comes from an outside publisher.
    /// How long (wall clock) the lock-step world waits at a control tick for an agent that
    /// neither answers nor is reported dead before it stops waiting for it:
    /// `watchdog.lockstep_wait_s`, and with external streams never less than an agent may spend
    /// waiting for them ([`Timing::lockstep_command_timeout`]).
    pub fn lockstep_agent_wait(&self) -> std::time::Duration {
        let mut s = self.watchdog.lockstep_wait_s;
        if !self.streams.is_empty() {
            s = s.max(self.timing.lockstep_command_timeout().as_secs_f64());
        }
        std::time::Duration::from_secs_f64(s)
    }

    pub fn is_external(&self, stream: RobotTopic, robot: usize) -> bool {
        self.source(stream, robot) == Source::External
    }

    /// Sets where robot `robot`'s `stream` comes from (adds or edits its `[[streams]]` entry).
    pub fn set_source(&mut self, stream: RobotTopic, robot: usize, source: Source) {
        if let Some(s) = self.streams.iter_mut().find(|s| s.robot == robot) {
            s.set(stream, source);
        } else {
            let mut s = StreamSpec { robot, odometry: Source::Sim, neighbors: Source::Sim, command: Source::Sim };
            s.set(stream, source);
            self.streams.push(s);
            self.streams.sort_by_key(|s| s.robot);
        }
    }

    /// Every external stream of the scenario as (stream, robot), robots in order.
    pub fn external_streams(&self) -> Vec<(RobotTopic, usize)> {
        let mut out = Vec::new();
        for s in &self.streams {
            for t in [RobotTopic::Odometry, RobotTopic::Neighbors, RobotTopic::Command] {
                if s.get(t) == Source::External {
                    out.push((t, s.robot));
                }
            }
        }
        out
    }

    /// Number of physics steps of the whole run.
    pub fn total_steps(&self) -> u64 {
        (self.duration_s / self.timing.physics_dt_s).round() as u64
    }

    /// Builds the tube (without the curvature check).
    pub fn build_tube(&self) -> Result<CurveTube, ScenarioError> {
        let wps: Vec<Vector2<f64>> = self.tube.waypoints.iter().map(|w| Vector2::new(w[0], w[1])).collect();
        let hw = match (&self.tube.half_width, &self.tube.half_width_profile) {
            (Some(r), None) => HalfWidth::Constant(*r),
            (None, Some(p)) => HalfWidth::Profile(p.iter().map(|k| (k[0], k[1])).collect()),
            (Some(_), Some(_)) => return Err(err("tube", "set either half_width or half_width_profile, not both")),
            (None, None) => return Err(err("tube.half_width", "missing: set half_width or half_width_profile")),
        };
        CurveTube::new(&wps, self.tube.closed, hw).map_err(|e| err(format!("tube.{}", e.field), e.message))
    }

    /// Validates every parameter, builds the tube and resolves the start positions.
    pub fn prepare(&self) -> Result<Prepared, ScenarioError> {
        self.validate_numbers()?;
        if let Some(b) = &self.agent.bin {
            if b.is_empty() || b.len() > MAX_AGENT_BIN_LEN || b.contains('\0') {
                return Err(err(
                    "agent.bin",
                    format!("must be a path of 1 to {MAX_AGENT_BIN_LEN} bytes without NUL (an agent binary)"),
                ));
            }
        }
        self.validate_feedforward()?;
        self.link.validate(self.robots)?;
        let tube = self.build_tube()?;
        tube.check_curvature().map_err(|e| err(format!("tube.{}", e.field), e.message))?;
        validation::check_overlap(&tube)?;
        let starts = self.start_positions(&tube)?;
        let c = &self.controller;
        for (i, p) in starts.iter().enumerate() {
            let pr = tube.project(p);
            if pr.d_t <= c.r_s {
                return Err(err(
                    "start",
                    format!(
                        "robot {i} starts at ({:.3}, {:.3}), outside the tube: its safety disc must be inside (d_t = {:.3} m, needs > r_s = {} m)",
                        p.x, p.y, pr.d_t, c.r_s
                    ),
                ));
            }
            if tube.has_passed(p) {
                return Err(err("start", format!("robot {i} starts beyond the finishing line")));
            }
            for (j, q) in starts.iter().enumerate().take(i) {
                let d = (p - q).norm();
                if d <= 2.0 * c.r_s {
                    return Err(err(
                        "start",
                        format!(
                            "robots {j} and {i} overlap at the start: {d:.3} m apart, needs > 2 r_s = {} m",
                            2.0 * c.r_s
                        ),
                    ));
                }
            }
        }
        Ok(Prepared { scenario: self.clone(), tube, starts, link: Link::new(&self.link, self.robots) })
    }

    fn start_positions(&self, tube: &CurveTube) -> Result<Vec<Vector2<f64>>, ScenarioError> {
        match &self.start {
            StartSpec::Positions { positions } => {
                if positions.len() < self.robots {
                    return Err(err(
                        "start.positions",
                        format!("{} positions given for {} robots", positions.len(), self.robots),
                    ));
                }
                for (i, p) in positions.iter().enumerate() {
                    if !p[0].is_finite() || !p[1].is_finite() {
                        return Err(err(format!("start.positions[{i}]"), "must be finite numbers"));
                    }
                }
                Ok(positions.iter().take(self.robots).map(|p| Vector2::new(p[0], p[1])).collect())
            }
            StartSpec::Grid { cols, spacing_m, s0_m } => {
                if *cols == 0 {
                    return Err(err("start.cols", "must be at least 1"));
                }
                if !(spacing_m.is_finite() && *spacing_m > 0.0) {
                    return Err(err("start.spacing_m", format!("must be a positive number, got {spacing_m}")));
                }
                if !s0_m.is_finite() {
                    return Err(err("start.s0_m", "must be a finite number"));
                }
                let m = self.robots;
                let rows = m.div_ceil(*cols);
                let mut out = Vec::with_capacity(m);
                for r in 0..rows {
                    let in_row = (*cols).min(m - r * cols);
                    let s = s0_m + r as f64 * spacing_m;
                    let (g, n) = (tube.point(s), tube.normal(s));
                    for c in 0..in_row {
                        let lateral = (c as f64 - (in_row as f64 - 1.0) / 2.0) * spacing_m;
                        out.push(g + n * lateral);
                    }
                }
                Ok(out)
            }
        }
    }
}
