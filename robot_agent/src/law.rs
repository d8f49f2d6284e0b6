//! The control-law API: what a robot's controller sees at a control tick and what it answers.
//!
//! A [`Controller`] gets, once per control tick of its robot, a [`Tick`]: the robot's own
//! (drifting) estimate p̂, v̂ from its odometry, the tube projection of p̂, its validated
//! neighbour set (exact relative states, nearest first) and the prepared scenario; it answers an
//! [`Action`], the acceleration command a_c (and, for the record, a velocity command v_c).
//! Everything around it stays the agent's ([`crate::task::Agent`]): input validation, the
//! stream deadlines, the brake/hold fallbacks (after which [`Controller::reset`] is called),
//! stalls, idling once the robot passed, stamping the command, statistics.
//!
//! The paper's two controllers are two implementations: [`Original`] (u1 + u2 + u3) and
//! [`Robust`] (u1 … u5), both over the one vector field and acceleration law of
//! [`crate::controller::VectorField`]. A binary of one's own is built around another
//! implementation with [`crate::node::main`] (the template: `examples/my_controller/`) and run
//! with `swarm run --agent-bin PATH` (or `[agent] bin` in the scenario).

use nalgebra::Vector2;
use swarm_runtime::model::scenario::{ControllerKind, Prepared};
use swarm_runtime::model::tube::Projection;
use swarm_runtime::wire::msg::NeighborRel;

use crate::controller::VectorField;

/// What a controller sees at one control tick of its robot.
#[derive(Debug, Clone, Copy)]
pub struct Tick<'a> {
    /// The robot's index i.
    pub robot: usize,
    /// The control tick t = k·T (ns of simulated time) the command is for.
    pub t_ns: u64,
    /// The robot's own estimated position p̂ (m, world frame), from its odometry.
    pub p_hat: Vector2<f64>,
    /// The robot's own estimated velocity v̂ (m/s, world frame).
    pub v_hat: Vector2<f64>,
    /// The tube projection of p̂ (nearest axis point, tangent, normal, half-width, d_t).
    pub frame: &'a Projection,
    /// The neighbour set of the tick: p̃_ij = p_i − p_j, ṽ_ij = v_i − v_j, nearest first.
    pub neighbors: &'a [NeighborRel],
    /// The robot has not passed the finishing line.
    pub active: bool,
    /// The run's scenario (parameters, timing) with its tube built.
    pub prep: &'a Prepared,
}

/// What a controller answers at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Action {
    /// The acceleration command a_c (m/s², world frame): what the world applies.
    pub a_c: Vector2<f64>,
    /// The velocity command v_c (m/s) the law tracks, recorded in the command (zero if none).
    pub v_c: Vector2<f64>,
}

/// A control law for one robot. Deterministic laws (same ticks → same actions) keep lock-step
/// runs bit-identical to `swarm sim`.
pub trait Controller: Send {
    /// Its name, for logs (`original`, `robust`, …).
    fn name(&self) -> &str;
    /// One control tick: the command for `tick`.
    fn step(&mut self, tick: &Tick<'_>) -> Action;
    /// The agent used a fallback (brake or hold) instead of this law: forget the history, the
    /// next tick is a first tick again.
    fn reset(&mut self) {}
}

impl std::fmt::Debug for dyn Controller + '_ {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Controller({})", self.name())
    }
}

/// How a binary makes robot i's controller for a prepared scenario.
pub type Factory = fn(&Prepared, usize) -> Box<dyn Controller>;

/// The paper's `original` controller: u1 + u2 + u3 (eq. VelNoVA), whatever the scenario's
/// `controller.kind` says, with the scenario's gains, radii and feed-forward.
#[derive(Debug, Clone)]
pub struct Original(VectorField);

/// The paper's `robust` controller: u1 + … + u5 (eq. vmdf), whatever the scenario's
/// `controller.kind` says.
#[derive(Debug, Clone)]
pub struct Robust(VectorField);

fn field(prep: &Prepared, kind: ControllerKind) -> VectorField {
    let sc = &prep.scenario;
    VectorField::new(
        swarm_runtime::model::scenario::ControllerParams { kind, ..sc.controller },
        sc.timing.control_period_s,
    )
}

impl Original {
    pub fn new(prep: &Prepared) -> Self {
        Self(field(prep, ControllerKind::Original))
    }
}

impl Robust {
    pub fn new(prep: &Prepared) -> Self {
        Self(field(prep, ControllerKind::Robust))
    }
}

fn step_field(f: &mut VectorField, tick: &Tick<'_>) -> Action {
    let out = f.step(tick.frame, tick.v_hat, tick.neighbors, tick.active);
    Action { a_c: out.a_c, v_c: out.v_c }
}

impl Controller for Original {
    fn name(&self) -> &str {
        "original"
    }
    fn step(&mut self, tick: &Tick<'_>) -> Action {
        step_field(&mut self.0, tick)
    }
    fn reset(&mut self) {
        self.0.reset();
    }
}

impl Controller for Robust {
    fn name(&self) -> &str {
        "robust"
    }
    fn step(&mut self, tick: &Tick<'_>) -> Action {
        step_field(&mut self.0, tick)
    }
    fn reset(&mut self) {
        self.0.reset();
    }
}

/// The built-in controller of the scenario (`controller.kind`): what `robot_agent` and
/// `swarm sim` run.
pub fn builtin(prep: &Prepared, _robot: usize) -> Box<dyn Controller> {
    match prep.scenario.controller.kind {
        ControllerKind::Original => Box::new(Original::new(prep)),
        ControllerKind::Robust => Box::new(Robust::new(prep)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::model::scenario::Scenario;

    fn tick<'a>(prep: &'a Prepared, frame: &'a Projection, nbs: &'a [NeighborRel]) -> Tick<'a> {
        Tick {
            robot: 0,
            t_ns: 0,
            p_hat: frame.m + frame.offset,
            v_hat: Vector2::new(0.3, -0.1),
            frame,
            neighbors: nbs,
            active: true,
            prep,
        }
    }

    #[test]
    fn the_builtin_is_the_scenarios_kind_and_equals_the_vector_field() {
        let mut sc = Scenario::paper_sim();
        sc.controller.kind = ControllerKind::Original;
        let prep = sc.prepare().unwrap();
        let p_hat = Vector2::new(1.0, 0.4);
        let frame = prep.tube.project(&p_hat);
        let nbs = [NeighborRel { p: [0.25, 0.1], v: [0.2, 0.0] }, NeighborRel { p: [-1.2, 0.3], v: [-0.1, 0.4] }];
        let mut b = builtin(&prep, 0);
        assert_eq!(b.name(), "original");
        let mut f = VectorField::new(sc.controller, sc.timing.control_period_s);
        for _ in 0..3 {
            let a = b.step(&tick(&prep, &frame, &nbs));
            let o = f.step(&frame, Vector2::new(0.3, -0.1), &nbs, true);
            assert_eq!((a.a_c, a.v_c), (o.a_c, o.v_c));
        }
        // robust differs from original on the same inputs (u4, u5 act)
        let mut r = Robust::new(&prep);
        let mut o = Original::new(&prep);
        assert_ne!(r.step(&tick(&prep, &frame, &nbs)), o.step(&tick(&prep, &frame, &nbs)));
    }
}
