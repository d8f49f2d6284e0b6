//! Scenarios: every parameter of a run (SPEC §2–§4), read from TOML, validated with messages that
//! name the offending field, and the built-in scenarios `paper-sim` and `robotarium`.

use serde::{Deserialize, Serialize};
use std::fmt;

use crate::faults::{FaultSpec, WatchdogSpec};
pub use crate::ipc::RobotTopic;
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
}

/// Where one per-robot stream comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// The simulation publishes it (world: odometry, relative_sensor: neighbours, robot_agent:
    /// command).
    #[default]
    Sim,
    /// An outside program publishes it (a real sensor driver, a HIL test, a controller of your
    /// own); the simulated publisher stands aside for that robot and the launcher waits for the
    /// outside one at start.
    External,
}

impl Source {
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Sim => "sim",
            Source::External => "external",
        }
    }
}

/// One `[[streams]]` entry: the sources of robot `robot`'s streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamSpec {
    /// Robot index (0-based, < robots).
    pub robot: usize,
    /// `swarm/robot/{i}/odometry`: the world (`sim`) or an outside odometry.
    #[serde(default)]
    pub odometry: Source,
    /// `swarm/robot/{i}/neighbors`: the relative_sensor (`sim`) or an outside sensor.
    #[serde(default)]
    pub neighbors: Source,
    /// `swarm/robot/{i}/command`: robot_agent i (`sim`) or an outside controller (the launcher
    /// then starts no robot_agent for robot i).
    #[serde(default)]
    pub command: Source,
}

impl StreamSpec {
    fn get(&self, topic: RobotTopic) -> Source {
        match topic {
            RobotTopic::Odometry => self.odometry,
            RobotTopic::Neighbors => self.neighbors,
            RobotTopic::Command => self.command,
        }
    }

    fn set(&mut self, topic: RobotTopic, source: Source) {
        match topic {
            RobotTopic::Odometry => self.odometry = source,
            RobotTopic::Neighbors => self.neighbors = source,
            RobotTopic::Command => self.command = source,
        }
    }
}

/// Which robots an `--external STREAM:ROBOTS` override names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RobotSet {
    /// Every robot of the scenario.
    All,
    /// These robot indices.
    List(Vec<usize>),
}

/// One `--external STREAM:ROBOTS` override: make `stream` of those robots external.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExternalOverride {
    pub stream: RobotTopic,
    pub robots: RobotSet,
}

impl std::str::FromStr for ExternalOverride {
    type Err = String;
    /// `odometry:0`, `neighbors:0,2,5`, `neighbors:1-3`, `command:all`.
    fn from_str(s: &str) -> Result<Self, String> {
        let usage = "expected STREAM:ROBOTS with STREAM = odometry, neighbors or command and ROBOTS = all, an index, a list (0,2) or a range (1-3), e.g. neighbors:0";
        let (stream, robots) = s.split_once(':').ok_or_else(|| format!("`{s}`: {usage}"))?;
        let stream = match stream {
            "odometry" => RobotTopic::Odometry,
            "neighbors" => RobotTopic::Neighbors,
            "command" => RobotTopic::Command,
            other => return Err(format!("`{s}`: unknown stream `{other}` ({usage})")),
        };
        if robots == "all" {
            return Ok(Self { stream, robots: RobotSet::All });
        }
        let mut list = Vec::new();
        for part in robots.split(',') {
            let bad = || format!("`{s}`: `{part}` is not a robot index or range ({usage})");
            if let Some((a, b)) = part.split_once('-') {
                let (a, b): (usize, usize) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
                if a > b {
                    return Err(bad());
                }
                list.extend(a..=b);
            } else {
                list.push(part.parse().map_err(|_| bad())?);
            }
        }
        Ok(Self { stream, robots: RobotSet::List(list) })
    }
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
}

/// Longest simulated duration a scenario may ask for (s, ≈ 116 days).
pub const MAX_DURATION_S: f64 = 1e7;
/// Shortest physics step (s): the realtime world is paced on absolute deadlines, not below 1 µs.
pub const MIN_PHYSICS_DT_S: f64 = 1e-6;

/// Names of the built-in scenarios; the first is the default.
pub const BUILTIN_NAMES: [&str; 2] = ["paper-sim", "robotarium"];

impl Scenario {
    /// The paper's simulation (M = 6, r_t = 1 m, 33 s, σ_p = σ_v = 1) in an S-shaped open tube
    /// of 26.8 m. Feed-forward is off: with v̇_c taken by backward difference over the control
    /// period, u5 feeds −k5·N·a back into a_c, a discrete recursion with gain k5·N ≥ 1 that makes
    /// the robust controller chatter (see the README).
    pub fn paper_sim() -> Self {
        Scenario {
            name: "paper-sim".into(),
            seed: 1,
            robots: 6,
            duration_s: 33.0,
            timing: Timing {
                physics_dt_s: 0.001,
                control_period_s: 0.02,
                noise_period_s: 0.02,
                lockstep_input_timeout_s: default_input_timeout(),
            },
            controller: ControllerParams {
                kind: ControllerKind::Robust,
                k2: 1.0,
                k3: 1.0,
                k4: 2.0,
                k5: 1.0,
                k_v: 2.0,
                r_s: 0.2,
                r_a: 0.3,
                r_c: 1.0,
                r_d: 2.0,
                v_m: 1.0,
                eps_m: 1e-6,
                eps_t: 1e-6,
                eps_s: 1e-6,
                feedforward: false,
                terms: Terms::default(),
            },
            noise: Noise { sigma_p: 1.0, sigma_v: 1.0, enabled: true },
            tube: TubeSpec {
                waypoints: vec![[0.0, 0.0], [6.5, 1.2], [13.0, -0.8], [19.5, 0.8], [26.0, 0.0]],
                closed: false,
                half_width: Some(1.0),
                half_width_profile: None,
            },
            start: StartSpec::Grid { cols: 3, spacing_m: 0.6, s0_m: 0.5 },
            watchdog: WatchdogSpec::default(),
            faults: FaultSpec::default(),
            streams: Vec::new(),
        }
    }

    /// The paper's Robotarium experiment (M = 10, closed tube, r_t = 0.25 m, 70 s) on a closed
    /// loop that fits the 3.2 m × 2 m arena.
    pub fn robotarium() -> Self {
        let waypoints = (0..12)
            .map(|k| {
                let th = (k as f64) * std::f64::consts::PI / 6.0;
                [1.25 * th.cos(), 0.7 * th.sin()]
            })
            .collect();
        Scenario {
            name: "robotarium".into(),
            seed: 1,
            robots: 10,
            duration_s: 70.0,
            timing: Timing {
                physics_dt_s: 0.001,
                control_period_s: 0.02,
                noise_period_s: 0.02,
                lockstep_input_timeout_s: default_input_timeout(),
            },
            controller: ControllerParams {
                kind: ControllerKind::Robust,
                k2: 1.0,
                k3: 1.0,
                k4: 2.0,
                k5: 1.0,
                k_v: 2.0,
                r_s: 0.075,
                r_a: 0.125,
                r_c: 0.3,
                r_d: 1.0,
                v_m: 0.1,
                eps_m: 1e-6,
                eps_t: 1e-6,
                eps_s: 1e-6,
                feedforward: false,
                terms: Terms::default(),
            },
            noise: Noise { sigma_p: 1e-5, sigma_v: 1e-5, enabled: true },
            tube: TubeSpec { waypoints, closed: true, half_width: Some(0.25), half_width_profile: None },
            start: StartSpec::Grid { cols: 2, spacing_m: 0.2, s0_m: 0.2 },
            watchdog: WatchdogSpec::default(),
            faults: FaultSpec::default(),
            streams: Vec::new(),
        }
    }

    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "paper-sim" => Some(Self::paper_sim()),
            "robotarium" => Some(Self::robotarium()),
            _ => None,
        }
    }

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
        Self::from_toml_str(&text, name_or_path)
    }

    /// The scenario as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises")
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
        let tube = self.build_tube()?;
        tube.check_curvature().map_err(|e| err(format!("tube.{}", e.field), e.message))?;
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
        Ok(Prepared { scenario: self.clone(), tube, starts })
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

    fn validate_numbers(&self) -> Result<(), ScenarioError> {
        fn pos(field: &str, v: f64) -> Result<(), ScenarioError> {
            if !v.is_finite() {
                return Err(err(field, format!("must be a finite number, got {v}")));
            }
            if v <= 0.0 {
                return Err(err(field, format!("must be positive, got {v}")));
            }
            Ok(())
        }
        fn nonneg(field: &str, v: f64) -> Result<(), ScenarioError> {
            if !v.is_finite() || v < 0.0 {
                return Err(err(field, format!("must be a finite number ≥ 0, got {v}")));
            }
            Ok(())
        }
        if self.name.trim().is_empty() {
            return Err(err("name", "must not be empty"));
        }
        if self.robots == 0 {
            return Err(err("robots", "must be at least 1"));
        }
        if self.robots > crate::msg::MAX_ROBOTS {
            return Err(err(
                "robots",
                format!("at most {} robots are supported, got {}", crate::msg::MAX_ROBOTS, self.robots),
            ));
        }
        if self.seed > i64::MAX as u64 {
            return Err(err("seed", format!("must be at most {} (a TOML integer), got {}", i64::MAX, self.seed)));
        }
        pos("duration_s", self.duration_s)?;
        if self.duration_s > MAX_DURATION_S {
            return Err(err("duration_s", format!("must be at most {MAX_DURATION_S} s, got {} s", self.duration_s)));
        }
        for (k, st) in self.streams.iter().enumerate() {
            if st.robot >= self.robots {
                return Err(err(
                    format!("streams[{k}].robot"),
                    format!(
                        "robot {} does not exist: the scenario has {} robots (0..{})",
                        st.robot,
                        self.robots,
                        self.robots - 1
                    ),
                ));
            }
            if let Some(j) = self.streams[..k].iter().position(|o| o.robot == st.robot) {
                return Err(err(
                    format!("streams[{k}].robot"),
                    format!("robot {} is already listed in streams[{j}]; give each robot one entry", st.robot),
                ));
            }
        }
        let t = &self.timing;
        pos("timing.physics_dt_s", t.physics_dt_s)?;
        if t.physics_dt_s < MIN_PHYSICS_DT_S {
            return Err(err(
                "timing.physics_dt_s",
                format!("must be at least {MIN_PHYSICS_DT_S} s (1 µs), got {} s", t.physics_dt_s),
            ));
        }
        pos("timing.control_period_s", t.control_period_s)?;
        pos("timing.noise_period_s", t.noise_period_s)?;
        pos("timing.lockstep_input_timeout_s", t.lockstep_input_timeout_s)?;
        for (field, v) in [("timing.control_period_s", t.control_period_s), ("timing.noise_period_s", t.noise_period_s)]
        {
            let ratio = v / t.physics_dt_s;
            if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
                return Err(err(
                    field,
                    format!("must be a whole multiple of timing.physics_dt_s = {} s, got {v} s", t.physics_dt_s),
                ));
            }
        }
        if (t.physics_dt_s * 1e9 - (t.physics_dt_s * 1e9).round()).abs() > 1e-3 {
            return Err(err("timing.physics_dt_s", "must be a whole number of nanoseconds"));
        }
        let c = &self.controller;
        for (f, v) in
            [("controller.k2", c.k2), ("controller.k3", c.k3), ("controller.k4", c.k4), ("controller.k5", c.k5)]
        {
            nonneg(f, v)?;
        }
        for (f, v) in [
            ("controller.k_v", c.k_v),
            ("controller.r_s", c.r_s),
            ("controller.r_a", c.r_a),
            ("controller.r_c", c.r_c),
            ("controller.r_d", c.r_d),
            ("controller.v_m", c.v_m),
            ("controller.eps_m", c.eps_m),
            ("controller.eps_t", c.eps_t),
            ("controller.eps_s", c.eps_s),
        ] {
            pos(f, v)?;
        }
        if c.r_a <= c.r_s {
            return Err(err("controller.r_a", format!("must be greater than r_s = {} m, got {} m", c.r_s, c.r_a)));
        }
        if c.r_d <= c.r_c {
            return Err(err("controller.r_d", format!("must be greater than r_c = {} m, got {} m", c.r_c, c.r_d)));
        }
        if c.r_d < c.r_s + c.r_a {
            return Err(err(
                "controller.r_d",
                format!(
                    "must be at least r_s + r_a = {} m so every robot in avoidance range is sensed, got {} m",
                    c.r_s + c.r_a,
                    c.r_d
                ),
            ));
        }
        if c.eps_s >= 0.5 {
            return Err(err("controller.eps_s", format!("must be small (< 0.5), got {}", c.eps_s)));
        }
        nonneg("noise.sigma_p", self.noise.sigma_p)?;
        nonneg("noise.sigma_v", self.noise.sigma_v)?;
        for (i, w) in self.tube.waypoints.iter().enumerate() {
            if !w[0].is_finite() || !w[1].is_finite() {
                return Err(err(format!("tube.waypoints[{i}]"), "must be finite numbers"));
            }
        }
        if let Some(r) = self.tube.half_width {
            pos("tube.half_width", r)?;
            if r <= c.r_s {
                return Err(err(
                    "tube.half_width",
                    format!("must exceed r_s = {} m so a robot fits, got {r} m", c.r_s),
                ));
            }
        }
        if let Some(p) = &self.tube.half_width_profile {
            for (i, k) in p.iter().enumerate() {
                if !k[0].is_finite() {
                    return Err(err(format!("tube.half_width_profile[{i}]"), "arc length must be finite"));
                }
                pos(&format!("tube.half_width_profile[{i}]"), k[1])?;
            }
        }
        crate::faults::validate_watchdog(&self.watchdog).map_err(|(f, m)| err(f, m))?;
        crate::faults::validate_faults(&self.faults, self.robots, &self.timing).map_err(|(f, m)| err(f, m))?;
        Ok(())
    }
}

#[cfg(test)]
mod stream_tests {
    use super::*;

    #[test]
    fn streams_parse_from_toml_and_round_trip() {
        let mut sc = Scenario::paper_sim();
        let text = format!(
            "{}\n[[streams]]\nrobot = 0\nneighbors = \"external\"\n\n[[streams]]\nrobot = 2\nodometry = \"external\"\ncommand = \"external\"\n",
            sc.to_toml()
        );
        let parsed = Scenario::from_toml_str(&text, "x.toml").unwrap();
        assert!(parsed.is_external(RobotTopic::Neighbors, 0));
        assert!(!parsed.is_external(RobotTopic::Odometry, 0));
        assert!(parsed.is_external(RobotTopic::Odometry, 2));
        assert!(parsed.is_external(RobotTopic::Command, 2));
        assert!(!parsed.is_external(RobotTopic::Neighbors, 1));
        assert_eq!(
            parsed.external_streams(),
            vec![(RobotTopic::Neighbors, 0), (RobotTopic::Odometry, 2), (RobotTopic::Command, 2)]
        );
        parsed.prepare().unwrap();
        // the resolved TOML carries the streams
        assert_eq!(Scenario::from_toml_str(&parsed.to_toml(), "y").unwrap(), parsed);
        // no streams: nothing is written
        sc.streams.clear();
        assert!(!sc.to_toml().contains("streams"));
    }

    #[test]
    fn bad_streams_name_the_field() {
        let base = Scenario::paper_sim().to_toml();
        let e = Scenario::from_toml_str(&format!("{base}\n[[streams]]\nrobot = 0\nneighbors = \"real\"\n"), "f")
            .unwrap_err();
        assert!(e.message.contains("real"), "{e}");
        let e = Scenario::from_toml_str(&format!("{base}\n[[streams]]\nrobot = 0\nlidar = \"external\"\n"), "f")
            .unwrap_err();
        assert!(e.message.contains("lidar"), "{e}");
        let sc = Scenario::from_toml_str(&format!("{base}\n[[streams]]\nrobot = 6\nneighbors = \"external\"\n"), "f")
            .unwrap();
        let e = sc.prepare().unwrap_err();
        assert_eq!(e.field, "streams[0].robot", "{e}");
        let sc = Scenario::from_toml_str(
            &format!("{base}\n[[streams]]\nrobot = 1\n\n[[streams]]\nrobot = 1\nodometry = \"external\"\n"),
            "f",
        )
        .unwrap();
        let e = sc.prepare().unwrap_err();
        assert_eq!(e.field, "streams[1].robot", "{e}");
        assert!(e.message.contains("streams[0]"), "{e}");
    }

    #[test]
    fn external_overrides_parse_and_apply() {
        let o: ExternalOverride = "neighbors:0".parse().unwrap();
        assert_eq!(o, ExternalOverride { stream: RobotTopic::Neighbors, robots: RobotSet::List(vec![0]) });
        let o: ExternalOverride = "odometry:1-3,5".parse().unwrap();
        assert_eq!(o.robots, RobotSet::List(vec![1, 2, 3, 5]));
        assert_eq!("command:all".parse::<ExternalOverride>().unwrap().robots, RobotSet::All);
        for bad in ["neighbors", "lidar:0", "neighbors:x", "neighbors:3-1", "neighbors:"] {
            let e = bad.parse::<ExternalOverride>().unwrap_err();
            assert!(e.contains("STREAM:ROBOTS"), "{bad}: {e}");
        }
        let mut sc = Scenario::paper_sim();
        sc.apply(&Overrides {
            external: vec!["neighbors:0".parse().unwrap(), "odometry:all".parse().unwrap()],
            ..Default::default()
        });
        assert!(sc.is_external(RobotTopic::Neighbors, 0));
        assert!((0..6).all(|i| sc.is_external(RobotTopic::Odometry, i)));
        assert!(!sc.is_external(RobotTopic::Neighbors, 1));
        assert_eq!(sc.streams.len(), 6);
        sc.prepare().unwrap();
        let mut sc = Scenario::paper_sim();
        sc.apply(&Overrides { external: vec!["neighbors:9".parse().unwrap()], ..Default::default() });
        assert_eq!(sc.prepare().unwrap_err().field, "streams[0].robot");
    }
}
