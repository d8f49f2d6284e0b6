//! Curve virtual tube (SPEC §3): a smooth generating curve γ(s) through waypoints (arc length s),
//! open or closed, with a half-width r_t(s); projection of a point to its cross-section.
//!
//! API CONTRACT (other crates are written against it; keep the signatures):
//!
//! # How the curve is built
//!
//! * The waypoints are interpolated by a cubic spline γ(u) in the **chord-length parameter** u
//!   (u advances by the distance between consecutive waypoints, in m): a *natural* spline
//!   (zero second derivative at both ends) for an open tube, a *periodic* spline for a closed one
//!   (the last waypoint joins the first). Both are C², so the tangent and the curvature are
//!   continuous.
//! * u is not arc length, so every spline segment is measured by Gauss–Legendre quadrature and
//!   resampled **uniformly in arc length** with a spacing Δs ≤ 0.01 m (the waypoints are table
//!   entries). The table stores γ, the unit tangent t, the left normal n = R(+90°)·t and the signed
//!   curvature κ_r at every sample.
//! * Evaluation at an arbitrary s (`point`, `tangent`, …) inverts s(u) on the spline itself
//!   (table guess + Newton on the quadrature), so it is exact to rounding and continuous in s.
//! * Beyond an open end the curve is extended straight along the end tangent (the natural spline
//!   has zero curvature at its ends, so the extension even keeps κ continuous).
//!
//! # Projection
//!
//! `project(p)` finds the nearest point of the (extended) curve: a uniform grid built once maps
//! each cell to the few table chunks (8 table intervals, with a bounding circle) that may hold the nearest
//! sample of any point of the cell; those are scanned (pruned by their bounding circles), every
//! discrete local minimum within Δs of the best sample is refined by a safeguarded Newton
//! iteration on the continuous spline (foot of the perpendicular, to ~1e-12 m), and for an open
//! tube the two straight extensions are tested analytically. Points outside the grid (more than
//! 2·r_max + 1 m beyond the curve's bounding box) fall back to a scan of all chunks pruned through
//! bounding circles of 16-chunk groups (slower, still exact). `project` is a pure function of
//! `&self`: no interior caches, no randomness, no threads.

use nalgebra::Vector2;
use std::fmt;

/// Half-width r_t(s) of the tube.
#[derive(Debug, Clone, PartialEq)]
pub enum HalfWidth {
    /// Constant half-width (m).
    Constant(f64),
    /// Knots (s in m of arc length, r_t in m), s strictly increasing; smooth between knots,
    /// constant before the first and after the last knot.
    Profile(Vec<(f64, f64)>),
}

/// Why a tube could not be built.
#[derive(Debug, Clone, PartialEq)]
pub struct TubeError {
    /// Which input is wrong: "waypoints", "half_width", "half_width_profile".
    pub field: &'static str,
    pub message: String,
}

impl fmt::Display for TubeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for TubeError {}

/// The cross-section through a point p (SPEC §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the nearest curve point s(p) (m); < 0 or > length beyond an open end.
    pub s: f64,
    /// Unit tangent t_c(p) there, pointing towards the finishing line.
    pub t_c: Vector2<f64>,
    /// Left unit normal n = R(+90°)·t_c.
    pub n: Vector2<f64>,
    /// Middle point m(p) = γ(s(p)) (m).
    pub m: Vector2<f64>,
    /// Half-width r_t(p) (m).
    pub r_t: f64,
    /// p − m(p) (m).
    pub offset: Vector2<f64>,
    /// Distance to the wall inside the cross-section, d_t = r_t − ‖p − m‖ (m); negative outside.
    pub d_t: f64,
}

/// One entry of the dense arc-length table (see [`CurveTube::samples`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TubeSample {
    /// Arc length (m).
    pub s: f64,
    /// γ(s) (m).
    pub point: Vector2<f64>,
    /// Unit tangent.
    pub tangent: Vector2<f64>,
    /// Left unit normal R(+90°)·tangent.
    pub normal: Vector2<f64>,
    /// Signed curvature κ_r (1/m, positive turning left).
    pub curvature: f64,
}

/// Upper bound on the arc-length spacing of the sample table (m).
pub const TABLE_SPACING_MAX: f64 = 0.01;
/// Two consecutive waypoints closer than this (m) are duplicates.
const DUPLICATE_TOL: f64 = 1e-9;
/// Table intervals per chunk of the acceleration structure.
const CHUNK: usize = 8;
/// Chunks per super-chunk (used only to prune the grid build).
const SUPER: usize = 16;
/// Upper bound on the number of grid cells.
const GRID_MAX_CELLS: usize = 8_192;
/// Most discrete local minima kept for refinement in one projection.
const MAX_MINIMA: usize = 8;

/// 5-point Gauss–Legendre nodes and weights on [−1, 1].
const GL_X: [f64; 5] =
    [0.0, -0.538_469_310_105_683_1, 0.538_469_310_105_683_1, -0.906_179_845_938_664, 0.906_179_845_938_664];
const GL_W: [f64; 5] = [
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_5,
    0.478_628_670_499_366_5,
    0.236_926_885_056_189_1,
    0.236_926_885_056_189_1,
];

/// One cubic segment γ(u0 + τ) = a + bτ + cτ² + dτ³, τ ∈ [0, h] (u, τ, h in m of chord length).
#[derive(Debug, Clone, Copy)]
struct Seg {
    u0: f64,
    h: f64,
    a: Vector2<f64>,
    b: Vector2<f64>,
    c: Vector2<f64>,
    d: Vector2<f64>,
}

impl Seg {
    #[inline]
    fn pos(&self, t: f64) -> Vector2<f64> {
        self.a + (self.b + (self.c + self.d * t) * t) * t
    }
    #[inline]
    fn d1(&self, t: f64) -> Vector2<f64> {
        self.b + (self.c * 2.0 + self.d * (3.0 * t)) * t
    }
    #[inline]
    fn d2(&self, t: f64) -> Vector2<f64> {
        self.c * 2.0 + self.d * (6.0 * t)
    }
    /// Arc length between τ0 and τ1 (5-point Gauss–Legendre; the callers keep |τ1 − τ0| ≲ 0.01 m,
    /// or split longer ranges).
    #[inline]
    fn arc(&self, t0: f64, t1: f64) -> f64 {
        let half = 0.5 * (t1 - t0);
        let mid = 0.5 * (t1 + t0);
        let mut sum = 0.0;
        for k in 0..5 {
            sum += GL_W[k] * self.d1(mid + half * GL_X[k]).norm();
        }
        sum * half
    }
}

/// Uniform grid: cell → candidate chunks (sorted by distance from the cell centre).
#[derive(Clone)]
struct Grid {
    x0: f64,
    y0: f64,
    inv_cs: f64,
    nx: usize,
    ny: usize,
    start: Vec<u32>,
    items: Vec<u32>,
}

/// A curve virtual tube.
#[derive(Clone)]
pub struct CurveTube {
    /// Waypoints actually used (a closing repeat of the first one dropped) (m).
    waypoints: Vec<Vector2<f64>>,
    closed: bool,
    half_width: HalfWidth,
    /// Spline segments, knots = their u0 plus `u_total`.
    segs: Vec<Seg>,
    knots: Vec<f64>,
    u_total: f64,
    /// Total arc length L (m).
    length: f64,
    // Sample table, N + 1 entries (for a closed tube entry N repeats entry 0 at s = L).
    tab_x: Vec<f64>,
    tab_y: Vec<f64>,
    tab_u: Vec<f64>,
    tab_s: Vec<f64>,
    tab_speed: Vec<f64>,
    tab_t: Vec<Vector2<f64>>,
    tab_n: Vec<Vector2<f64>>,
    tab_k: Vec<f64>,
    /// Spline segment of table interval [j, j+1].
    tab_seg: Vec<u32>,
    /// Largest table spacing (m).
    ds_max: f64,
    // Chunks of CHUNK table intervals: index range (inclusive) and bounding circle of the curve.
    ch_lo: Vec<u32>,
    ch_hi: Vec<u32>,
    ch_cx: Vec<f64>,
    ch_cy: Vec<f64>,
    ch_r: Vec<f64>,
    /// Super-chunks of SUPER chunks: bounding circle (x, y, radius) (m).
    sup: Vec<(f64, f64, f64)>,
    grid: Grid,
}

impl fmt::Debug for CurveTube {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CurveTube")
            .field("waypoints", &self.waypoints)
            .field("closed", &self.closed)
            .field("half_width", &self.half_width)
            .field("length", &self.length)
            .field("samples", &self.tab_s.len())
            .field("chunks", &self.ch_lo.len())
            .field("grid", &(self.grid.nx, self.grid.ny))
            .finish()
    }
}

/// Euclidean length of (dx, dy) (may overflow to ∞ for huge inputs, never NaN for finite ones).
#[inline]
fn dist(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

fn err(field: &'static str, message: impl Into<String>) -> TubeError {
    TubeError { field, message: message.into() }
}

/// Solves a tridiagonal system in place (Thomas algorithm): sub[i]·x[i−1] + diag[i]·x[i] +
/// sup[i]·x[i+1] = rhs[i]; sub[0] and sup[n−1] are ignored. The systems here are strictly
/// diagonally dominant, so no pivoting is needed.
fn thomas(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &[f64]) -> Vec<f64> {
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
fn cyclic(sub: &[f64], diag: &[f64], sup: &[f64], alpha: f64, beta: f64, rhs: &[f64]) -> Vec<f64> {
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
fn build_spline(pts: &[Vector2<f64>], closed: bool) -> Vec<Seg> {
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
fn profile_eval(knots: &[(f64, f64)], s: f64) -> (f64, f64) {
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

/// The discrete local minima of the squared sample distance met during one scan.
struct Minima {
    idx: [usize; MAX_MINIMA],
    f: [f64; MAX_MINIMA],
    n: usize,
}

impl Minima {
    fn push(&mut self, j: usize, f: f64) {
        for k in 0..self.n {
            if self.idx[k] == j {
                return;
            }
        }
        if self.n < MAX_MINIMA {
            self.idx[self.n] = j;
            self.f[self.n] = f;
            self.n += 1;
            return;
        }
        let mut worst = 0;
        for k in 1..MAX_MINIMA {
            if self.f[k] > self.f[worst] {
                worst = k;
            }
        }
        if f < self.f[worst] {
            self.idx[worst] = j;
            self.f[worst] = f;
        }
    }
}

/// Result of the nearest-point search.
enum Foot {
    /// On the spline at chord parameter u (wrapped into [0, U] for a closed tube).
    Curve(f64, usize),
    /// On a straight extension of an open tube, at arc length s.
    Ray(f64),
}

impl CurveTube {
    /// Builds the tube through `waypoints` (≥ 2 distinct for open, ≥ 3 for closed).
    ///
    /// Waypoints are in m, in travel order. For a closed tube the last waypoint is joined to the
    /// first; a final waypoint repeating the first one (closer than 1e-9 m) is accepted and
    /// dropped. Consecutive waypoints closer than 1e-9 m are rejected. Half-widths are in m.
    /// Does not check the curvature condition: call [`CurveTube::check_curvature`] for that.
    pub fn new(waypoints: &[Vector2<f64>], closed: bool, half_width: HalfWidth) -> Result<Self, TubeError> {
        // ---- validate the waypoints ----
        for (i, w) in waypoints.iter().enumerate() {
            if !(w.x.is_finite() && w.y.is_finite()) {
                return Err(err("waypoints", format!("waypoint {i} = [{}, {}] is not finite", w.x, w.y)));
            }
        }
        let mut pts: Vec<Vector2<f64>> = waypoints.to_vec();
        if closed && pts.len() >= 2 && (pts[pts.len() - 1] - pts[0]).norm() <= DUPLICATE_TOL {
            pts.pop();
        }
        let need = if closed { 3 } else { 2 };
        if pts.len() < need {
            return Err(err(
                "waypoints",
                format!(
                    "a {} tube needs at least {need} distinct waypoints, got {}{}",
                    if closed { "closed" } else { "open" },
                    pts.len(),
                    if pts.len() != waypoints.len() { " (after dropping the closing repeat of the first)" } else { "" }
                ),
            ));
        }
        for i in 0..pts.len() - 1 {
            if (pts[i + 1] - pts[i]).norm() <= DUPLICATE_TOL {
                return Err(err(
                    "waypoints",
                    format!(
                        "waypoints {i} and {} are duplicates ([{}, {}]); consecutive waypoints must differ",
                        i + 1,
                        pts[i].x,
                        pts[i].y
                    ),
                ));
            }
        }
        // ---- validate the half-width ----
        match &half_width {
            HalfWidth::Constant(r) => {
                if !(r.is_finite() && *r > 0.0) {
                    return Err(err("half_width", format!("half-width must be a finite number > 0 m, got {r}")));
                }
            }
            HalfWidth::Profile(knots) => {
                if knots.is_empty() {
                    return Err(err("half_width_profile", "the half-width profile has no knots"));
                }
                for (i, &(s, r)) in knots.iter().enumerate() {
                    if !s.is_finite() {
                        return Err(err("half_width_profile", format!("knot {i}: arc length s = {s} is not finite")));
                    }
                    if !(r.is_finite() && r > 0.0) {
                        return Err(err(
                            "half_width_profile",
                            format!("knot {i} (s = {s} m): half-width must be a finite number > 0 m, got {r}"),
                        ));
                    }
                    if i > 0 && s <= knots[i - 1].0 {
                        return Err(err(
                            "half_width_profile",
                            format!(
                                "knot {i}: arc length s = {s} m does not increase strictly (previous knot at {} m)",
                                knots[i - 1].0
                            ),
                        ));
                    }
                }
            }
        }

        // ---- spline and arc-length table ----
        let segs = build_spline(&pts, closed);
        let mut knots: Vec<f64> = segs.iter().map(|g| g.u0).collect();
        let u_total = segs.last().map(|g| g.u0 + g.h).unwrap_or(0.0);
        knots.push(u_total);

        let mut tab_u = Vec::new();
        let mut tab_s = Vec::new();
        let mut tab_seg: Vec<u32> = Vec::new();
        let mut ds_max: f64 = 0.0;
        let mut s_acc = 0.0;
        for (i, g) in segs.iter().enumerate() {
            // Segment arc length by composite Gauss–Legendre.
            let pieces = ((g.h / 0.02).ceil() as usize).max(8);
            let w = g.h / pieces as f64;
            let len: f64 = (0..pieces).map(|k| g.arc(k as f64 * w, (k + 1) as f64 * w)).sum();
            let n = ((len / TABLE_SPACING_MAX - 1e-9).ceil() as usize).max(1);
            let ds = len / n as f64;
            ds_max = ds_max.max(ds);
            tab_u.push(g.u0);
            tab_s.push(s_acc);
            tab_seg.push(i as u32);
            let mut t_prev = 0.0;
            for k in 1..n {
                // Solve arc(t_prev, t) = ds by Newton from the linear guess.
                let mut t = t_prev + ds / g.d1(t_prev).norm().max(1e-300);
                for _ in 0..30 {
                    let f = g.arc(t_prev, t) - ds;
                    let step = f / g.d1(t).norm().max(1e-300);
                    t -= step;
                    if step.abs() <= 1e-15 * (1.0 + g.h) {
                        break;
                    }
                }
                let t = t.clamp(t_prev, g.h);
                tab_u.push(g.u0 + t);
                tab_s.push(s_acc + k as f64 * ds);
                tab_seg.push(i as u32);
                t_prev = t;
            }
            s_acc += len;
        }
        // Final entry: the end of the curve (open) or the start again at s = L (closed).
        tab_u.push(u_total);
        tab_s.push(s_acc);
        let length = s_acc;
        let ntab = tab_u.len();
        let last_seg = (segs.len() - 1) as u32;
        tab_seg.push(last_seg); // unused sentinel (no interval after the last entry)

        let mut tab_x = Vec::with_capacity(ntab);
        let mut tab_y = Vec::with_capacity(ntab);
        let mut tab_speed = Vec::with_capacity(ntab);
        let mut tab_t = Vec::with_capacity(ntab);
        let mut tab_n = Vec::with_capacity(ntab);
        let mut tab_k = Vec::with_capacity(ntab);
        for j in 0..ntab {
            let g = &segs[tab_seg[j.min(ntab - 2)] as usize];
            let tau = tab_u[j] - g.u0;
            let p = g.pos(tau);
            let d1 = g.d1(tau);
            let d2 = g.d2(tau);
            let sp = d1.norm();
            if sp.is_nan() || sp <= 1e-6 || !p.x.is_finite() || !p.y.is_finite() {
                return Err(err(
                    "waypoints",
                    format!(
                        "the spline through the waypoints degenerates (|dγ/du| = {sp:e}) near s = {:.4} m; \
                         spread the waypoints more evenly",
                        tab_s[j]
                    ),
                ));
            }
            let t = d1 / sp;
            tab_x.push(p.x);
            tab_y.push(p.y);
            tab_speed.push(sp);
            tab_t.push(t);
            tab_n.push(Vector2::new(-t.y, t.x));
            tab_k.push((d1.x * d2.y - d1.y * d2.x) / (sp * sp * sp));
        }
        if closed {
            // Exact seam: entry N is entry 0.
            tab_x[ntab - 1] = tab_x[0];
            tab_y[ntab - 1] = tab_y[0];
        }

        // ---- chunks ----
        let nint = ntab - 1;
        let nch = nint.div_ceil(CHUNK);
        let mut ch_lo = Vec::with_capacity(nch);
        let mut ch_hi = Vec::with_capacity(nch);
        let mut ch_cx = Vec::with_capacity(nch);
        let mut ch_cy = Vec::with_capacity(nch);
        let mut ch_r = Vec::with_capacity(nch);
        for c in 0..nch {
            let lo = c * CHUNK;
            let hi = ((c + 1) * CHUNK).min(nint);
            let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            for j in lo..=hi {
                x0 = x0.min(tab_x[j]);
                x1 = x1.max(tab_x[j]);
                y0 = y0.min(tab_y[j]);
                y1 = y1.max(tab_y[j]);
            }
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let mut r: f64 = 0.0;
            for j in lo..=hi {
                r = r.max(dist(tab_x[j] - cx, tab_y[j] - cy));
            }
            // Every curve point lies within arc length Δs/2 of a sample.
            ch_lo.push(lo as u32);
            ch_hi.push(hi as u32);
            ch_cx.push(cx);
            ch_cy.push(cy);
            ch_r.push(r + 0.5 * ds_max + 1e-12);
        }

        let r_max = match &half_width {
            HalfWidth::Constant(r) => *r,
            HalfWidth::Profile(k) => k.iter().map(|k| k.1).fold(0.0, f64::max),
        };
        let sup = Self::build_super(&ch_cx, &ch_cy, &ch_r);
        let grid = Self::build_grid(&tab_x, &tab_y, &ch_lo, &ch_hi, &ch_cx, &ch_cy, &ch_r, &sup, ds_max, r_max);

        Ok(CurveTube {
            waypoints: pts,
            closed,
            half_width,
            segs,
            knots,
            u_total,
            length,
            tab_x,
            tab_y,
            tab_u,
            tab_s,
            tab_speed,
            tab_t,
            tab_n,
            tab_k,
            tab_seg,
            ds_max,
            ch_lo,
            ch_hi,
            ch_cx,
            ch_cy,
            ch_r,
            sup,
            grid,
        })
    }

    /// Super-chunks: SUPER consecutive chunks with a bounding circle (centre x, y, radius, m).
    fn build_super(ch_cx: &[f64], ch_cy: &[f64], ch_r: &[f64]) -> Vec<(f64, f64, f64)> {
        let nch = ch_cx.len();
        let nsup = nch.div_ceil(SUPER);
        let mut sup: Vec<(f64, f64, f64)> = Vec::with_capacity(nsup);
        for k in 0..nsup {
            let r = k * SUPER..((k + 1) * SUPER).min(nch);
            let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            for c in r.clone() {
                x0 = x0.min(ch_cx[c]);
                x1 = x1.max(ch_cx[c]);
                y0 = y0.min(ch_cy[c]);
                y1 = y1.max(ch_cy[c]);
            }
            let (sx, sy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let rad = r.map(|c| dist(ch_cx[c] - sx, ch_cy[c] - sy) + ch_r[c]).fold(0.0, f64::max);
            sup.push((sx, sy, rad));
        }
        sup
    }

    /// Uniform grid over the curve's bounding box grown by 2·r_max + 1 m; each cell lists the
    /// chunks that can hold the nearest sample (or the nearest curve point) of any point in it.
    #[allow(clippy::too_many_arguments)]
    fn build_grid(
        xs: &[f64],
        ys: &[f64],
        ch_lo: &[u32],
        ch_hi: &[u32],
        ch_cx: &[f64],
        ch_cy: &[f64],
        ch_r: &[f64],
        sup: &[(f64, f64, f64)],
        ds_max: f64,
        r_max: f64,
    ) -> Grid {
        let margin = 2.0 * r_max + 1.0;
        let x0 = xs.iter().cloned().fold(f64::INFINITY, f64::min) - margin;
        let x1 = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + margin;
        let y0 = ys.iter().cloned().fold(f64::INFINITY, f64::min) - margin;
        let y1 = ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + margin;
        let (w, h) = (x1 - x0, y1 - y0);
        let mut cs = ((w * h) / GRID_MAX_CELLS as f64).sqrt().max(0.02);
        let (mut nx, mut ny);
        loop {
            nx = ((w / cs).ceil() as usize).max(1);
            ny = ((h / cs).ceil() as usize).max(1);
            if nx * ny <= GRID_MAX_CELLS {
                break;
            }
            cs *= 1.05;
        }
        let hc = cs * std::f64::consts::FRAC_1_SQRT_2; // half-diagonal of a cell
        let nch = ch_lo.len();
        let nsup = sup.len();
        let mut start = Vec::with_capacity(nx * ny + 1);
        let mut items: Vec<u32> = Vec::new();
        let mut sdist = vec![0.0f64; nsup];
        let mut near: Vec<(f64, u32)> = Vec::new();
        let mut keep: Vec<(f64, u32)> = Vec::new();
        start.push(0u32);
        for iy in 0..ny {
            for ix in 0..nx {
                let cx = x0 + (ix as f64 + 0.5) * cs;
                let cy = y0 + (iy as f64 + 0.5) * cs;
                // Upper bound on the nearest-sample distance for any point of the cell, refined
                // from super-chunks to chunks to samples; a chunk is kept when its lower bound
                // (over the cell, for every point of its continuous curve piece) is below it.
                let mut ub = f64::INFINITY;
                for (k, s) in sup.iter().enumerate() {
                    let d = dist(s.0 - cx, s.1 - cy);
                    sdist[k] = d;
                    ub = ub.min(d + s.2 + hc);
                }
                near.clear();
                for (k, s) in sup.iter().enumerate() {
                    if sdist[k] - s.2 - hc > ub {
                        continue;
                    }
                    for c in k * SUPER..((k + 1) * SUPER).min(nch) {
                        let d = dist(ch_cx[c] - cx, ch_cy[c] - cy);
                        ub = ub.min(d + ch_r[c] + hc);
                        near.push((d, c as u32));
                    }
                }
                keep.clear();
                for &(d, c) in &near {
                    let c = c as usize;
                    if d - ch_r[c] - hc > ub {
                        continue;
                    }
                    let mut dmin2 = f64::INFINITY;
                    for j in ch_lo[c] as usize..=ch_hi[c] as usize {
                        let (dx, dy) = (xs[j] - cx, ys[j] - cy);
                        dmin2 = dmin2.min(dx * dx + dy * dy);
                    }
                    let dmin = dmin2.sqrt();
                    ub = ub.min(dmin + hc);
                    keep.push((dmin, c as u32));
                }
                keep.retain(|&(dmin, _)| dmin - hc - 0.5 * ds_max - 1e-12 <= ub);
                keep.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                items.extend(keep.iter().map(|k| k.1));
                start.push(items.len() as u32);
            }
        }
        Grid { x0, y0, inv_cs: 1.0 / cs, nx, ny, start, items }
    }

    /// Total arc length L (m).
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Closed loop?
    pub fn closed(&self) -> bool {
        self.closed
    }

    /// The waypoints the curve passes through (m), as used (a closing repeat dropped).
    pub fn waypoints(&self) -> &[Vector2<f64>] {
        &self.waypoints
    }

    /// The half-width specification.
    pub fn half_width_spec(&self) -> &HalfWidth {
        &self.half_width
    }

    // ------------------------------------------------------------------ spline evaluation

    /// Segment index holding chord parameter u ∈ [0, U] (clamped).
    #[inline]
    fn seg_of_u(&self, u: f64) -> usize {
        let n = self.segs.len();
        let i = self.knots[1..n].partition_point(|&k| k <= u);
        i.min(n - 1)
    }

    /// Wraps u into [0, U] for a closed tube.
    #[inline]
    fn wrap_u(&self, u: f64) -> f64 {
        if self.closed && !(0.0..=self.u_total).contains(&u) {
            u.rem_euclid(self.u_total)
        } else {
            u
        }
    }

    /// γ(u), γ'(u), γ''(u) (derivatives with respect to the chord parameter).
    #[inline]
    fn eval_u(&self, u: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let u = self.wrap_u(u);
        let g = &self.segs[self.seg_of_u(u)];
        let t = u - g.u0;
        (g.pos(t), g.d1(t), g.d2(t))
    }

    /// Like [`Self::eval_u`], trying spline segment `hint` first.
    #[inline]
    fn eval_u_hint(&self, u: f64, hint: usize) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let u = self.wrap_u(u);
        let h = &self.segs[hint];
        let g = if u >= h.u0 && u <= h.u0 + h.h { h } else { &self.segs[self.seg_of_u(u)] };
        let t = u - g.u0;
        (g.pos(t), g.d1(t), g.d2(t))
    }

    /// s(u) for u ∈ [0, U] near table entry k (tries the intervals next to k first).
    fn s_of_u_hint(&self, u: f64, k: usize) -> f64 {
        let last = self.tab_u.len() - 1;
        for j in [k.min(last - 1), k.saturating_sub(1), last - 1] {
            if self.tab_u[j] <= u && u <= self.tab_u[j + 1] {
                let g = &self.segs[self.tab_seg[j] as usize];
                return self.tab_s[j] + g.arc(self.tab_u[j] - g.u0, u - g.u0);
            }
        }
        self.s_of_u(u)
    }

    /// Table interval j with tab_u[j] ≤ u ≤ tab_u[j+1], u ∈ [0, U].
    #[inline]
    fn interval_of_u(&self, u: f64) -> usize {
        let n = self.tab_u.len();
        self.tab_u.partition_point(|&x| x <= u).saturating_sub(1).min(n - 2)
    }

    /// Arc length s(u), u ∈ [0, U].
    fn s_of_u(&self, u: f64) -> f64 {
        let j = self.interval_of_u(u);
        let g = &self.segs[self.tab_seg[j] as usize];
        self.tab_s[j] + g.arc(self.tab_u[j] - g.u0, u - g.u0)
    }

    /// Chord parameter u(s) for s ∈ [0, L] (exact inverse of s(u), Newton on the quadrature).
    fn u_of_s(&self, s: f64) -> f64 {
        let n = self.tab_s.len();
        let j = self.tab_s.partition_point(|&x| x <= s).saturating_sub(1).min(n - 2);
        let g = &self.segs[self.tab_seg[j] as usize];
        let (s0, s1) = (self.tab_s[j], self.tab_s[j + 1]);
        let (u0, u1) = (self.tab_u[j], self.tab_u[j + 1]);
        let w = s1 - s0;
        // Cubic Hermite guess from du/ds = 1/|γ'| at both ends.
        let th = ((s - s0) / w).clamp(0.0, 1.0);
        let (m0, m1) = (w / self.tab_speed[j], w / self.tab_speed[j + 1]);
        let th2 = th * th;
        let th3 = th2 * th;
        let mut u = (2.0 * th3 - 3.0 * th2 + 1.0) * u0
            + (th3 - 2.0 * th2 + th) * m0
            + (-2.0 * th3 + 3.0 * th2) * u1
            + (th3 - th2) * m1;
        let t0 = u0 - g.u0;
        for _ in 0..4 {
            let t = u - g.u0;
            let f = s0 + g.arc(t0, t) - s;
            let step = f / g.d1(t).norm();
            u -= step;
            if step.abs() <= 1e-15 * (1.0 + u.abs()) {
                break;
            }
        }
        u.clamp(u0, u1)
    }

    /// Maps s to the tube's domain: wrapped into [0, L) for a closed tube, unchanged when open.
    #[inline]
    fn wrap_s(&self, s: f64) -> f64 {
        if self.closed {
            let w = s.rem_euclid(self.length);
            if w >= self.length {
                0.0
            } else {
                w
            }
        } else {
            s
        }
    }

    /// Geometry at s: (γ, unit tangent, signed curvature).
    fn geometry(&self, s: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        let s = self.wrap_s(s);
        if !self.closed {
            let last = self.tab_s.len() - 1;
            if s < 0.0 {
                let p0 = Vector2::new(self.tab_x[0], self.tab_y[0]);
                return (p0 + self.tab_t[0] * s, self.tab_t[0], 0.0);
            }
            if s > self.length {
                let pl = Vector2::new(self.tab_x[last], self.tab_y[last]);
                return (pl + self.tab_t[last] * (s - self.length), self.tab_t[last], 0.0);
            }
        }
        if !s.is_finite() {
            return (Vector2::new(f64::NAN, f64::NAN), Vector2::new(f64::NAN, f64::NAN), f64::NAN);
        }
        let u = self.u_of_s(s);
        let (p, d1, d2) = self.eval_u(u);
        let sp = d1.norm();
        (p, d1 / sp, (d1.x * d2.y - d1.y * d2.x) / (sp * sp * sp))
    }

    /// γ(s) (m); s is wrapped for a closed tube, extended straight beyond an open end.
    pub fn point(&self, s: f64) -> Vector2<f64> {
        self.geometry(s).0
    }

    /// Unit tangent at s.
    pub fn tangent(&self, s: f64) -> Vector2<f64> {
        self.geometry(s).1
    }

    /// Left unit normal at s.
    pub fn normal(&self, s: f64) -> Vector2<f64> {
        let t = self.geometry(s).1;
        Vector2::new(-t.y, t.x)
    }

    /// Signed curvature κ_r(s) (1/m, positive turning left).
    pub fn curvature(&self, s: f64) -> f64 {
        self.geometry(s).2
    }

    /// r_t(s) (m).
    ///
    /// A profile is evaluated at the wrapped s ∈ [0, L) for a closed tube (so it jumps at the seam
    /// unless r_t(0) = r_t(L)), and at s itself beyond the ends of an open tube (constant outside
    /// the knots).
    pub fn half_width(&self, s: f64) -> f64 {
        match &self.half_width {
            HalfWidth::Constant(r) => *r,
            HalfWidth::Profile(k) => profile_eval(k, self.wrap_s(s)).0,
        }
    }

    /// dr_t/ds at s (dimensionless; 0 for a constant half-width and outside the profile knots).
    pub fn half_width_derivative(&self, s: f64) -> f64 {
        match &self.half_width {
            HalfWidth::Constant(_) => 0.0,
            HalfWidth::Profile(k) => profile_eval(k, self.wrap_s(s)).1,
        }
    }

    /// Smallest curvature radius 1/|κ_r| over the sample table (m) and the arc length s (m) where
    /// it occurs; `f64::INFINITY` for a straight tube.
    pub fn min_curvature_radius(&self) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        for j in 0..self.n_samples() {
            let r = 1.0 / self.tab_k[j].abs();
            if r < best.0 {
                best = (r, self.tab_s[j]);
            }
        }
        best
    }

    /// The dense arc-length table (spacing ≤ [`TABLE_SPACING_MAX`]), in order of s, from s = 0 to
    /// s = L for an open tube and to the last sample before L for a closed one (e.g. to draw the
    /// walls γ ± r_t·n).
    pub fn samples(&self) -> impl Iterator<Item = TubeSample> + '_ {
        (0..self.n_samples()).map(move |j| TubeSample {
            s: self.tab_s[j],
            point: Vector2::new(self.tab_x[j], self.tab_y[j]),
            tangent: self.tab_t[j],
            normal: self.tab_n[j],
            curvature: self.tab_k[j],
        })
    }

    /// Number of distinct table samples (for a closed tube the seam repeat is not counted).
    #[inline]
    fn n_samples(&self) -> usize {
        if self.closed {
            self.tab_s.len() - 1
        } else {
            self.tab_s.len()
        }
    }

    // ------------------------------------------------------------------ projection

    /// Squared distance from p to table sample j, with the closed wrap / open ends (∞).
    #[inline]
    fn f_at(&self, p: &Vector2<f64>, j: isize) -> f64 {
        let n = self.tab_x.len() as isize; // N + 1
        let j = if j < 0 {
            if self.closed {
                n - 2
            } else {
                return f64::INFINITY;
            }
        } else if j >= n {
            if self.closed {
                1
            } else {
                return f64::INFINITY;
            }
        } else {
            j
        } as usize;
        let dx = self.tab_x[j] - p.x;
        let dy = self.tab_y[j] - p.y;
        dx * dx + dy * dy
    }

    /// Scans the samples of chunk c, updating the best squared distance and the local minima.
    #[inline]
    fn scan_chunk(&self, p: &Vector2<f64>, c: usize, best_f: &mut f64, mins: &mut Minima) {
        let lo = self.ch_lo[c] as usize;
        let hi = self.ch_hi[c] as usize;
        let last = self.tab_x.len() - 1;
        let mut prev = self.f_at(p, lo as isize - 1);
        let mut cur = self.f_at(p, lo as isize);
        for j in lo..=hi {
            let next = self.f_at(p, j as isize + 1);
            if cur <= prev && cur <= next {
                let jj = if self.closed && j == last { 0 } else { j };
                mins.push(jj, cur);
            }
            if cur < *best_f {
                *best_f = cur;
            }
            prev = cur;
            cur = next;
        }
    }

    /// Minimises ‖γ(u) − p‖² around table sample k, on [u_{k−1}, u_{k+1}], by a safeguarded
    /// Newton iteration on g(u) = (γ(u) − p)·γ'(u). Returns (u, squared distance); u may lie
    /// slightly outside [0, U] for a closed tube (wrap it).
    fn refine(&self, p: &Vector2<f64>, k: usize) -> (f64, f64) {
        let last = self.tab_u.len() - 1;
        let a = if k > 0 {
            self.tab_u[k - 1]
        } else if self.closed {
            self.tab_u[last - 1] - self.u_total
        } else {
            0.0
        };
        let b = if k < last { self.tab_u[k + 1] } else { self.u_total };
        let hint = self.tab_seg[k.min(last - 1)] as usize;
        let gfun = |u: f64| {
            let (q, d1, d2) = self.eval_u_hint(u, hint);
            let r = q - p;
            (r.dot(&d1), d1.dot(&d1) + r.dot(&d2), r.dot(&r))
        };
        let uk = self.tab_u[k];
        let (ga, _, fa) = gfun(a);
        let (gb, _, fb) = gfun(b);
        if !(ga < 0.0 && gb > 0.0) {
            // No sign change: the minimum is at an end of the bracket (or f is flat there).
            let fk = self.f_at(p, k as isize);
            let mut best = (uk, fk);
            if fa < best.1 {
                best = (a, fa);
            }
            if fb < best.1 {
                best = (b, fb);
            }
            return best;
        }
        let (mut lo, mut hi) = (a, b);
        let mut u = if uk > a && uk < b { uk } else { 0.5 * (a + b) };
        for _ in 0..80 {
            let (g, dg, _) = gfun(u);
            if g == 0.0 {
                break;
            }
            if g < 0.0 {
                lo = u;
            } else {
                hi = u;
            }
            if dg > 0.0 {
                let step = g / dg;
                // Quadratic convergence: after a step this small the error is ~step² ≪ 1e-12 m.
                if step.abs() <= 1e-9 {
                    u -= step;
                    break;
                }
                let un = u - step;
                if un > lo && un < hi {
                    u = un;
                    continue;
                }
            }
            u = 0.5 * (lo + hi);
            if hi - lo <= 1e-13 * (1.0 + u.abs()) {
                break;
            }
        }
        let (_, _, f) = gfun(u);
        (u, f)
    }

    /// Nearest point of the (extended) curve to p.
    fn nearest(&self, p: &Vector2<f64>) -> Foot {
        let mut best_f = f64::INFINITY;
        let mut mins = Minima { idx: [0; MAX_MINIMA], f: [0.0; MAX_MINIMA], n: 0 };
        let gx = (p.x - self.grid.x0) * self.grid.inv_cs;
        let gy = (p.y - self.grid.y0) * self.grid.inv_cs;
        if gx >= 0.0 && gy >= 0.0 && gx < self.grid.nx as f64 && gy < self.grid.ny as f64 {
            let cell = gy as usize * self.grid.nx + gx as usize;
            let (s0, s1) = (self.grid.start[cell] as usize, self.grid.start[cell + 1] as usize);
            let mut best_d = f64::INFINITY;
            for &c in &self.grid.items[s0..s1] {
                let c = c as usize;
                let (dx, dy) = (self.ch_cx[c] - p.x, self.ch_cy[c] - p.y);
                let lim = best_d + self.ch_r[c];
                if dx * dx + dy * dy > lim * lim {
                    continue;
                }
                let before = best_f;
                self.scan_chunk(p, c, &mut best_f, &mut mins);
                if best_f < before {
                    best_d = best_f.sqrt();
                }
            }
        } else {
            // Outside the grid: scan of all chunks, pruned through the super-chunks.
            let nch = self.ch_lo.len();
            let mut ub = f64::INFINITY;
            for s in &self.sup {
                ub = ub.min(dist(s.0 - p.x, s.1 - p.y) + s.2);
            }
            for (k, s) in self.sup.iter().enumerate() {
                if dist(s.0 - p.x, s.1 - p.y) - s.2 > ub.min(best_f.sqrt()) {
                    continue;
                }
                for c in k * SUPER..((k + 1) * SUPER).min(nch) {
                    let d = dist(self.ch_cx[c] - p.x, self.ch_cy[c] - p.y);
                    if d - self.ch_r[c] > ub.min(best_f.sqrt()) {
                        continue;
                    }
                    self.scan_chunk(p, c, &mut best_f, &mut mins);
                }
            }
        }

        // Refine every discrete local minimum that can hold the global one.
        let thr = best_f.sqrt() + self.ds_max;
        let thr2 = thr * thr;
        let mut foot = Foot::Curve(0.0, 0);
        let mut foot_f = f64::INFINITY;
        let mut have = false;
        for k in 0..mins.n {
            if mins.f[k] > thr2 {
                continue;
            }
            let (u, f) = self.refine(p, mins.idx[k]);
            if !have || f < foot_f {
                have = true;
                foot_f = f;
                foot = Foot::Curve(u, mins.idx[k]);
            }
        }
        if let Foot::Curve(u, k) = foot {
            foot = Foot::Curve(self.wrap_u(u).clamp(0.0, self.u_total), k);
        }

        if !self.closed {
            let last = self.tab_x.len() - 1;
            let p0 = Vector2::new(self.tab_x[0], self.tab_y[0]);
            let sig0 = (p - p0).dot(&self.tab_t[0]);
            if sig0 < 0.0 {
                let q = p0 + self.tab_t[0] * sig0;
                let f = (p - q).norm_squared();
                if f < foot_f {
                    foot_f = f;
                    foot = Foot::Ray(sig0);
                }
            }
            let pl = Vector2::new(self.tab_x[last], self.tab_y[last]);
            let sigl = (p - pl).dot(&self.tab_t[last]);
            if sigl > 0.0 {
                let q = pl + self.tab_t[last] * sigl;
                let f = (p - q).norm_squared();
                if f < foot_f {
                    foot = Foot::Ray(self.length + sigl);
                }
            }
        }
        foot
    }

    /// Cross-section through p.
    ///
    /// s is the arc length of the nearest point of the curve (including the straight extensions
    /// of an open tube, so s < 0 before the start and s > L after the end; s ∈ [0, L) closed).
    /// All lengths in m.
    pub fn project(&self, p: &Vector2<f64>) -> Projection {
        let (s, m, t_c) = match self.nearest(p) {
            Foot::Curve(u, k) => {
                let last = self.tab_u.len() - 1;
                let (m, d1, _) = self.eval_u_hint(u, self.tab_seg[k.min(last - 1)] as usize);
                let s = self.wrap_s(self.s_of_u_hint(u, k));
                (s, m, d1 / d1.norm())
            }
            Foot::Ray(s) => {
                let (m, t, _) = self.geometry(s);
                (s, m, t)
            }
        };
        let r_t = self.half_width(s);
        let offset = p - m;
        let n2 = offset.x * offset.x + offset.y * offset.y;
        // Overflow/underflow-safe norm only when the fast one is not exact enough.
        let norm = if n2.is_finite() && n2 > 1e-290 { n2.sqrt() } else { offset.x.hypot(offset.y) };
        Projection { s, t_c, n: Vector2::new(-t_c.y, t_c.x), m, r_t, offset, d_t: r_t - norm }
    }

    /// Has a robot at true position p crossed the finishing line (open tubes only; false if closed)?
    ///
    /// True iff `project(p).s ≥ length()`.
    pub fn has_passed(&self, p: &Vector2<f64>) -> bool {
        !self.closed && self.project(p).s >= self.length
    }

    /// Checks r_t(s) < curvature radius 1/|κ(s)| everywhere; Err names the first s where not.
    ///
    /// Checked at every table sample (Δs ≤ 0.01 m). The error's field is "half_width" for a
    /// constant half-width and "half_width_profile" for a profile.
    pub fn check_curvature(&self) -> Result<(), TubeError> {
        let field = match self.half_width {
            HalfWidth::Constant(_) => "half_width",
            HalfWidth::Profile(_) => "half_width_profile",
        };
        for j in 0..self.n_samples() {
            let s = self.tab_s[j];
            let k = self.tab_k[j].abs();
            let r = self.half_width(s);
            if r * k >= 1.0 {
                return Err(err(
                    field,
                    format!(
                        "half-width r_t = {r:.4} m at s = {s:.4} m is not below the curvature radius \
                         1/|κ| = {:.4} m (κ = {k:.4} 1/m): cross-sections would cross inside the tube",
                        1.0 / k
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    /// Deterministic pseudo-random numbers in [0, 1) (64-bit LCG, top 53 bits).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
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

    #[test]
    fn straight_line_matches_analytic() {
        let a = v(1.0, 2.0);
        let b = v(7.0, 10.0); // length 10, direction (0.6, 0.8)
        let t = CurveTube::new(&[a, b], false, HalfWidth::Constant(1.5)).unwrap();
        let dir = v(0.6, 0.8);
        let nrm = v(-0.8, 0.6);
        assert!((t.length() - 10.0).abs() < 1e-12, "length {}", t.length());
        assert!(!t.closed());
        for (along, across) in [(0.0, 0.0), (3.3, 0.7), (5.0, -1.2), (9.99, 1.49), (7.0, -3.0), (2.5, 1.5)] {
            let p = a + dir * along + nrm * across;
            let pr = t.project(&p);
            assert!((pr.s - along).abs() < 1e-9, "s {} vs {along}", pr.s);
            assert!((pr.m - (a + dir * along)).norm() < 1e-9, "m {:?}", pr.m);
            assert!((pr.t_c - dir).norm() < 1e-12, "t_c {:?}", pr.t_c);
            assert!((pr.n - nrm).norm() < 1e-12, "n {:?}", pr.n);
            assert!((pr.d_t - (1.5 - across.abs())).abs() < 1e-9, "d_t {}", pr.d_t);
            assert!((pr.offset - nrm * across).norm() < 1e-9);
            assert_eq!(pr.r_t, 1.5);
        }
        for s in [0.0, 1.234, 5.0, 10.0] {
            assert!((t.point(s) - (a + dir * s)).norm() < 1e-9);
            assert!((t.tangent(s) - dir).norm() < 1e-12);
            assert!((t.normal(s) - nrm).norm() < 1e-12);
            assert!(t.curvature(s).abs() < 1e-9);
        }
    }

    #[test]
    fn closed_circle_matches_analytic() {
        // A periodic cubic spline through 16 samples of a circle of radius 5 deviates from the
        // circle by ≈ 3.2e-4 m (radius) and ≈ 1.3 % (curvature, largest at the waypoints); the
        // tolerances below are set accordingly: radius 5e-4 m, curvature 2 %, arc length 2e-3 m
        // (after scaling by L / 2π5), tangent 1e-3, d_t 1e-3 m, m 2e-3 m.
        let r = 5.0;
        let t = CurveTube::new(&circle(16, r), true, HalfWidth::Constant(1.0)).unwrap();
        assert!(t.closed());
        let l_true = 2.0 * PI * r;
        assert!((t.length() - l_true).abs() < 1e-2, "length {} vs {l_true}", t.length());
        let mut kerr: f64 = 0.0;
        let mut rerr: f64 = 0.0;
        for smp in t.samples() {
            rerr = rerr.max((smp.point.norm() - r).abs());
            kerr = kerr.max((smp.curvature * r - 1.0).abs());
        }
        assert!(rerr < 5e-4, "radius error {rerr}");
        assert!(kerr < 0.02, "relative curvature error {kerr}");
        let mut rng = Lcg(7);
        for _ in 0..500 {
            let th = 2.0 * PI * rng.next();
            let rho = r + 1.8 * (rng.next() - 0.5);
            let p = v(rho * th.cos(), rho * th.sin());
            let pr = t.project(&p);
            assert!(pr.s >= 0.0 && pr.s < t.length());
            let s_expect = th * t.length() / (2.0 * PI);
            let ds = (pr.s - s_expect).abs();
            let ds = ds.min(t.length() - ds);
            assert!(ds < 2e-3, "s {} vs {s_expect}", pr.s);
            let tan = v(-th.sin(), th.cos());
            assert!((pr.t_c - tan).norm() < 1e-3, "t_c {:?} vs {tan:?}", pr.t_c);
            assert!((pr.n - v(-th.cos(), -th.sin())).norm() < 1e-3);
            assert!((pr.d_t - (1.0 - (rho - r).abs())).abs() < 1e-3, "d_t {} rho {rho}", pr.d_t);
            assert!((pr.m - v(r * th.cos(), r * th.sin())).norm() < 2e-3);
        }
        // Wrapping of s.
        assert!((t.point(t.length() + 1.0) - t.point(1.0)).norm() < 1e-9);
        assert!((t.point(-1.0) - t.point(t.length() - 1.0)).norm() < 1e-9);
        assert!((t.point(t.length()) - t.point(0.0)).norm() < 1e-9);
    }

    #[test]
    fn closing_repeat_is_dropped() {
        let mut pts = circle(12, 3.0);
        let a = CurveTube::new(&pts, true, HalfWidth::Constant(0.5)).unwrap();
        pts.push(pts[0]);
        let b = CurveTube::new(&pts, true, HalfWidth::Constant(0.5)).unwrap();
        assert_eq!(a.waypoints().len(), 12);
        assert_eq!(b.waypoints().len(), 12);
        assert_eq!(a.length(), b.length());
        let p = v(1.0, 2.9);
        assert_eq!(a.project(&p), b.project(&p));
    }

    #[test]
    fn sine_curve_matches_brute_force() {
        let t = sine_tube();
        let l = t.length();
        let mut rng = Lcg(42);
        for _ in 0..2000 {
            let s = -1.0 + (l + 2.0) * rng.next();
            let off = 2.0 * (rng.next() - 0.5) * 0.9;
            let p = t.point(s) + t.normal(s) * off;
            let pr = t.project(&p);
            let dist = pr.offset.norm();
            // Foot of the perpendicular, to ~1e-9 m.
            assert!(pr.offset.dot(&pr.t_c).abs() < 1e-9, "not perpendicular: {pr:?}");
            assert!((t.point(pr.s) - pr.m).norm() < 1e-9, "m != γ(s)");
            assert!((t.tangent(pr.s) - pr.t_c).norm() < 1e-9);
            // Never worse than the best table sample, and close to it.
            let (bd, bs) = brute_nearest(&t, &p);
            assert!(dist <= bd + 1e-12, "{dist} > brute {bd}");
            if (0.0..=l).contains(&pr.s) {
                // The nearest sample is at most Δs/2 from the foot along the curve.
                let h2 = (0.5 * TABLE_SPACING_MAX).powi(2);
                assert!(bd * bd - dist * dist <= h2 * (1.0 + 0.5 * dist) + 1e-12, "brute {bd} vs {dist}");
                assert!((pr.s - bs).abs() <= 0.5 * TABLE_SPACING_MAX + 1e-9, "s {} vs brute {bs}", pr.s);
            }
            // The point was built on the normal at s, inside the tube: it projects back to s.
            assert!((pr.s - s).abs() < 1e-7, "s {} vs generated {s}", pr.s);
            assert!((pr.d_t - (0.8 - off.abs())).abs() < 1e-7);
        }
    }

    #[test]
    fn refinement_is_a_local_minimum_of_the_continuous_curve() {
        // Dense check around the returned s: no curve point within ±0.05 m of arc is nearer.
        let t = paper_sim();
        let mut rng = Lcg(3);
        for _ in 0..200 {
            let p = v(-1.0 + 22.0 * rng.next(), -2.5 + 5.0 * rng.next());
            let pr = t.project(&p);
            let d = pr.offset.norm();
            for k in -500..=500 {
                let s = pr.s + k as f64 * 1e-4;
                assert!((t.point(s) - p).norm() >= d - 1e-12, "s {s} nearer than {}", pr.s);
            }
        }
    }

    /// Reference: distance from p to the continuous curve for s ∈ [lo, hi], by golden-section
    /// search (the distance must be unimodal there).
    fn reference_distance(t: &CurveTube, p: &Vector2<f64>, lo: f64, hi: f64) -> f64 {
        let d = |s: f64| (t.point(s) - p).norm();
        let (mut a, mut b) = (lo, hi);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        while b - a > 1e-12 {
            let (c, e) = (b - g * (b - a), a + g * (b - a));
            if d(c) < d(e) {
                b = e;
            } else {
                a = c;
            }
        }
        d(0.5 * (a + b))
    }

    #[test]
    fn near_ties_between_branches_pick_the_truly_nearest() {
        // An asymmetric hairpin; on the line between its branches, find by bisection the height
        // y* where both branches are equally far, then probe y* ± δ with δ far below the error of
        // table distances (~(Δs/2)²/(2·2 m) ≈ 6e-6 m): only refining every candidate minimum on
        // the continuous curve picks the right branch.
        let t = CurveTube::new(
            &[v(0.0, 0.0), v(10.0, 0.3), v(12.0, 2.2), v(9.0, 4.0), v(0.0, 4.1)],
            false,
            HalfWidth::Constant(0.5),
        )
        .unwrap();
        let tip = t.samples().max_by(|a, b| a.point.x.total_cmp(&b.point.x)).unwrap().s;
        let l = t.length();
        let mut wrong_sample = 0;
        for k in 0..12 {
            let x = 1.0 + 0.5 * k as f64;
            // Windows of ±0.3 m around each branch's nearest sample to (x, 2).
            let c = v(x, 2.0);
            let near = |lo: f64, hi: f64| {
                t.samples()
                    .filter(|q| q.s >= lo && q.s <= hi)
                    .min_by(|a, b| (a.point - c).norm().total_cmp(&(b.point - c).norm()))
                    .unwrap()
                    .s
            };
            let (s_lo, s_hi) = (near(0.0, tip), near(tip, l));
            let diff = |y: f64| {
                let p = v(x, y);
                reference_distance(&t, &p, s_lo - 0.3, s_lo + 0.3) - reference_distance(&t, &p, s_hi - 0.3, s_hi + 0.3)
            };
            let (mut ya, mut yb) = (1.0, 3.0); // diff < 0 at ya (lower nearer), > 0 at yb
            for _ in 0..60 {
                let ym = 0.5 * (ya + yb);
                if diff(ym) < 0.0 {
                    ya = ym;
                } else {
                    yb = ym;
                }
            }
            for delta in [-1e-7, -1e-8, 1e-8, 1e-7] {
                let p = v(x, 0.5 * (ya + yb) + delta);
                let dd = diff(p.y);
                assert!(dd.abs() > 1e-10 && dd.signum() == delta.signum(), "reference diff {dd}");
                let pr = t.project(&p);
                assert_eq!(pr.s > tip, delta > 0.0, "x = {x}, δ = {delta}: s = {} (tip at {tip})", pr.s);
                assert!(pr.offset.dot(&pr.t_c).abs() < 1e-9);
                let (_, bs) = brute_nearest(&t, &p);
                if (bs > tip) != (delta > 0.0) {
                    wrong_sample += 1;
                }
            }
        }
        // Meaningful only if the table alone gets some of them wrong.
        assert!(wrong_sample > 0, "table never wrong");
    }

    #[test]
    fn d_t_sign() {
        let t = paper_sim();
        for s in [0.5, 3.0, 7.7, 12.0, 18.0] {
            let (g, n) = (t.point(s), t.normal(s));
            for off in [-0.99, -0.5, 0.0, 0.3, 0.99] {
                let pr = t.project(&(g + n * off));
                assert!(pr.d_t > 0.0, "inside but d_t = {}", pr.d_t);
            }
            for off in [-1.5, -1.01, 1.01, 1.3] {
                let pr = t.project(&(g + n * off));
                assert!(pr.d_t < 0.0, "outside but d_t = {}", pr.d_t);
            }
        }
    }

    #[test]
    fn finishing_line() {
        let t = paper_sim();
        let l = t.length();
        let end = t.point(l);
        let te = t.tangent(l);
        let ne = t.normal(l);
        for off in [-0.9, 0.0, 0.9] {
            assert!(!t.has_passed(&(end - te * 1e-6 + ne * off)));
            assert!(!t.has_passed(&(end - te * 0.5 + ne * off)));
            assert!(t.has_passed(&(end + te * 1e-6 + ne * off)));
            assert!(t.has_passed(&(end + te * 2.0 + ne * off)));
        }
        assert!(!t.has_passed(&t.point(0.0)));
        assert!(!t.has_passed(&t.point(10.0)));
        assert!(!t.has_passed(&v(-5.0, 0.0)));
        // Closed: never.
        let c = robotarium();
        for k in 0..100 {
            let s = c.length() * k as f64 / 100.0;
            assert!(!c.has_passed(&c.point(s)));
            assert!(!c.has_passed(&(c.point(s) + c.normal(s) * 0.2)));
        }
        assert!(!c.has_passed(&v(100.0, 0.0)));
    }

    #[test]
    fn straight_extensions_beyond_open_ends() {
        let t = paper_sim();
        let l = t.length();
        let (p0, t0) = (t.point(0.0), t.tangent(0.0));
        let (pl, tl) = (t.point(l), t.tangent(l));
        for e in [0.1, 1.0, 5.0] {
            assert!((t.point(-e) - (p0 - t0 * e)).norm() < 1e-12);
            assert!((t.point(l + e) - (pl + tl * e)).norm() < 1e-12);
            assert_eq!(t.tangent(-e), t0);
            assert_eq!(t.tangent(l + e), tl);
            assert_eq!(t.curvature(-e), 0.0);
            assert_eq!(t.curvature(l + e), 0.0);
            // Points off the extension project onto it.
            let n0 = v(-t0.y, t0.x);
            let pr = t.project(&(p0 - t0 * e + n0 * 0.4));
            assert!((pr.s + e).abs() < 1e-9, "s {}", pr.s);
            assert!((pr.d_t - 0.6).abs() < 1e-9);
            let nl = v(-tl.y, tl.x);
            let pr = t.project(&(pl + tl * e - nl * 0.7));
            assert!((pr.s - (l + e)).abs() < 1e-9, "s {}", pr.s);
            assert!((pr.d_t - 0.3).abs() < 1e-9);
            assert_eq!(pr.t_c, tl);
        }
        // Continuity at the ends (natural spline: κ → 0 there).
        for s in [0.0, l] {
            assert!((t.point(s - 1e-7) - t.point(s + 1e-7)).norm() < 1e-6);
            assert!((t.tangent(s - 1e-7) - t.tangent(s + 1e-7)).norm() < 1e-6);
            assert!(t.curvature(s + 1e-7).abs() < 1e-5 && t.curvature(s - 1e-7).abs() < 1e-5);
        }
    }

    #[test]
    fn curvature_check() {
        let bad = CurveTube::new(&circle(12, 1.0), true, HalfWidth::Constant(1.2)).unwrap();
        let e = bad.check_curvature().unwrap_err();
        assert_eq!(e.field, "half_width");
        assert!(e.message.contains("s = ") && e.message.contains("1.2"), "{}", e.message);
        let good = CurveTube::new(&circle(12, 1.0), true, HalfWidth::Constant(0.5)).unwrap();
        assert!(good.check_curvature().is_ok());
        let prof = CurveTube::new(&circle(12, 1.0), true, HalfWidth::Profile(vec![(0.0, 0.5), (3.0, 1.1)])).unwrap();
        let e = prof.check_curvature().unwrap_err();
        assert_eq!(e.field, "half_width_profile");
        assert!(paper_sim().check_curvature().is_ok());
        assert!(robotarium().check_curvature().is_ok());
        let (rmin, _) = bad.min_curvature_radius();
        assert!((rmin - 1.0).abs() < 0.05, "{rmin}");
    }

    #[test]
    fn new_rejects_bad_input() {
        let hw = || HalfWidth::Constant(1.0);
        let e = |r: Result<CurveTube, TubeError>| r.unwrap_err();
        assert_eq!(e(CurveTube::new(&[], false, hw())).field, "waypoints");
        assert_eq!(e(CurveTube::new(&[v(0.0, 0.0)], false, hw())).field, "waypoints");
        assert_eq!(e(CurveTube::new(&[v(0.0, 0.0), v(1.0, 0.0)], true, hw())).field, "waypoints");
        // Three points with a closing repeat are only two distinct ones.
        let er = e(CurveTube::new(&[v(0.0, 0.0), v(1.0, 0.0), v(0.0, 0.0)], true, hw()));
        assert_eq!(er.field, "waypoints");
        assert!(er.message.contains("at least 3"), "{}", er.message);
        let er = e(CurveTube::new(&[v(0.0, 0.0), v(f64::NAN, 0.0), v(2.0, 0.0)], false, hw()));
        assert_eq!(er.field, "waypoints");
        assert!(er.message.contains("waypoint 1"), "{}", er.message);
        assert_eq!(e(CurveTube::new(&[v(0.0, 0.0), v(f64::INFINITY, 0.0)], false, hw())).field, "waypoints");
        let er = e(CurveTube::new(&[v(0.0, 0.0), v(1.0, 1.0), v(1.0, 1.0), v(2.0, 0.0)], false, hw()));
        assert_eq!(er.field, "waypoints");
        assert!(er.message.contains("duplicate"), "{}", er.message);
        let pts = [v(0.0, 0.0), v(1.0, 0.0)];
        for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(e(CurveTube::new(&pts, false, HalfWidth::Constant(r))).field, "half_width");
        }
        let prof = |k: Vec<(f64, f64)>| e(CurveTube::new(&pts, false, HalfWidth::Profile(k))).field;
        assert_eq!(prof(vec![]), "half_width_profile");
        assert_eq!(prof(vec![(0.0, 1.0), (0.0, 2.0)]), "half_width_profile");
        assert_eq!(prof(vec![(1.0, 1.0), (0.5, 2.0)]), "half_width_profile");
        assert_eq!(prof(vec![(0.0, 1.0), (1.0, 0.0)]), "half_width_profile");
        assert_eq!(prof(vec![(0.0, -1.0)]), "half_width_profile");
        assert_eq!(prof(vec![(f64::NAN, 1.0)]), "half_width_profile");
        assert_eq!(prof(vec![(0.0, f64::INFINITY)]), "half_width_profile");
        // Valid ones.
        assert!(CurveTube::new(&pts, false, HalfWidth::Profile(vec![(0.3, 0.7)])).is_ok());
        assert!(CurveTube::new(&[v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)], true, hw()).is_ok());
        // new() does not run the curvature check.
        assert!(CurveTube::new(&circle(12, 1.0), true, HalfWidth::Constant(3.0)).is_ok());
        assert!(format!("{er}").starts_with("waypoints: "));
    }

    #[test]
    fn profile_is_smooth_and_constant_outside() {
        let knots = vec![(2.0, 0.5), (5.0, 1.0), (6.0, 0.8), (15.0, 0.8), (18.0, 1.2)];
        let t = CurveTube::new(&[v(0.0, 0.0), v(10.0, 0.0), v(20.0, 2.0)], false, HalfWidth::Profile(knots.clone()))
            .unwrap();
        for &(s, r) in &knots {
            assert!((t.half_width(s) - r).abs() < 1e-15);
            // Continuous value and (zero) slope at the knots.
            assert!((t.half_width(s - 1e-9) - r).abs() < 1e-9);
            assert!((t.half_width(s + 1e-9) - r).abs() < 1e-9);
            assert!(t.half_width_derivative(s - 1e-9).abs() < 1e-6);
            assert!(t.half_width_derivative(s + 1e-9).abs() < 1e-6);
        }
        assert_eq!(t.half_width(-3.0), 0.5);
        assert_eq!(t.half_width(0.0), 0.5);
        assert_eq!(t.half_width(100.0), 1.2);
        assert_eq!(t.half_width(10.0), 0.8);
        // Midpoint of a smoothstep, and monotone between knots.
        assert!((t.half_width(3.5) - 0.75).abs() < 1e-12);
        let mut prev = t.half_width(2.0);
        let mut s = 2.0;
        while s < 5.0 {
            s += 1e-3;
            let r = t.half_width(s);
            assert!(r >= prev - 1e-15 && r - prev < 1e-3 * 0.5 * 1.5 / 3.0 + 1e-12);
            prev = r;
        }
        // Derivative is the slope of the value.
        for s in [2.7, 5.4, 16.0] {
            let fd = (t.half_width(s + 1e-6) - t.half_width(s - 1e-6)) / 2e-6;
            assert!((fd - t.half_width_derivative(s)).abs() < 1e-6);
        }
        // project() reports r_t(s(p)).
        let pr = t.project(&v(3.5, 0.2));
        assert!((pr.r_t - t.half_width(pr.s)).abs() < 1e-15);
        assert!((pr.d_t - (pr.r_t - pr.offset.norm())).abs() < 1e-15);
        assert!(pr.s > 3.0 && pr.s < 4.0 && pr.r_t > 0.6 && pr.r_t < 0.9, "{pr:?}");
    }

    #[test]
    fn evaluation_is_continuous_in_s() {
        for t in [paper_sim(), robotarium(), sine_tube()] {
            let l = t.length();
            let h = 1e-4;
            let mut s = -0.2;
            let (mut p, mut tg, mut k) = (t.point(s), t.tangent(s), t.curvature(s));
            while s < l + 0.2 {
                s += h;
                let (p2, tg2, k2) = (t.point(s), t.tangent(s), t.curvature(s));
                assert!(((p2 - p).norm() - h).abs() < 1e-9, "|Δγ| {} at s = {s}", (p2 - p).norm());
                assert!((tg2 - tg).norm() < 5.0 * h, "tangent jump at s = {s}");
                assert!((k2 - k).abs() < 0.05, "curvature jump {k} → {k2} at s = {s}");
                assert!((tg2.norm() - 1.0).abs() < 1e-12);
                assert!((t.normal(s) - v(-tg2.y, tg2.x)).norm() < 1e-15);
                p = p2;
                tg = tg2;
                k = k2;
            }
        }
    }

    #[test]
    fn table_is_dense_and_arc_length() {
        for t in [paper_sim(), robotarium(), sine_tube()] {
            let smp: Vec<_> = t.samples().collect();
            assert_eq!(smp[0].s, 0.0);
            for w in smp.windows(2) {
                let ds = w[1].s - w[0].s;
                assert!(ds > 0.0 && ds <= TABLE_SPACING_MAX + 1e-12);
                // Chord ≈ arc over 1 cm.
                let chord = (w[1].point - w[0].point).norm();
                assert!(ds - chord >= -1e-12 && ds - chord < 1e-6);
            }
            // Waypoints lie on the curve.
            for w in t.waypoints() {
                let pr = t.project(w);
                assert!(pr.offset.norm() < 1e-9, "waypoint {w:?} off the curve by {}", pr.offset.norm());
            }
        }
    }

    #[test]
    fn no_nan_far_away_or_on_the_curve() {
        let tubes = [
            paper_sim(),
            robotarium(),
            sine_tube(),
            CurveTube::new(&circle(12, 5.0), true, HalfWidth::Constant(1.0)).unwrap(),
        ];
        for t in &tubes {
            for far in [30.0, 1e3, 1e6, 1e12, 1e100, 1e300] {
                for (cx, cy) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (0.6, -0.8), (-0.7, 0.7)] {
                    let pr = t.project(&v(cx * far, cy * far));
                    assert_finite(&pr);
                    assert!(pr.d_t < 0.0);
                }
            }
            for smp in t.samples().step_by(7) {
                let pr = t.project(&smp.point);
                assert_finite(&pr);
                assert!(pr.offset.norm() < 1e-9);
                assert!((pr.d_t - t.half_width(pr.s)).abs() < 1e-9);
            }
            let l = t.length();
            for k in 0..333 {
                let s = l * k as f64 / 333.0 + 0.001_234;
                let pr = t.project(&t.point(s));
                assert_finite(&pr);
                assert!(pr.offset.norm() < 1e-9);
            }
            // Degenerate spots: the centre of a circle, points of the medial axis.
            assert_finite(&t.project(&v(0.0, 0.0)));
            assert_finite(&t.project(&v(10.0, 0.0)));
        }
        // Centre of a circle: every point is nearest; the answer is still a foot on the curve.
        let c = &tubes[3];
        let pr = c.project(&v(0.0, 0.0));
        assert!((pr.offset.norm() - 5.0).abs() < 2e-3);
        assert!(pr.offset.norm() <= c.samples().map(|s| s.point.norm()).fold(f64::INFINITY, f64::min) + 1e-12);
    }

    #[test]
    fn projection_is_deterministic_and_clone_is_equal() {
        let t = paper_sim();
        let u = t.clone();
        let mut rng = Lcg(11);
        for _ in 0..200 {
            let p = v(-5.0 + 30.0 * rng.next(), -6.0 + 12.0 * rng.next());
            assert_eq!(t.project(&p), t.project(&p));
            assert_eq!(t.project(&p), u.project(&p));
        }
        let dbg = format!("{t:?}");
        assert!(dbg.len() < 1000 && dbg.contains("length"));
    }

    #[test]
    fn outside_grid_fallback_agrees_with_brute_force() {
        for t in [paper_sim(), robotarium()] {
            let mut rng = Lcg(5);
            for _ in 0..200 {
                let ang = 2.0 * PI * rng.next();
                let rad = 10.0 + 40.0 * rng.next();
                let p = v(rad * ang.cos() + 10.0, rad * ang.sin());
                let pr = t.project(&p);
                let (bd, _) = brute_nearest(&t, &p);
                let dist = pr.offset.norm();
                assert!(dist <= bd + 1e-9, "{dist} > {bd}");
                if (0.0..=t.length()).contains(&pr.s) {
                    assert!(pr.offset.dot(&pr.t_c).abs() < 1e-8 * (1.0 + dist));
                }
            }
        }
    }

    #[test]
    fn builtin_tube_report() {
        let a = paper_sim();
        let (ra, sa) = a.min_curvature_radius();
        println!("paper-sim: L = {:.4} m, min curvature radius {ra:.4} m at s = {sa:.3} m", a.length());
        assert!((20.0..=28.0).contains(&a.length()));
        assert!(ra >= 2.5);
        let b = robotarium();
        let (rb, sb) = b.min_curvature_radius();
        println!("robotarium: L = {:.4} m, min curvature radius {rb:.4} m at s = {sb:.3} m", b.length());
        assert!(rb > 0.3);
    }
}
