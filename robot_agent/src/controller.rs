//! The per-robot controller: velocity field plus the acceleration law (the paper's eq. AccNoVA)
//! a_c = k_v·(v_c − v̂) + v̇_c, with the feed-forward v̇_c formed as `controller.feedforward` says
//! (docs/MODEL.md §4.6): off, backward difference, filtered backward difference, or implicit
//! (the algebraic loop through u5 solved).
//!
//! `VectorField::step` is pure computation: no I/O, no allocation, deterministic (same inputs and
//! history → bit-identical outputs).

use nalgebra::{Matrix2, Vector2};
use swarm_runtime::model::scenario::{ControllerParams, FeedForward};
use swarm_runtime::model::tube::Projection;
use swarm_runtime::wire::msg::NeighborRel;

use crate::terms::{terms, velocity_command, TermValues};

/// What one control tick produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Velocity command v_c (m/s).
    pub v_c: Vector2<f64>,
    /// Acceleration command a_c = k_v·(v_c − v̂) + v̇_c (m/s²).
    pub a_c: Vector2<f64>,
    /// Feed-forward v̇_c used in a_c (m/s²): 0 at the first tick and when feed-forward is off;
    /// a_c − k_v·(v_c − v̂) in every mode.
    pub v_c_dot: Vector2<f64>,
    /// The terms u1..u5 v_c was made from (m/s).
    pub terms: TermValues,
}

/// What the feed-forward remembers from the previous tick.
#[derive(Debug, Clone, Copy)]
struct History {
    /// v_c (m/s).
    v_c: Vector2<f64>,
    /// The filtered derivative y (m/s², `filtered`).
    y: Vector2<f64>,
    /// S₀ = Σu − k5·N·v̂, the term sum without the robot's own velocity (m/s, `implicit`).
    s0: Vector2<f64>,
}

/// One robot's controller: parameters, control period and the previous tick's history.
#[derive(Debug, Clone)]
pub struct VectorField {
    params: ControllerParams,
    /// Control period T (s), the step of the backward difference v̇_c = (v_c − v_c,prev)/T.
    control_period_s: f64,
    /// The previous tick; None before the first tick.
    prev: Option<History>,
}

impl VectorField {
    /// A controller with the given parameters and control period T (s, finite and > 0).
    pub fn new(params: ControllerParams, control_period_s: f64) -> Self {
        assert!(
            control_period_s.is_finite() && control_period_s > 0.0,
            "control period must be finite and > 0, got {control_period_s}"
        );
        Self { params, control_period_s, prev: None }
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
        let own = self.params.k5 * terms.u5_count as f64;
        let s0 = terms.sum() - v_hat * own;
        let t = self.control_period_s;
        let tracking = (v_c - v_hat) * self.params.k_v;
        let (v_c_dot, y) = match (self.params.feedforward, self.prev) {
            (_, None) | (FeedForward::Off, _) => (Vector2::zeros(), Vector2::zeros()),
            (FeedForward::Backward, Some(h)) => ((v_c - h.v_c) / t, Vector2::zeros()),
            (FeedForward::Filtered, Some(h)) => {
                let tau = self.params.feedforward_tau_s;
                let y = (h.y * tau + (v_c - h.v_c)) / (tau + t);
                (y, y)
            }
            (FeedForward::Implicit, Some(h)) => (
                implicit_a_c(&terms.sum(), self.params.v_m, own, tracking, (s0 - h.s0) / t) - tracking,
                Vector2::zeros(),
            ),
        };
        let a_c = tracking + v_c_dot;
        self.prev = Some(History { v_c, y, s0 });
        ControlOutput { v_c, a_c, v_c_dot, terms }
    }

    /// Forgets the previous tick: the next tick is a first tick again (v̇_c = 0).
    pub fn reset(&mut self) {
        self.prev = None;
    }
}

/// The implicit feed-forward's a_c. With S = Σu = S₀ + k5·N·v (v the robot's own velocity) and
/// v_c = −sat(S, v_m), v̇_c = −J·(Ṡ₀ + k5·N·a) where J = ∂sat/∂S (I inside, the tangential
/// projection scaled by v_m/‖S‖ when saturated). Putting it into a = k_v·(v_c − v̂) + v̇_c gives
/// (I + k5·N·J)·a = k_v·(v_c − v̂) − J·Ṡ₀, solved here (the matrix is symmetric positive definite).
fn implicit_a_c(s: &Vector2<f64>, v_m: f64, own: f64, tracking: Vector2<f64>, s0_dot: Vector2<f64>) -> Vector2<f64> {
    let norm = s.norm();
    let j = if norm <= v_m || norm == 0.0 || !norm.is_finite() {
        Matrix2::identity()
    } else {
        let e = s / norm;
        (Matrix2::identity() - e * e.transpose()) * (v_m / norm)
    };
    let lhs = Matrix2::identity() + j * own;
    let rhs = tracking - j * s0_dot;
    lhs.lu().solve(&rhs).unwrap_or(tracking)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{paper_sim, rel, straight_frame};
    use swarm_runtime::model::scenario::{ControllerKind, Scenario, Terms};

    fn v2(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn first_tick_has_no_feedforward_and_the_second_has_the_difference() {
        let p = paper_sim();
        let t = 0.02;
        let mut c = VectorField::new(p, t);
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
        let p = ControllerParams { feedforward: FeedForward::Off, ..paper_sim() };
        let mut c = VectorField::new(p, 0.02);
        let v_hat = v2(-0.3, 0.0);
        c.step(&straight_frame(v2(0.0, 0.0), 1.0), v_hat, &[], true);
        let o = c.step(&straight_frame(v2(0.0, -0.75), 1.0), v_hat, &[], true);
        assert_eq!(o.v_c_dot, Vector2::zeros());
        assert_eq!(o.a_c, (o.v_c - v_hat) * p.k_v);
    }

    #[test]
    fn filtered_feedforward_is_the_low_passed_difference() {
        let tau = 0.1;
        let p = ControllerParams { feedforward: FeedForward::Filtered, feedforward_tau_s: tau, ..paper_sim() };
        let t = 0.02;
        let mut c = VectorField::new(p, t);
        let v_hat = v2(0.2, 0.1);
        let o1 = c.step(&straight_frame(v2(0.0, 0.0), 1.0), v_hat, &[], true);
        assert_eq!(o1.v_c_dot, Vector2::zeros());
        let o2 = c.step(&straight_frame(v2(0.1, 0.78), 1.0), v_hat, &[], true);
        let y2 = (o2.v_c - o1.v_c) / (tau + t);
        assert_eq!(o2.v_c_dot, y2);
        assert_eq!(o2.a_c, (o2.v_c - v_hat) * p.k_v + y2);
        // a constant command from here on: y decays by τ/(τ+T) per tick
        let o3 = c.step(&straight_frame(v2(0.1, 0.78), 1.0), v_hat, &[], true);
        assert_eq!(o3.v_c, o2.v_c);
        assert_eq!(o3.v_c_dot, y2 * tau / (tau + t));
    }

    /// docs/MODEL.md §4.6: with only u5 acting, unsaturated, N neighbours at rest, the filtered
    /// feed-forward's loop (robot velocity v, filter state y; v[k+1] = v[k] + T·a_c) is stable
    /// exactly while k5·N < (2τ+T)(2 − k_v·T)/(T·(2 + k_v·(2τ+T))) — 14.49 at the defaults
    /// (τ = 0.2 s, k_v = 2, T = 20 ms), not the 1/0.09 ≈ 11 of the loop through u5 alone.
    #[test]
    fn the_filtered_loop_through_u5_is_stable_up_to_the_bound_with_k_v() {
        let base = Scenario::paper_sim().controller;
        let terms = Terms { u1: false, u2: false, u3: false, u4: false, u5: true };
        let p = ControllerParams { kind: ControllerKind::Robust, terms, v_m: 1e9, ..base };
        assert_eq!(p.feedforward, FeedForward::Filtered);
        let (t, tau, k_v) = (0.02, p.feedforward_tau_s, p.k_v);
        let bound = (2.0 * tau + t) * (2.0 - k_v * t) / (t * (2.0 + k_v * (2.0 * tau + t))) / p.k5;
        assert!((bound - 14.49).abs() < 0.01, "{bound}");
        let growth = |n: usize| {
            let mut c = VectorField::new(p, t);
            let frame = straight_frame(v2(0.0, 0.0), 1.0);
            let v0 = v2(0.01, 0.0);
            let mut v = v0;
            for _ in 0..600 {
                // neighbours at rest within r_d: each relative velocity is the robot's own
                let nbs: Vec<_> = (0..n).map(|j| rel(v2(0.1 + 0.01 * j as f64, 0.0), v)).collect();
                v += c.step(&frame, v, &nbs, true).a_c * t;
            }
            v.norm() / v0.norm()
        };
        for n in [1, 6, 10, 14] {
            assert!(growth(n) < 1e-3, "N = {n} below the bound {bound:.2}: |v| grew by {}", growth(n));
        }
        for n in [15, 20] {
            assert!(growth(n) > 1e3, "N = {n} above the bound {bound:.2}: |v| grew only by {}", growth(n));
        }
    }

    #[test]
    fn implicit_feedforward_solves_the_loop_through_u5() {
        // one neighbour moving with relative velocity ṽ: u5 = k5·ṽ, N = 1, unsaturated
        let p = ControllerParams { feedforward: FeedForward::Implicit, v_m: 1e6, ..paper_sim() };
        let t = 0.02;
        let mut c = VectorField::new(p, t);
        let frame = straight_frame(v2(0.0, 0.0), 1.0);
        let (v1, v2_) = (v2(0.1, 0.0), v2(0.3, 0.0));
        let o1 = c.step(&frame, v1, &[rel(v2(1.5, 0.0), v1)], true);
        let o2 = c.step(&frame, v2_, &[rel(v2(1.5, 0.0), v2_)], true);
        assert_eq!(o1.terms.u5_count, 1);
        // S₀ = S − k5·v̂ did not change (ṽ moved with v̂), so (1 + k5)·a = k_v·(v_c − v̂)
        let want = (o2.v_c - v2_) * p.k_v / (1.0 + p.k5);
        assert!((o2.a_c - want).norm() < 1e-12, "{:?} vs {want:?}", o2.a_c);
    }

    #[test]
    fn inactive_robot_runs_only_u1() {
        let p = paper_sim();
        let mut c = VectorField::new(p, 0.02);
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
            let mut c = VectorField::new(p, 0.02);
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
