//! The per-robot controller: velocity field plus the acceleration law (the paper's eq. AccNoVA)
//! a_c = k_v·(v_c − v̂) + v̇_c, with v̇_c the backward difference of v_c over the control period.
//!
//! `Controller::step` is pure computation: no I/O, no allocation, deterministic (same inputs and
//! history → bit-identical outputs).

use nalgebra::Vector2;
use swarm_runtime::msg::NeighborRel;
use swarm_runtime::scenario::ControllerParams;
use swarm_runtime::tube::Projection;

use crate::terms::{terms, velocity_command, TermValues};

/// What one control tick produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Velocity command v_c (m/s).
    pub v_c: Vector2<f64>,
    /// Acceleration command a_c = k_v·(v_c − v̂) + v̇_c (m/s²).
    pub a_c: Vector2<f64>,
    /// Feed-forward v̇_c used in a_c (m/s²): 0 at the first tick and when feed-forward is off.
    pub v_c_dot: Vector2<f64>,
    /// The terms u1..u5 v_c was made from (m/s).
    pub terms: TermValues,
}

/// One robot's controller: parameters, control period and the previous velocity command.
#[derive(Debug, Clone)]
pub struct Controller {
    params: ControllerParams,
    /// Control period T (s), the step of the backward difference v̇_c = (v_c − v_c,prev)/T.
    control_period_s: f64,
    /// v_c of the previous tick (m/s); None before the first tick.
    prev_v_c: Option<Vector2<f64>>,
}

impl Controller {
    /// A controller with the given parameters and control period T (s, finite and > 0).
    pub fn new(params: ControllerParams, control_period_s: f64) -> Self {
        assert!(
            control_period_s.is_finite() && control_period_s > 0.0,
            "control period must be finite and > 0, got {control_period_s}"
        );
        Self { params, control_period_s, prev_v_c: None }
    }

    /// The parameters.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// The control period T (s).
    pub fn control_period_s(&self) -> f64 {
        self.control_period_s
    }

    /// One control tick: frame = tube projection of p̂, v_hat = odometry velocity v̂ (m/s),
    /// neighbours = relative-sensor records, active = not yet past the finishing line.
    pub fn step(
        &mut self,
        frame: &Projection,
        v_hat: Vector2<f64>,
        neighbors: &[NeighborRel],
        active: bool,
    ) -> ControlOutput {
        let terms = terms(&self.params, frame, neighbors, active);
        let v_c = velocity_command(&self.params, &terms);
        let v_c_dot = match self.prev_v_c {
            Some(prev) if self.params.feedforward => (v_c - prev) / self.control_period_s,
            _ => Vector2::zeros(),
        };
        let a_c = (v_c - v_hat) * self.params.k_v + v_c_dot;
        self.prev_v_c = Some(v_c);
        ControlOutput { v_c, a_c, v_c_dot, terms }
    }

    /// Forgets the previous command: the next tick is a first tick again (v̇_c = 0).
    pub fn reset(&mut self) {
        self.prev_v_c = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{paper_sim, rel, straight_frame};

    fn v2(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn first_tick_has_no_feedforward_and_the_second_has_the_difference() {
        let p = paper_sim();
        let t = 0.02;
        let mut c = Controller::new(p, t);
        let v_hat = v2(0.2, 0.1);
        let f1 = straight_frame(v2(0.0, 0.0), 1.0);
        let o1 = c.step(&f1, v_hat, &[], true);
        assert_eq!(o1.v_c, v2(1.0, 0.0));
        assert_eq!(o1.v_c_dot, Vector2::zeros());
        assert_eq!(o1.a_c, (o1.v_c - v_hat) * p.k_v);
        // near the wall: v_c changes
        let f2 = straight_frame(v2(0.1, 0.78), 1.0);
        let o2 = c.step(&f2, v_hat, &[], true);
        assert_ne!(o2.v_c, o1.v_c);
        assert_eq!(o2.v_c_dot, (o2.v_c - o1.v_c) / t);
        assert_eq!(o2.a_c, (o2.v_c - v_hat) * p.k_v + (o2.v_c - o1.v_c) / t);
        // reset: first tick again
        c.reset();
        let o3 = c.step(&f1, v_hat, &[], true);
        assert_eq!(o3.v_c_dot, Vector2::zeros());
    }

    #[test]
    fn feedforward_off_means_none() {
        let p = ControllerParams { feedforward: false, ..paper_sim() };
        let mut c = Controller::new(p, 0.02);
        let v_hat = v2(-0.3, 0.0);
        c.step(&straight_frame(v2(0.0, 0.0), 1.0), v_hat, &[], true);
        let o = c.step(&straight_frame(v2(0.0, -0.75), 1.0), v_hat, &[], true);
        assert_eq!(o.v_c_dot, Vector2::zeros());
        assert_eq!(o.a_c, (o.v_c - v_hat) * p.k_v);
    }

    #[test]
    fn inactive_robot_runs_only_u1() {
        let p = paper_sim();
        let mut c = Controller::new(p, 0.02);
        let frame = straight_frame(v2(0.0, 0.9), 1.0);
        let nbs = [rel(v2(0.3, 0.0), v2(1.0, 0.0)), rel(v2(-1.5, 0.0), v2(0.0, 1.0))];
        let o = c.step(&frame, Vector2::zeros(), &nbs, false);
        assert_eq!(o.terms.u1, v2(-p.v_m, 0.0));
        assert_eq!(o.terms.u2 + o.terms.u3 + o.terms.u4 + o.terms.u5, Vector2::zeros());
        assert_eq!(o.v_c, v2(p.v_m, 0.0));
        // the same inputs while active do differ
        let o = c.step(&frame, Vector2::zeros(), &nbs, true);
        assert_ne!(o.v_c, v2(p.v_m, 0.0));
    }

    #[test]
    fn step_is_deterministic_and_finite() {
        let p = paper_sim();
        let run = || {
            let mut c = Controller::new(p, 0.02);
            let mut out = Vec::new();
            for k in 0..50 {
                let y = -1.5 + 0.06 * k as f64;
                let nbs = [rel(v2(0.3 - 0.01 * k as f64, 0.1), v2(0.1, -0.2)), rel(Vector2::zeros(), v2(0.0, 0.0))];
                let o = c.step(&straight_frame(v2(0.0, y), 1.0), v2(0.5, 1e150), &nbs, k % 7 != 0);
                for u in [o.v_c, o.a_c, o.v_c_dot] {
                    assert!(u.x.is_finite() && u.y.is_finite(), "tick {k}: {o:?}");
                    out.push(u.x.to_bits());
                    out.push(u.y.to_bits());
                }
            }
            out
        };
        assert_eq!(run(), run());
    }
}
