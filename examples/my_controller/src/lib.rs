//! A controller of your own, as the agent of every robot: the template.
//!
//! Copy this crate, replace the body of [`MyController::step`] with your control law, build it
//! (`cargo build --release -p swarm-my-controller`) and run it:
//!
//! ```sh
//! swarm run --agent-bin target/release/my_controller          # or `[agent] bin = "…"` in a scenario
//! ```
//!
//! Everything around the law is the built-in agent's, unchanged (`swarm_robot_agent::node`):
//! the iceoryx2 ports, input validation and the guards on who may feed the robot, the stream
//! deadlines and the brake/hold fallbacks (after which [`MyController::reset`] is called), the
//! stalls, idling once the robot passed, the command's stamps, statistics and latency files.
//!
//! As shipped, the law is a copy of the paper's `original` controller (u1 + u2 + u3 with the
//! scenario's gains, radii and feed-forward), written with the library's vector field: a
//! lock-step run with it gives the same trajectory digest as the built-in agent running
//! `original` (tested: `tools/tests/controllers.rs`).

use swarm_robot_agent::law::{Action, Controller, Tick};
use swarm_robot_agent::VectorField;
use swarm_runtime::model::scenario::{ControllerKind, ControllerParams, Prepared};

/// Robot i's controller.
pub struct MyController {
    /// The paper's velocity field and acceleration law, `original` terms only.
    field: VectorField,
}

impl MyController {
    /// Robot `robot`'s controller for the run's scenario (`prep`: parameters, timing, the tube).
    pub fn new(prep: &Prepared, robot: usize) -> Self {
        let _ = robot; // the same law for every robot
        let sc = &prep.scenario;
        let params = ControllerParams { kind: ControllerKind::Original, ..sc.controller };
        Self { field: VectorField::new(params, sc.timing.control_period_s) }
    }

    /// The factory the binary hands the agent ([`swarm_robot_agent::node::main`]).
    pub fn boxed(prep: &Prepared, robot: usize) -> Box<dyn Controller> {
        Box::new(Self::new(prep, robot))
    }
}

impl Controller for MyController {
    fn name(&self) -> &str {
        "my_controller"
    }

    /// Your law: the tick's own estimate (`tick.p_hat`, `tick.v_hat`, `tick.frame` = the tube
    /// projection of p̂), the neighbour set (`tick.neighbors`: p_i − p_j, v_i − v_j, nearest
    /// first), `tick.active`, the scenario (`tick.prep`) in; the acceleration command a_c out.
    fn step(&mut self, tick: &Tick<'_>) -> Action {
        let out = self.field.step(tick.frame, tick.v_hat, tick.neighbors, tick.active);
        Action { a_c: out.a_c, v_c: out.v_c }
    }

    /// A fallback (brake or hold) ran instead of the law: the next tick is a first tick again.
    fn reset(&mut self) {
        self.field.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use swarm_runtime::model::scenario::Scenario;
    use swarm_runtime::wire::msg::NeighborRel;

    #[test]
    fn it_is_the_original_controller_whatever_the_scenario_says() {
        let prep = Scenario::paper_sim().prepare().unwrap(); // robust by default
        let p_hat = Vector2::new(2.0, 0.5);
        let frame = prep.tube.project(&p_hat);
        let nbs = [NeighborRel { p: [0.4, 0.1], v: [0.3, -0.2] }, NeighborRel { p: [-1.5, 0.2], v: [0.1, 0.1] }];
        let tick = Tick {
            robot: 0,
            t_ns: 0,
            p_hat,
            v_hat: Vector2::new(0.4, 0.0),
            frame: &frame,
            neighbors: &nbs,
            active: true,
            prep: &prep,
        };
        let mut mine = MyController::new(&prep, 0);
        let mut original = swarm_robot_agent::law::Original::new(&prep);
        let mut robust = swarm_robot_agent::law::Robust::new(&prep);
        for _ in 0..3 {
            let a = mine.step(&tick);
            assert_eq!(a, original.step(&tick));
            assert_ne!(a, robust.step(&tick));
        }
    }
}
