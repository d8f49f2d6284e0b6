//! The cubic spline through the waypoints (natural or periodic, chord-length parameter), its
//! Gauss–Legendre arc length, and the smooth half-width profile.

use nalgebra::Vector2;

/// 5-point Gauss–Legendre nodes and weights on [−1, 1].
pub(super) const GL_X: [f64; 5] =
    [0.0, -0.538_469_310_105_683_1, 0.538_469_310_105_683_1, -0.906_179_845_938_664, 0.906_179_845_938_664];
pub(super) const GL_W: [f64; 5] = [
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_5,
    0.478_628_670_499_366_5,
    0.236_926_885_056_189_1,
    0.236_926_885_056_189_1,
];

/// One cubic segment γ(u0 + τ) = a + bτ + cτ² + dτ³, τ ∈ [0, h] (u, τ, h in m of chord length).
#[derive(Debug, Clone, Copy)]
pub(super) struct Seg {
    pub(super) u0: f64,
    pub(super) h: f64,
    pub(super) a: Vector2<f64>,
    pub(super) b: Vector2<f64>,
    pub(super) c: Vector2<f64>,
    pub(super) d: Vector2<f64>,
}

impl Seg {
    #[inline]
    pub(super) fn pos(&self, t: f64) -> Vector2<f64> {
        self.a + (self.b + (self.c + self.d * t) * t) * t
    }
    #[inline]
    pub(super) fn d1(&self, t: f64) -> Vector2<f64> {
        self.b + (self.c * 2.0 + self.d * (3.0 * t)) * t
    }
    #[inline]
    pub(super) fn d2(&self, t: f64) -> Vector2<f64> {
        self.c * 2.0 + self.d * (6.0 * t)
    }
    /// Arc length between τ0 and τ1 (5-point Gauss–Legendre; the callers keep |τ1 − τ0| ≲ 0.01 m,
    /// or split longer ranges).
    #[inline]
    pub(super) fn arc(&self, t0: f64, t1: f64) -> f64 {
        let half = 0.5 * (t1 - t0);
        let mid = 0.5 * (t1 + t0);
        let mut sum = 0.0;
        for k in 0..5 {
            sum += GL_W[k] * self.d1(mid + half * GL_X[k]).norm();
        }
        sum * half
    }
}

/// Solves a tridiagonal system in place (Thomas algorithm): sub[i]·x[i−1] + diag[i]·x[i] +
/// sup[i]·x[i+1] = rhs[i]; sub[0] and sup[n−1] are ignored. The systems here are strictly
/// diagonally dominant, so no pivoting is needed.
pub(super) fn thomas(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &[f64]) -> Vec<f64> {
    let n = diag.len();
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    c[0] = sup[0] / diag[0];
    d[0] = rhs[0] / diag[0];
    for i in 1..n {
        let m = diag[i] - sub[i] * c[i - 1];
        c[i] = if i + 1 < n { sup[i] / m } else { 0.0 };
        d[i] = (rhs[i] - sub[i] * d[i - 1]) / m;
    }
    let mut x = vec![0.0; n];
    x[n - 1] = d[n - 1];
    for i in (0..n - 1).rev() {
        x[i] = d[i] - c[i] * x[i + 1];
    }
    x
}

/// Solves a cyclic tridiagonal system (corners: A[n−1][0] = alpha, A[0][n−1] = beta), n ≥ 3,
/// by the Sherman–Morrison formula.
pub(super) fn cyclic(sub: &[f64], diag: &[f64], sup: &[f64], alpha: f64, beta: f64, rhs: &[f64]) -> Vec<f64> {
    let n = diag.len();
    let gamma = -diag[0];
    let mut bb = diag.to_vec();
    bb[0] = diag[0] - gamma;
    bb[n - 1] = diag[n - 1] - alpha * beta / gamma;
    let mut x = thomas(sub, &bb, sup, rhs);
    let mut uu = vec![0.0; n];
    uu[0] = gamma;
    uu[n - 1] = alpha;
    let z = thomas(sub, &bb, sup, &uu);
    let fact = (x[0] + beta * x[n - 1] / gamma) / (1.0 + z[0] + beta * z[n - 1] / gamma);
    for i in 0..n {
        x[i] -= fact * z[i];
    }
    x
}

/// Cubic spline through `pts` in the chord-length parameter: natural (open) or periodic (closed).
pub(super) fn build_spline(pts: &[Vector2<f64>], closed: bool) -> Vec<Seg> {
    let np = pts.len();
    let nseg = if closed { np } else { np - 1 };
    let next = |i: usize| pts[(i + 1) % np];
    let h: Vec<f64> = (0..nseg).map(|i| (next(i) - pts[i]).norm()).collect();
    let delta: Vec<Vector2<f64>> = (0..nseg).map(|i| (next(i) - pts[i]) / h[i]).collect();
    // Second derivatives M_i at the knots (M_np = M_0 when closed).
    let mut m = vec![Vector2::zeros(); nseg + 1];
    if closed {
        let n = nseg;
        let prev = |i: usize| (i + n - 1) % n;
        let sub: Vec<f64> = (0..n).map(|i| h[prev(i)]).collect();
        let diag: Vec<f64> = (0..n).map(|i| 2.0 * (h[prev(i)] + h[i])).collect();
        let sup: Vec<f64> = (0..n).map(|i| h[i]).collect();
        let rx: Vec<f64> = (0..n).map(|i| 6.0 * (delta[i].x - delta[prev(i)].x)).collect();
        let ry: Vec<f64> = (0..n).map(|i| 6.0 * (delta[i].y - delta[prev(i)].y)).collect();
        let corner = h[n - 1];
        let mx = cyclic(&sub, &diag, &sup, corner, corner, &rx);
        let my = cyclic(&sub, &diag, &sup, corner, corner, &ry);
        for i in 0..n {
            m[i] = Vector2::new(mx[i], my[i]);
        }
        m[n] = m[0];
    } else if nseg >= 2 {
        // Unknowns M_1 … M_{nseg−1}; M_0 = M_nseg = 0.
        let n = nseg - 1;
        let sub: Vec<f64> = (0..n).map(|k| h[k]).collect();
        let diag: Vec<f64> = (0..n).map(|k| 2.0 * (h[k] + h[k + 1])).collect();
        let sup: Vec<f64> = (0..n).map(|k| h[k + 1]).collect();
        let rx: Vec<f64> = (0..n).map(|k| 6.0 * (delta[k + 1].x - delta[k].x)).collect();
        let ry: Vec<f64> = (0..n).map(|k| 6.0 * (delta[k + 1].y - delta[k].y)).collect();
        let mx = thomas(&sub, &diag, &sup, &rx);
        let my = thomas(&sub, &diag, &sup, &ry);
        for k in 0..n {
            m[k + 1] = Vector2::new(mx[k], my[k]);
        }
    }
    let mut segs = Vec::with_capacity(nseg);
    let mut u0 = 0.0;
    for i in 0..nseg {
        let hi = h[i];
        segs.push(Seg {
            u0,
            h: hi,
            a: pts[i],
            b: delta[i] - (m[i] * 2.0 + m[i + 1]) * (hi / 6.0),
            c: m[i] * 0.5,
            d: (m[i + 1] - m[i]) / (6.0 * hi),
        });
        u0 += hi;
    }
    segs
}

/// Smooth (C¹, cubic smoothstep) profile r_t(s) and its derivative dr_t/ds.
pub(super) fn profile_eval(knots: &[(f64, f64)], s: f64) -> (f64, f64) {
    let first = knots[0];
    let last = knots[knots.len() - 1];
    if s.is_nan() || s <= first.0 {
        return (first.1, 0.0);
    }
    if s >= last.0 {
        return (last.1, 0.0);
    }
    let i = knots.partition_point(|k| k.0 <= s) - 1;
    let (s0, r0) = knots[i];
    let (s1, r1) = knots[i + 1];
    let w = s1 - s0;
    let t = (s - s0) / w;
    (r0 + (r1 - r0) * t * t * (3.0 - 2.0 * t), (r1 - r0) * 6.0 * t * (1.0 - t) / w)
}
