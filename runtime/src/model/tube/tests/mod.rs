//! Tests of the tube: the shared helpers here; the geometry ([`geometry`]: analytic cases,
//! bad input, the profile, the table) and the projection's exactness ([`exactness`]: memo,
//! recorded digests, the certified fast path) in their own files.

use super::*;
use std::f64::consts::PI;

pub(super) fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

/// Deterministic pseudo-random numbers in [0, 1) (64-bit LCG, top 53 bits).
pub(super) struct Lcg(pub(super) u64);
impl Lcg {
    pub(super) fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [a, b).
    pub(super) fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

fn circle(n: usize, r: f64) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|k| {
            let th = 2.0 * PI * k as f64 / n as f64;
            v(r * th.cos(), r * th.sin())
        })
        .collect()
}

fn paper_sim() -> CurveTube {
    CurveTube::new(
        &[v(0.0, 0.0), v(5.0, 1.2), v(10.0, -0.8), v(15.0, 0.8), v(20.0, 0.0)],
        false,
        HalfWidth::Constant(1.0),
    )
    .unwrap()
}

fn robotarium() -> CurveTube {
    let pts: Vec<_> = (0..12)
        .map(|k| {
            let th = (k as f64 * 30.0f64).to_radians();
            v(1.25 * th.cos(), 0.7 * th.sin())
        })
        .collect();
    CurveTube::new(&pts, true, HalfWidth::Constant(0.25)).unwrap()
}

fn sine_tube() -> CurveTube {
    let pts: Vec<_> = (0..=40)
        .map(|k| {
            let x = 0.5 * k as f64;
            v(x, 1.5 * (0.4 * x).sin())
        })
        .collect();
    CurveTube::new(&pts, false, HalfWidth::Constant(0.8)).unwrap()
}

fn assert_finite(pr: &Projection) {
    for x in [pr.s, pr.t_c.x, pr.t_c.y, pr.n.x, pr.n.y, pr.m.x, pr.m.y, pr.r_t, pr.offset.x, pr.offset.y, pr.d_t] {
        assert!(!x.is_nan(), "NaN in {pr:?}");
    }
}

/// Brute force on the table: index of the nearest sample.
fn brute_nearest(t: &CurveTube, p: &Vector2<f64>) -> (f64, f64) {
    let mut best = (f64::INFINITY, 0.0);
    for smp in t.samples() {
        let d = (smp.point - p).norm();
        if d < best.0 {
            best = (d, smp.s);
        }
    }
    best
}

/// The hairpin of `near_ties_between_branches_pick_the_truly_nearest` (two branches 4 m apart).
fn hairpin() -> CurveTube {
    CurveTube::new(
        &[v(0.0, 0.0), v(10.0, 0.3), v(12.0, 2.2), v(9.0, 4.0), v(0.0, 4.1)],
        false,
        HalfWidth::Constant(0.5),
    )
    .unwrap()
}

/// Points that exercise every path of the projection: uniform over the grid (and beyond it),
/// just inside and just outside the walls, on the curve, and near the medial axis (where two
/// branches of the curve are almost equally far: robotarium's centre line, the hairpin's middle).
fn probe_points(t: &CurveTube, seed: u64, n: usize) -> Vec<Vector2<f64>> {
    let mut rng = Lcg(seed);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for q in t.samples() {
        (x0, x1, y0, y1) = (x0.min(q.point.x), x1.max(q.point.x), y0.min(q.point.y), y1.max(q.point.y));
    }
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let mut pts = Vec::with_capacity(n);
    for i in 0..n {
        let s = t.length() * rng.next();
        let (g, nrm, r) = (t.point(s), t.normal(s), t.half_width(s));
        let p = match i % 6 {
            // anywhere around the tube, up to 2 m beyond its bounding box
            0 => v(x0 - 2.0 + (x1 - x0 + 4.0) * rng.next(), y0 - 2.0 + (y1 - y0 + 4.0) * rng.next()),
            // inside the tube
            1 => g + nrm * (r * (2.0 * rng.next() - 1.0)),
            // within 1 mm of a wall
            2 => g + nrm * ((r + 1e-3 * (2.0 * rng.next() - 1.0)) * if rng.next() < 0.5 { 1.0 } else { -1.0 }),
            // far outside (beyond the grid)
            3 => {
                // (no sin/cos: the digest must not depend on the platform's libm)
                let (dx, dy) = (2.0 * rng.next() - 1.0, 2.0 * rng.next() - 1.0 + 1e-3);
                let rad = (10.0 + 40.0 * rng.next()) / (dx * dx + dy * dy).sqrt();
                v(cx + rad * dx, cy + rad * dy)
            }
            // on the curve itself, up to 1 µm off
            4 => g + nrm * (1e-6 * (2.0 * rng.next() - 1.0)),
            // near the medial line through the middle of the bounding box
            _ => v(x0 + (x1 - x0) * rng.next(), cy + 1e-3 * (2.0 * rng.next() - 1.0)),
        };
        pts.push(p);
    }
    pts
}

/// SHA-256 (hex, first 16 digits) of the bits of every field of every projection.
fn projection_digest(t: &CurveTube, pts: &[Vector2<f64>]) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for p in pts {
        let pr = t.project_uncached(p);
        for x in [pr.s, pr.t_c.x, pr.t_c.y, pr.n.x, pr.n.y, pr.m.x, pr.m.y, pr.r_t, pr.offset.x, pr.offset.y, pr.d_t] {
            h.update(x.to_bits().to_le_bytes());
        }
    }
    h.finalize().iter().take(8).map(|b| format!("{b:02x}")).collect()
}

mod exactness;
mod geometry;
