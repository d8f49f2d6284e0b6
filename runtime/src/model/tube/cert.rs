//! Certified skips of the per-step projection (issue 11): the finishing-line test of the world
//! and the d_t metrics project every active robot's true position after every physics step, yet
//! most steps a robot is well inside the tube and far from the finishing line, so the step's
//! answer is known without the projection. [`CertifiedSkips`] keeps, per robot, the foot q of its
//! last exact projection and answers from q alone when a certificate proves what the exact
//! projection would say; otherwise it projects (and so refreshes q). The answers are the exact
//! ones, every time, so no result changes.
//!
//! # Why the certificates are exact
//!
//! Let C be the extended curve (γ on [0, L], plus for an open tube the two straight extensions
//! along the end tangents), D(p) = dist(p, C), and m(p), s(p) the foot and arc length
//! [`CurveTube::project`] returns. Facts used (each error ≤ ε, see *Margins*):
//! - (F1) `project` is exact: ‖p − m(p)‖ ≤ D(p) + ε (the nearest point of C, see the module
//!   [`super`] and its tests).
//! - (F2) every foot q = m(p′) of an earlier projection lies on C (to ε): D(p) ≤ ‖p − q‖ + ε,
//!   however far the robot moved since (the bound only gets looser; a failing certificate
//!   projects and q is that of the new point).
//! - (F3) every half-width the tube gives is ≥ r_lo: the constant, or for a profile the least
//!   knot minus 8 ulp-widths of the largest (the smoothstep between two knots stays between
//!   them up to that rounding; outside the knots the profile is constant, so r_lo also holds on
//!   the extensions and at a closed tube's seam).
//!
//! **Clearance** (d_t > c): d_t(p) = r_t(s(p)) − ‖p − m(p)‖ ≥ r_lo − ‖p − q‖ − 2ε by F1–F3. So
//! if r_lo − ‖p − q‖ ≥ c + margin, then d_t(p) > c. With c = r_s the metrics' step has no
//! boundary violation and contributes `(d_t − r_s).min(0.0)` = +0.0 to d_t,all, whatever the
//! exact d_t: the counts, d_t,all, its integral and minimum are bit for bit those of the
//! projection.
//!
//! **Not passed** (open tube; `has_passed(p)` ⇔ s(p) ≥ L): let R = {γ(L) + t·T(L), t ≥ 0} be
//! the end ray and suppose ‖p − q‖ + margin < dist(p, R). s(p) ≥ L happens in two ways only:
//! - the foot is on the end extension, which `project` takes only when it is the nearest:
//!   then dist(p, R) ≤ ‖p − m(p)‖ + ε ≤ D(p) + 2ε ≤ ‖p − q‖ + 3ε;
//! - the foot is on the spline at a parameter whose arc length rounds to ≥ L: then it lies
//!   within ε of γ(L) ∈ R (the arc length is a 5-point Gauss–Legendre sum on a ≤ 1 cm interval,
//!   exact to ~1e-15 m), so again dist(p, R) ≤ ‖p − m(p)‖ + ε ≤ ‖p − q‖ + 3ε.
//!
//! Both contradict the premise when margin ≥ 3ε: the nearest point of C is then at least
//! margin − 3ε of arc before L, and s(p) < L. A foot on the start extension has s < 0. A closed
//! tube has no finishing line: `has_passed` is false without a projection.
//!
//! # Margins
//!
//! ε collects rounding and the projection's convergence: coordinates of magnitude X carry
//! ≈ 2.2e-16·X per operation and each quantity above takes a handful; the projection's Newton
//! iteration stops at a step ≤ 1e-9 in the chord parameter (error ≈ step² ≪ 1e-15 m) or a
//! bracket of 1e-13·(1 + |u|), and at a minimum the distance is flat (second order in the foot's
//! error). So ε ≤ 1e-12 m + 1e-14·X. The margin is [`MARGIN_ABS`] + [`MARGIN_REL`]·X, X =
//! |p|₁ + |q|₁: a million times that budget, and still so small that it changes which steps
//! certify only for robots within a micrometre of a threshold, which take the projection anyway.
//!
//! # Cost
//!
//! A certificate is one distance (and for the finishing line the distance to the end ray): a few
//! ns where a projection takes ~0.2 µs. A robot of an open tube that moves a distance d since its
//! last projection loses the not-passed certificate only when d ≳ half its distance to the ray,
//! so it projects ~log₂(L / step) times on its way plus the last steps before the line; the
//! clearance certificate holds until the robot has moved r_lo − r_s − (its offset) from q.

use nalgebra::Vector2;

use super::{CurveTube, Projection};

/// Absolute part of the certificates' margin (m), see the module doc.
pub const MARGIN_ABS: f64 = 1e-6;
/// Relative part of the certificates' margin, per m of |p|₁ + |q|₁.
pub const MARGIN_REL: f64 = 1e-9;

impl CurveTube {
    /// The margin of a certificate for the point p and the earlier foot q (m).
    #[inline]
    fn cert_margin(p: &Vector2<f64>, q: &Vector2<f64>) -> f64 {
        MARGIN_ABS + MARGIN_REL * (p.x.abs() + p.y.abs() + q.x.abs() + q.y.abs())
    }

    /// Certifies, from any curve point q (an earlier foot), that d_t(p) > `clearance`; false
    /// when it cannot (never for a non-finite p).
    #[inline]
    pub(super) fn certifies_clearance(&self, q: &Vector2<f64>, p: &Vector2<f64>, clearance: f64) -> bool {
        let d = (p - q).norm();
        self.r_lo - d >= clearance + Self::cert_margin(p, q)
    }

    /// Certifies, from any curve point q (an earlier foot), that `has_passed(p)` is false.
    #[inline]
    pub(super) fn certifies_not_passed(&self, q: &Vector2<f64>, p: &Vector2<f64>) -> bool {
        if self.closed {
            return true;
        }
        let last = self.tab_x.len() - 1;
        let (pl, tl) = (Vector2::new(self.tab_x[last], self.tab_y[last]), self.tab_t[last]);
        let r = p - pl;
        let along = r.dot(&tl);
        let to_ray = if along > 0.0 { (r.x * tl.y - r.y * tl.x).abs() } else { r.norm() };
        (p - q).norm() + Self::cert_margin(p, q) < to_ray
    }
}

/// Per robot, the foot of its last exact projection and the certificates that skip the next
/// one (see the module doc for the proof and the margins). Every answer is the one the exact
/// projection gives. The feet belong to one tube: handed another one (another identity), it
/// forgets them.
#[derive(Debug, Clone)]
pub struct CertifiedSkips {
    /// Identity of the tube the feet are on (0: none yet).
    tube: u64,
    /// Foot m of robot i's last exact projection; NaN before the first (no certificate then).
    feet: Vec<Vector2<f64>>,
    /// Projections made.
    projections: u64,
}

impl CertifiedSkips {
    /// For `robots` robots, none projected yet.
    pub fn new(robots: usize) -> Self {
        Self { tube: 0, feet: vec![Vector2::new(f64::NAN, f64::NAN); robots], projections: 0 }
    }

    /// Robot i's foot on `tube` (NaN when none), forgetting every foot on another tube.
    #[inline]
    fn foot(&mut self, tube: &CurveTube, i: usize) -> Vector2<f64> {
        if self.tube != tube.id {
            self.tube = tube.id;
            self.feet.fill(Vector2::new(f64::NAN, f64::NAN));
        }
        self.feet[i]
    }

    /// The exact projection of robot i at p ([`CurveTube::project`]); keeps its foot.
    #[inline]
    pub fn project(&mut self, tube: &CurveTube, i: usize, p: &Vector2<f64>) -> Projection {
        self.foot(tube, i);
        let pr = tube.project(p);
        self.feet[i] = pr.m;
        self.projections += 1;
        pr
    }

    /// How many projections were made (the certificates skipped the other calls).
    pub fn projections(&self) -> u64 {
        self.projections
    }

    /// [`CurveTube::has_passed`] for robot i at p, the same answer, without a projection when
    /// certified not passed.
    #[inline]
    pub fn has_passed(&mut self, tube: &CurveTube, i: usize, p: &Vector2<f64>) -> bool {
        if tube.closed || tube.certifies_not_passed(&self.foot(tube, i), p) {
            return false;
        }
        self.project(tube, i, p).s >= tube.length
    }

    /// None when d_t(p) > `clearance` is certified (no projection made), else the exact
    /// projection of robot i at p.
    #[inline]
    pub fn unless_clear(&mut self, tube: &CurveTube, i: usize, p: &Vector2<f64>, clearance: f64) -> Option<Projection> {
        if tube.certifies_clearance(&self.foot(tube, i), p, clearance) {
            return None;
        }
        Some(self.project(tube, i, p))
    }
}

#[cfg(test)]
mod tests {
    use super::super::HalfWidth;
    use super::*;
    use std::f64::consts::PI;

    use super::super::tests::{v, Lcg};

    /// Open and closed tubes, wide and narrow, constant and variable half-width.
    fn tubes() -> Vec<(&'static str, CurveTube)> {
        let paper = [v(0.0, 0.0), v(5.0, 1.2), v(10.0, -0.8), v(15.0, 0.8), v(20.0, 0.0)];
        let ellipse: Vec<_> = (0..12)
            .map(|k| {
                let th = (k as f64 * 30.0f64).to_radians();
                v(1.25 * th.cos(), 0.7 * th.sin())
            })
            .collect();
        let sine: Vec<_> = (0..=40).map(|k| v(0.5 * k as f64, 1.5 * (0.4 * 0.5 * k as f64).sin())).collect();
        let circle: Vec<_> =
            (0..16).map(|k| v(3.0 * (PI * k as f64 / 8.0).cos(), 3.0 * (PI * k as f64 / 8.0).sin())).collect();
        let hook = [v(0.0, 0.0), v(4.0, 0.0), v(6.0, 2.0), v(5.0, 4.0), v(2.5, 3.0)];
        let narrow = HalfWidth::Profile(vec![(0.0, 1.0), (6.0, 0.25), (12.0, 0.9), (18.0, 0.3)]);
        let ring = HalfWidth::Profile(vec![(0.0, 0.4), (5.0, 1.2), (10.0, 0.15), (15.0, 0.8)]);
        vec![
            ("paper-sim", CurveTube::new(&paper, false, HalfWidth::Constant(1.0)).unwrap()),
            ("robotarium", CurveTube::new(&ellipse, true, HalfWidth::Constant(0.25)).unwrap()),
            ("sine, narrow", CurveTube::new(&sine, false, HalfWidth::Constant(0.3)).unwrap()),
            ("paper, variable", CurveTube::new(&paper, false, narrow).unwrap()),
            ("circle, variable", CurveTube::new(&circle, true, ring).unwrap()),
            ("hook", CurveTube::new(&hook, false, HalfWidth::Constant(0.6)).unwrap()),
        ]
    }

    /// Points all around a tube: along it at every offset (inside, at the wall, outside), near
    /// and beyond both ends of an open tube, and far away.
    fn probes(t: &CurveTube, rng: &mut Lcg, n: usize) -> Vec<Vector2<f64>> {
        let l = t.length();
        let r_max = match t.half_width_spec() {
            HalfWidth::Constant(r) => *r,
            HalfWidth::Profile(k) => k.iter().map(|k| k.1).fold(0.0, f64::max),
        };
        (0..n)
            .map(|k| {
                let s = match k % 4 {
                    0 | 1 => rng.range(0.0, l),
                    2 if !t.closed() => l + rng.range(-3.0 * r_max, 3.0 * r_max),
                    2 => rng.range(0.0, l),
                    _ if !t.closed() => rng.range(-3.0 * r_max, 3.0 * r_max),
                    _ => rng.range(0.0, l),
                };
                let off = match k % 5 {
                    0 => rng.range(-0.3, 0.3) * r_max,
                    1 | 2 => rng.range(-1.1, 1.1) * r_max,
                    3 => rng.range(-3.0, 3.0) * r_max,
                    _ => rng.range(-20.0, 20.0),
                };
                t.point(s) + t.normal(s) * off
            })
            .collect()
    }

    /// Never certifies what the exact projection contradicts, from feet near and far from p.
    #[test]
    fn certificates_never_contradict_the_projection() {
        let mut rng = Lcg(0x5eed_11ce);
        for (name, t) in tubes() {
            let points = probes(&t, &mut rng, 6000);
            let mut certified = (0usize, 0usize);
            for (k, p) in points.iter().enumerate() {
                let exact = t.project_uncached(p);
                let passed = t.has_passed(p);
                // feet: that of a point nearby (a robot's last step), of another probe, its own
                let near = p + v(rng.range(-0.2, 0.2), rng.range(-0.2, 0.2));
                let feet =
                    [t.project_uncached(&near).m, t.project_uncached(&points[(k * 7 + 3) % points.len()]).m, exact.m];
                for q in &feet {
                    for clearance in [0.0, 0.05, 0.2, exact.d_t - 2e-6, exact.d_t - 1e-3] {
                        if t.certifies_clearance(q, p, clearance) {
                            certified.0 += 1;
                            assert!(
                                exact.d_t > clearance,
                                "{name}: certified d_t > {clearance} at {p:?} from {q:?}, exact {}",
                                exact.d_t
                            );
                        }
                    }
                    if t.certifies_not_passed(q, p) {
                        certified.1 += 1;
                        assert!(!passed, "{name}: certified not passed at {p:?} from {q:?}, s = {}", exact.s);
                    }
                }
            }
            // the probes are mostly certifiable, so the assertions above did run
            assert!(certified.0 > 1000 && certified.1 > 1000, "{name}: only {certified:?} certified");
        }
    }

    /// Walks robots through each tube (open ones a little past the finishing line), from the
    /// centre line to beyond the wall, and compares every answer of the tracker with the exact
    /// one, step by step; the robot on the centre line projects rarely.
    #[test]
    fn tracker_answers_as_the_projection_along_trajectories() {
        let mut rng = Lcg(42);
        for (name, t) in tubes() {
            let r_s = 0.3 * t.r_lo;
            // amplitudes of the sideways wobble, × r_t: the centre line to beyond the wall
            let amplitude = [0.0, -0.5, 0.85, -1.0, 1.15];
            let mut skips = CertifiedSkips::new(amplitude.len());
            let l = t.length();
            for (i, a) in amplitude.iter().enumerate() {
                let (s0, s1) = if t.closed() { (0.0, 1.5 * l) } else { (-0.5, l + 0.05) };
                let wobble = rng.range(0.5, 3.0);
                let n = ((s1 - s0) / 0.001) as usize;
                let projected0 = skips.projections();
                for k in 0..=n {
                    let s = s0 + (s1 - s0) * k as f64 / n as f64;
                    let off = t.half_width(s.clamp(0.0, l)) * a * (wobble * s).cos();
                    let p = t.point(s) + t.normal(s) * off;
                    let exact = t.project_uncached(&p);
                    assert_eq!(skips.has_passed(&t, i, &p), t.has_passed(&p), "{name}: robot {i} at {p:?}");
                    match skips.unless_clear(&t, i, &p, r_s) {
                        Some(pr) => assert_eq!(pr, exact, "{name}"),
                        None => assert!(exact.d_t > r_s, "{name}: certified clear at {p:?}, d_t {}", exact.d_t),
                    }
                }
                let projected = skips.projections() - projected0;
                if i == 0 {
                    assert!(
                        projected * 50 < n as u64,
                        "{name}: the centre robot projected {projected} times in {n} steps"
                    );
                }
            }
        }
    }

    /// The easy case certifies: the centre line of a wide tube, from a foot a few cm back.
    #[test]
    fn centre_line_of_a_wide_tube_certifies() {
        let t =
            CurveTube::new(&[v(0.0, 0.0), v(5.0, 1.2), v(10.0, -0.8), v(20.0, 0.0)], false, HalfWidth::Constant(1.0))
                .unwrap();
        for k in 1..100 {
            let s = 0.15 * k as f64;
            let (q, p) = (t.point(s - 0.05), t.point(s));
            assert!(t.certifies_clearance(&q, &p, 0.2), "s = {s}");
            assert!(t.certifies_not_passed(&q, &p), "s = {s}");
        }
        // and does not once the line is closer than the foot is far
        let end = t.point(t.length());
        assert!(!t.certifies_not_passed(&t.point(t.length() - 0.5), &(end - t.tangent(t.length()) * 0.1)));
        // nor with no foot yet, nor at a non-finite point
        let none = v(f64::NAN, f64::NAN);
        assert!(!t.certifies_clearance(&none, &t.point(3.0), 0.2));
        assert!(!t.certifies_not_passed(&none, &t.point(3.0)));
        assert!(!t.certifies_clearance(&t.point(3.0), &v(f64::INFINITY, 0.0), 0.2));
        assert!(!t.certifies_not_passed(&t.point(3.0), &v(f64::NAN, 0.0)));
    }
}
