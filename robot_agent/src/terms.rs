//! The velocity field (docs/MODEL.md §4.4): the five terms u1..u5 and the velocity command
//! v_c = −sat(u1 + u2 + u3 + u4 + u5, v_m) (the paper's eqs. VelNoVA / vmdf).
//!
//! Sign convention (docs/MODEL.md §4.4): every u is a gradient-like term and the command is its *negative*
//! saturated sum, so −u1 drives forward along t_c, −u2 pushes robots apart, −u3 pushes inward,
//! −u4 pulls robots together, −u5 reduces relative velocities.
//!
//! # Singular regions
//! The barriers are singular where their argument is 0 and meaningless below it (docs/MODEL.md §4):
//! d_t ≤ 0 (the estimate p̂ on or outside the wall), ‖p̃‖ → 0 (coincident robots). The barrier
//! *gradients* are therefore evaluated at a floored argument, max(d_t, [`d_t_floor`]) and
//! max(‖p̃‖, [`dist_floor`]). With the paper's ε = 1e-6 the floored gradient is about as large as
//! the gradient just before contact (≈ k/(ε·x²) at the floor vs. ≈ k/(2ε²r²) at contact), i.e. it
//! is the strongest push the field ever produces, constant over the whole undefined region, and
//! continuous where the floor takes over. Directions stay those of the unfloored field
//! ((p̂ − m)/‖p̂ − m‖ outward for u3, p̃/‖p̃‖ for u2), so −u3 points inward and −u2 apart.
//!
//! Two directions cannot be defined and are handled deterministically:
//! - p̂ exactly on the axis (p̂ − m = 0): u3 = 0 (it is the point farthest from both walls);
//! - p̃_ij exactly 0: the direction of ṽ_ij is used instead (the direction p̃_ij takes next; it is
//!   antisymmetric, so the two robots are pushed apart); if ṽ_ij is 0 too, j contributes nothing
//!   to u2/u4 (any fixed direction would move both robots the same way).
//!
//! Neighbours are those of the paper's set N_m,i (‖p̃_ij‖ ≤ r_d), summed in the given order;
//! a record whose p̃ is not finite is skipped, and its ṽ too if that is not finite. For finite
//! inputs every term is finite (ε_m, ε_t > 0 assumed; u5 = k5·Σṽ overflows only if that sum
//! exceeds ~1e308), and v_c is finite with ‖v_c‖ ≤ v_m.

use nalgebra::Vector2;
use swarm_runtime::model::scenario::ControllerParams;
use swarm_runtime::model::tube::Projection;
use swarm_runtime::wire::msg::NeighborRel;

use crate::potential::{dv_a_ij, Barrier};
use crate::smooth::{norm, sat, unit};

/// Floor of d_t for the tube-barrier gradient, as a fraction of r_s (dimensionless).
pub const D_T_FLOOR_REL: f64 = 1e-3;
/// Floor of ‖p̃_ij‖ for the robot-barrier gradient, as a fraction of 2r_s (dimensionless).
pub const DIST_FLOOR_REL: f64 = 1e-3;

/// d_t floor (m): ∂V_t/∂d_t is evaluated at max(d_t, D_T_FLOOR_REL·r_s).
#[inline]
pub fn d_t_floor(p: &ControllerParams) -> f64 {
    D_T_FLOOR_REL * p.r_s
}

/// ‖p̃‖ floor (m): ∂V_m/∂‖p̃‖ is evaluated at max(‖p̃‖, DIST_FLOOR_REL·2r_s).
#[inline]
pub fn dist_floor(p: &ControllerParams) -> f64 {
    DIST_FLOOR_REL * 2.0 * p.r_s
}

/// The five terms of robot i's velocity field (all m/s, world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TermValues {
    /// u1, line approaching term: −v_m·t_c(p̂_i).
    pub u1: Vector2<f64>,
    /// u2, robot avoidance term: Σ_j (∂V_m,ij/∂‖p̃_ij‖)·p̃_ij/‖p̃_ij‖.
    pub u2: Vector2<f64>,
    /// u3, tube keeping term: −(∂V_t,i/∂d_t,i)·(p̂_i − m)/‖p̂_i − m‖.
    pub u3: Vector2<f64>,
    /// u4, robot cohesion term: Σ_j (∂V_a,ij/∂‖p̃_ij‖)·p̃_ij/‖p̃_ij‖.
    pub u4: Vector2<f64>,
    /// u5, velocity alignment term: k5·Σ_j ṽ_ij.
    pub u5: Vector2<f64>,
    /// N_i, how many ṽ_ij u5 summed: u5 depends on the robot's own velocity as k5·N_i·v_i.
    pub u5_count: u32,
}

impl Default for TermValues {
    fn default() -> Self {
        let z = Vector2::zeros();
        Self { u1: z, u2: z, u3: z, u4: z, u5: z, u5_count: 0 }
    }
}

impl TermValues {
    /// u1 + u2 + u3 + u4 + u5, summed in this order (m/s).
    #[inline]
    pub fn sum(&self) -> Vector2<f64> {
        self.u1 + self.u2 + self.u3 + self.u4 + self.u5
    }
}

/// u3 for the frame of p̂ (see the module doc for the floor and the on-axis case).
#[inline]
fn tube_term(params: &ControllerParams, frame: &Projection) -> Vector2<f64> {
    let b = Barrier::tube(params);
    if frame.d_t >= b.d2 || frame.d_t.is_nan() {
        return Vector2::zeros(); // wall beyond the avoidance band: ∂V_t/∂d_t = 0
    }
    match unit(&frame.offset) {
        Some((outward, _)) => outward * -b.deriv(frame.d_t.max(d_t_floor(params))),
        None => Vector2::zeros(),
    }
}

/// Robot i's terms. `frame` is the tube projection of its own estimate p̂_i, `neighbors` its
/// relative-sensor records (p̃_ij, ṽ_ij), `active` false once it has passed the finishing line
/// (then u2..u5 = 0). Only the terms in `params.effective_terms()` are non-zero.
pub fn terms(params: &ControllerParams, frame: &Projection, neighbors: &[NeighborRel], active: bool) -> TermValues {
    let on = params.effective_terms();
    let mut t = TermValues::default();
    if on.u1 {
        t.u1 = frame.t_c * -params.v_m;
    }
    if !active {
        return t;
    }
    if on.u3 {
        t.u3 = tube_term(params, frame);
    }
    if on.u2 || on.u4 || on.u5 {
        let robot = Barrier::robot(params);
        let floor = dist_floor(params);
        let mut sum_v = Vector2::zeros();
        for nb in neighbors {
            let p = Vector2::new(nb.p[0], nb.p[1]);
            let v = Vector2::new(nb.v[0], nb.v[1]);
            let dist = norm(&p);
            if dist > params.r_d || dist.is_nan() {
                continue; // not in N_m,i, or not finite (an infinite p̃ has dist = ∞)
            }
            let dir = if dist > 0.0 { Some(p / dist) } else { unit(&v).map(|(e, _)| e) };
            if let Some(e) = dir {
                if on.u2 && dist < robot.d2 {
                    t.u2 += e * robot.deriv(dist.max(floor));
                }
                if on.u4 && dist > params.r_c {
                    t.u4 += e * dv_a_ij(params, dist);
                }
            }
            if on.u5 && v.x.is_finite() && v.y.is_finite() {
                sum_v += v;
                t.u5_count += 1;
            }
        }
        if on.u5 {
            t.u5 = sum_v * params.k5;
        }
    }
    t
}

/// Velocity command v_c = −sat(u1 + u2 + u3 + u4 + u5, v_m) (m/s).
#[inline]
pub fn velocity_command(params: &ControllerParams, t: &TermValues) -> Vector2<f64> {
    -sat(t.sum(), params.v_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::potential::{dv_t_i, v_a_ij, v_m_ij, v_t_i};
    use crate::test_support::{paper_sim, rel, robotarium, rotated_frame, sources_sanity, straight_frame};
    use swarm_runtime::model::scenario::{ControllerKind, Terms};

    fn v2(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    fn only(mut p: ControllerParams, which: &str) -> ControllerParams {
        p.terms =
            Terms { u1: which == "u1", u2: which == "u2", u3: which == "u3", u4: which == "u4", u5: which == "u5" };
        p
    }

    fn axis_frame() -> Projection {
        straight_frame(v2(3.0, 0.0), 1.0)
    }

    fn assert_finite(t: &TermValues, what: &str) {
        for (name, u) in [("u1", t.u1), ("u2", t.u2), ("u3", t.u3), ("u4", t.u4), ("u5", t.u5)] {
            assert!(u.x.is_finite() && u.y.is_finite(), "{what}: {name} = {u:?}");
        }
    }

    /// Central-difference gradient of f at x.
    fn fd_grad(f: impl Fn(Vector2<f64>) -> f64, x: Vector2<f64>, h: f64) -> Vector2<f64> {
        let ex = v2(h, 0.0);
        let ey = v2(0.0, h);
        v2((f(x + ex) - f(x - ex)) / (2.0 * h), (f(x + ey) - f(x - ey)) / (2.0 * h))
    }

    fn close(a: Vector2<f64>, b: Vector2<f64>, rel_tol: f64) -> bool {
        (a - b).norm() <= rel_tol * a.norm().max(b.norm()).max(1e-9)
    }

    #[test]
    fn alone_on_the_axis_moves_forward_at_v_m() {
        for p in [paper_sim(), robotarium(), sources_sanity()] {
            let t = terms(&p, &axis_frame(), &[], true);
            let v_c = velocity_command(&p, &t);
            assert_eq!(v_c, v2(p.v_m, 0.0));
            assert_eq!(t.u2 + t.u3 + t.u4 + t.u5, Vector2::zeros());
        }
        // a rotated tube: forward, magnitude v_m
        let p = paper_sim();
        let tc = v2(0.6, 0.8);
        let frame = rotated_frame(tc * 5.0, tc, 1.0);
        let v_c = velocity_command(&p, &terms(&p, &frame, &[], true));
        assert!((v_c - tc * p.v_m).norm() < 1e-15, "{v_c:?}");
    }

    #[test]
    fn u2_is_the_gradient_of_the_robot_barriers() {
        let p = only(paper_sim(), "u2");
        let p_i = v2(0.3, -0.1);
        // in the band (2r_s·x2, r_s + r_a) = (0.4, 0.5) and beyond
        let sets: [&[Vector2<f64>]; 3] = [
            &[v2(0.45, 0.0), v2(-0.3, 0.31), v2(0.0, -0.42), v2(0.7, 0.0)],
            &[v2(0.41, 0.05), v2(-0.2, -0.44)],
            // past contact (linear branch of s), plus the band
            &[v2(0.25, 0.1), v2(0.0, 0.46)],
        ];
        for offsets in sets {
            let p_js: Vec<Vector2<f64>> = offsets.iter().map(|o| p_i - o).collect();
            let nbs: Vec<_> = p_js.iter().map(|pj| rel(p_i - pj, Vector2::zeros())).collect();
            let t = terms(&p, &axis_frame(), &nbs, true);
            let total = |x: Vector2<f64>| p_js.iter().map(|pj| v_m_ij(&p, (x - pj).norm())).sum::<f64>();
            let g = fd_grad(total, p_i, 1e-8);
            assert!(close(t.u2, g, 1e-6), "u2 {:?} vs fd {:?}", t.u2, g);
            assert!(t.u2.norm() > 0.0);
        }
    }

    #[test]
    fn u4_is_the_gradient_of_the_cohesion_potentials() {
        let p = only(paper_sim(), "u4");
        let p_i = v2(-1.0, 0.4);
        let offsets = [v2(1.2, 0.0), v2(-0.9, 0.9), v2(0.3, -1.6), v2(0.5, 0.2), v2(2.5, 0.0)];
        let p_js: Vec<Vector2<f64>> = offsets.iter().map(|o| p_i - o).collect();
        let nbs: Vec<_> = p_js.iter().map(|pj| rel(p_i - pj, Vector2::zeros())).collect();
        let t = terms(&p, &axis_frame(), &nbs, true);
        let total = |x: Vector2<f64>| p_js.iter().map(|pj| v_a_ij(&p, (x - pj).norm())).sum::<f64>();
        let g = fd_grad(total, p_i, 1e-6);
        assert!(close(t.u4, g, 1e-7), "u4 {:?} vs fd {:?}", t.u4, g);
        assert!(t.u4.norm() > 0.0);
    }

    #[test]
    fn u3_is_the_projected_gradient_of_the_tube_barrier() {
        // straight tubes, d_t = r_t − |lateral offset|; offsets in the band and past contact
        let p = only(paper_sim(), "u3");
        let r_t = 1.0;
        for tc in [v2(1.0, 0.0), v2(0.6, 0.8), v2(-0.28, 0.96)] {
            let nrm = v2(-tc.y, tc.x);
            for lat in [0.71, 0.75, 0.79, -0.72, -0.78, 0.85, -0.9, 0.99] {
                let pt = tc * 2.0 + nrm * lat;
                let frame = rotated_frame(pt, tc, r_t);
                let t = terms(&p, &frame, &[], true);
                let vt = |x: Vector2<f64>| v_t_i(&p, r_t - x.dot(&nrm).abs());
                let g = fd_grad(vt, pt, 1e-9);
                let g_perp = g - tc * tc.dot(&g);
                assert!(close(t.u3, g_perp, 1e-5), "lat {lat}: u3 {:?} vs fd {:?}", t.u3, g_perp);
                assert!(t.u3.dot(&tc).abs() <= 1e-12 * t.u3.norm());
                assert!(t.u3.norm() > 0.0);
            }
        }
    }

    #[test]
    fn minus_u3_points_inward_near_the_wall() {
        let p = only(paper_sim(), "u3");
        for y in [0.75, 0.8, 0.9, 0.999, -0.75, -0.95] {
            let frame = straight_frame(v2(1.0, y), 1.0);
            let push = -terms(&p, &frame, &[], true).u3;
            let inward = frame.m - v2(1.0, y);
            assert!(push.dot(&inward) > 0.0, "y={y}: {push:?}");
            assert!(push.perp(&inward).abs() <= 1e-12 * push.norm());
            assert_eq!(push.x, 0.0);
        }
        // out of the avoidance band: nothing
        let frame = straight_frame(v2(1.0, 0.69), 1.0);
        assert_eq!(terms(&p, &frame, &[], true).u3, Vector2::zeros());
    }

    #[test]
    fn estimate_outside_the_tube_still_gets_a_finite_inward_push() {
        let p = only(paper_sim(), "u3");
        let at_floor = -dv_t_i(&p, d_t_floor(&p));
        assert!(at_floor > 1e6 && at_floor.is_finite());
        for y in [1.0, 1.0 + 1e-12, 1.01, 1.5, 3.0, 11.0, -1.0, -2.0, 1e9] {
            let frame = straight_frame(v2(-4.0, y), 1.0);
            assert!(frame.d_t <= 0.0);
            let t = terms(&p, &frame, &[], true);
            assert_finite(&t, "outside");
            let push = -t.u3;
            assert!(push.y * y.signum() < 0.0, "y={y}: {push:?}");
            assert_eq!(push.norm(), at_floor, "y={y}");
        }
        // the whole robust field: the command points inward at full speed
        let p = paper_sim();
        let frame = straight_frame(v2(0.0, 1.3), 1.0);
        let v_c = velocity_command(&p, &terms(&p, &frame, &[], true));
        assert!(v_c.y < -0.999 * p.v_m && (v_c.norm() - p.v_m).abs() < 1e-12, "{v_c:?}");
        // continuity where the floor takes over
        let f = d_t_floor(&p);
        let a = terms(&p, &straight_frame(v2(0.0, 1.0 - f * (1.0 + 1e-12)), 1.0), &[], true).u3;
        let b = terms(&p, &straight_frame(v2(0.0, 1.0 - f * (1.0 - 1e-12)), 1.0), &[], true).u3;
        assert!(close(a, b, 1e-9), "{a:?} {b:?}");
    }

    #[test]
    fn floored_gradient_is_the_strongest_push() {
        // the module doc's claim: with ε = 1e-6 the push at the floor is at least the peak push
        // just before contact, so the undefined region never pushes less than the defined one
        for p in [paper_sim(), robotarium(), sources_sanity()] {
            for (b, floor) in [(Barrier::robot(&p), dist_floor(&p)), (Barrier::tube(&p), d_t_floor(&p))] {
                let at_floor = b.deriv(floor).abs();
                let (x1, _) = crate::smooth::s_knots(p.eps_s);
                // peak over contact and the band (below contact |∂V| = k/(ε·x²) falls from the
                // floor value monotonically): dense over the fillet and beyond it, coarse after
                let mut peak: f64 = 0.0;
                for j in 0..=20000 {
                    let x = b.r * (x1 + j as f64 * p.eps_s / 1000.0);
                    peak = peak.max(b.deriv(x).abs());
                    let x = b.r * x1 + (b.d2 - b.r * x1) * j as f64 / 20000.0;
                    peak = peak.max(b.deriv(x).abs());
                }
                assert!(at_floor >= peak, "{b:?}: floor {at_floor:e} < peak {peak:e}");
                assert!(at_floor < 4.0 * peak, "{b:?}: floor {at_floor:e} ≫ peak {peak:e}");
            }
        }
    }

    #[test]
    fn minus_u2_pushes_apart_even_when_overlapping() {
        let p = only(paper_sim(), "u2");
        for pt in [v2(0.45, 0.0), v2(0.3, 0.2), v2(0.05, -0.02), v2(-1e-6, 1e-7), v2(1e-300, 0.0), v2(5e-324, 0.0)] {
            let t = terms(&p, &axis_frame(), &[rel(pt, v2(0.3, -0.1))], true);
            assert_finite(&t, "u2");
            let push = -t.u2;
            assert!(push.dot(&pt) > 0.0, "p̃={pt:?}: {push:?}");
            assert!(push.perp(&pt).abs() <= 1e-9 * push.norm() * pt.norm());
        }
        // beyond r_s + r_a: nothing
        let t = terms(&p, &axis_frame(), &[rel(v2(0.5, 0.0), Vector2::zeros())], true);
        assert_eq!(t.u2, Vector2::zeros());
    }

    #[test]
    fn coincident_robots_separate_along_the_relative_velocity() {
        let p = only(paper_sim(), "u2");
        let vij = v2(0.2, -0.5);
        let ti = terms(&p, &axis_frame(), &[rel(Vector2::zeros(), vij)], true);
        let tj = terms(&p, &axis_frame(), &[rel(Vector2::zeros(), -vij)], true);
        assert_finite(&ti, "coincident");
        assert!((-ti.u2).dot(&vij) > 0.0 && (-ti.u2).perp(&vij).abs() < 1e-9 * ti.u2.norm());
        assert_eq!(ti.u2, -tj.u2, "antisymmetric, so i and j move apart");
        // no information at all: skipped
        let t0 = terms(&p, &axis_frame(), &[rel(Vector2::zeros(), Vector2::zeros())], true);
        assert_eq!(t0.u2, Vector2::zeros());
    }

    #[test]
    fn minus_u4_pulls_together_in_the_cohesion_band() {
        let p = only(paper_sim(), "u4");
        for pt in [v2(1.01, 0.0), v2(1.5, 0.0), v2(-1.0, 1.0), v2(0.0, -1.99)] {
            let pull = -terms(&p, &axis_frame(), &[rel(pt, Vector2::zeros())], true).u4;
            assert!(pull.dot(&pt) < 0.0, "p̃={pt:?}: {pull:?}");
        }
        for pt in [v2(0.5, 0.0), v2(1.0, 0.0), v2(2.0, 0.0), v2(0.0, 0.0)] {
            assert_eq!(terms(&p, &axis_frame(), &[rel(pt, v2(1.0, 1.0))], true).u4, Vector2::zeros());
        }
    }

    #[test]
    fn minus_u5_reduces_relative_velocity() {
        let p = only(paper_sim(), "u5");
        let nbs = [rel(v2(1.0, 0.0), v2(0.4, 0.0)), rel(v2(0.0, 1.5), v2(0.2, -0.3))];
        let t = terms(&p, &axis_frame(), &nbs, true);
        let sum = v2(0.4, 0.0) + v2(0.2, -0.3);
        assert_eq!(t.u5, sum * p.k5);
        assert!((-t.u5).dot(&sum) < 0.0);
        // neighbours outside r_d are not in N_m,i
        let far = [rel(v2(2.5, 0.0), v2(1.0, 0.0))];
        assert_eq!(terms(&p, &axis_frame(), &far, true).u5, Vector2::zeros());
    }

    #[test]
    fn only_effective_terms_run() {
        let base = paper_sim();
        let frame = straight_frame(v2(0.0, 0.75), 1.0);
        let nbs = [rel(v2(0.45, 0.0), v2(0.1, 0.2)), rel(v2(-1.3, 0.2), v2(-0.3, 0.0))];
        let all = terms(&base, &frame, &nbs, true);
        for u in [all.u1, all.u2, all.u3, all.u4, all.u5] {
            assert_ne!(u, Vector2::zeros());
        }
        let orig = ControllerParams { kind: ControllerKind::Original, ..base };
        let t = terms(&orig, &frame, &nbs, true);
        assert_eq!((t.u1, t.u2, t.u3), (all.u1, all.u2, all.u3));
        assert_eq!((t.u4, t.u5), (Vector2::zeros(), Vector2::zeros()));
        for which in ["u1", "u2", "u3", "u4", "u5"] {
            let t = terms(&only(base, which), &frame, &nbs, true);
            let pick = |name: &str, got: Vector2<f64>, want: Vector2<f64>| {
                if name == which {
                    assert_eq!(got, want, "{which} on");
                } else {
                    assert_eq!(got, Vector2::zeros(), "{name} must be off when only {which} runs");
                }
            };
            pick("u1", t.u1, all.u1);
            pick("u2", t.u2, all.u2);
            pick("u3", t.u3, all.u3);
            pick("u4", t.u4, all.u4);
            pick("u5", t.u5, all.u5);
        }
        // passed the finishing line: only u1
        let t = terms(&base, &frame, &nbs, false);
        assert_eq!(t.u1, all.u1);
        assert_eq!(t.u2 + t.u3 + t.u4 + t.u5, Vector2::zeros());
    }

    #[test]
    fn never_nan_or_infinite() {
        for p in [paper_sim(), robotarium(), sources_sanity()] {
            let check = |frame: &Projection, nbs: &[NeighborRel], what: &str| {
                for active in [true, false] {
                    let t = terms(&p, frame, nbs, active);
                    assert_finite(&t, what);
                    let v_c = velocity_command(&p, &t);
                    assert!(
                        v_c.x.is_finite() && v_c.y.is_finite() && v_c.norm() <= p.v_m * (1.0 + 1e-15),
                        "{what}: {v_c:?}"
                    );
                }
            };
            // d_t from −10 to +10 on both sides of the axis
            for k in 0..=4000 {
                let d_t = -10.0 + 20.0 * k as f64 / 4000.0;
                for side in [1.0, -1.0] {
                    let frame = straight_frame(v2(0.5, side * (1.0 - d_t)), 1.0);
                    check(&frame, &[], "d_t sweep");
                }
                // zero offset with any d_t (degenerate frames)
                let mut frame = axis_frame();
                frame.d_t = d_t;
                check(&frame, &[], "zero offset");
                frame.offset = v2(5e-324, -5e-324);
                check(&frame, &[], "subnormal offset");
            }
            // p̃ from 0 to large, in several directions, with and without relative velocity
            let mut x = 0.0;
            while x < 1e6 {
                for dir in [v2(1.0, 0.0), v2(-0.6, 0.8), v2(0.0, -1.0)] {
                    for v in [Vector2::zeros(), v2(0.3, 0.4)] {
                        check(&axis_frame(), &[rel(dir * x, v)], "p̃ sweep");
                    }
                }
                x = if x == 0.0 { 1e-320 } else { x * 1.37 };
            }
            // 32 neighbours stacked on top of i, and 32 stacked on top of each other next to i
            let stacked = [rel(Vector2::zeros(), Vector2::zeros()); 32];
            check(&axis_frame(), &stacked, "32 coincident");
            let stacked_v = [rel(Vector2::zeros(), v2(0.1, 0.0)); 32];
            check(&axis_frame(), &stacked_v, "32 coincident, moving");
            let stacked_next = [rel(v2(1e-9, 0.0), v2(0.1, 0.0)); 32];
            check(&straight_frame(v2(0.0, 1.2), 1.0), &stacked_next, "32 stacked next to i, outside");
            // huge values
            let huge = 1e150;
            let frame = straight_frame(v2(huge, -huge), 1.0);
            check(&frame, &[rel(v2(huge, huge), v2(huge, -huge)); 32], "huge");
            let mut frame = axis_frame();
            frame.d_t = -1e300;
            frame.offset = v2(1e300, 1e300);
            check(&frame, &[rel(v2(1e300, 0.0), v2(1e300, 0.0)), rel(v2(1e-300, 0.0), v2(1e300, 0.0))], "1e300");
            // garbage neighbour records are skipped
            let bad = [
                rel(v2(f64::NAN, 0.0), v2(1.0, 0.0)),
                rel(v2(0.3, f64::INFINITY), v2(0.0, 0.0)),
                rel(v2(0.3, 0.0), v2(f64::NAN, 1.0)),
            ];
            check(&axis_frame(), &bad, "non-finite neighbours");
        }
    }

    #[test]
    fn deterministic_bit_for_bit() {
        let p = paper_sim();
        let frame = straight_frame(v2(0.3, -0.77), 1.0);
        let nbs: Vec<_> = (0..32)
            .map(|k| {
                let a = k as f64 * 0.7;
                rel(v2(a.cos(), a.sin()) * (0.3 + 0.05 * k as f64), v2(a.sin(), 0.1 * a))
            })
            .collect();
        let a = terms(&p, &frame, &nbs, true);
        let b = terms(&p, &frame, &nbs, true);
        let bits = |t: &TermValues| {
            [t.u1, t.u2, t.u3, t.u4, t.u5].iter().flat_map(|u| [u.x.to_bits(), u.y.to_bits()]).collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b));
    }
}
