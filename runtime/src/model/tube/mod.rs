//! Curve virtual tube (docs/MODEL.md §3): a smooth generating curve γ(s) through waypoints (arc length s),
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
//! `project(p)` finds the nearest point of the (extended) curve: a uniform grid (each cell's
//! list computed the first time a point falls into it, then kept) maps each cell to the few table chunks (8 table intervals, with a bounding circle) that may hold the nearest
//! sample of any point of the cell; those are scanned (pruned by their bounding circles), every
//! discrete local minimum within Δs of the best sample is refined by a safeguarded Newton
//! iteration on the continuous spline (foot of the perpendicular, to ~1e-12 m), and for an open
//! tube the two straight extensions are tested analytically. Points outside the grid (more than
//! 2·r_max + 1 m beyond the curve's bounding box) fall back to a scan of all chunks pruned through
//! bounding circles of 16-chunk groups (slower, still exact). Most points inside the grid skip
//! the scan through a certified fast path with the very same result ([`fast`]). `project` is a
//! pure function of
//! `&self` and p: the lazily filled grid cells and the per-thread memo ([`memo`]) only keep
//! values that are pure functions of the tube (and of p), so they change no bit of a result;
//! no randomness, no threads.
//!
//! [`CertifiedSkips`] answers the per-step questions of the world (has a robot passed?) and the
//! metrics (is d_t > r_s?) from the foot of each robot's last projection when a certificate
//! proves the projection's answer, and projects otherwise (`cert.rs`).

use nalgebra::Vector2;
use std::fmt;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
use std::sync::OnceLock;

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
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct TubeError {
    /// Which input is wrong: "waypoints", "half_width", "half_width_profile".
    pub field: &'static str,
    pub message: String,
}

/// The cross-section through a point p (docs/MODEL.md §3).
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

mod cert;
mod fast;
mod memo;
mod projection;
mod spline;
mod table;
#[cfg(test)]
mod tests;

pub use cert::CertifiedSkips;
use spline::profile_eval;
use spline::Seg;

/// Uniform grid: cell → candidate chunks (sorted by distance from the cell centre).
///
/// A cell's list is computed the first time a point falls into it ([`CurveTube::cell_items`]):
/// it is a pure function of the tube and the cell, so when it is computed changes no result,
/// and a process that projects few points (an agent, a validation) builds few cells.
#[derive(Clone)]
struct Grid {
    x0: f64,
    y0: f64,
    /// Cell size (m) and its inverse.
    cs: f64,
    inv_cs: f64,
    nx: usize,
    ny: usize,
    /// Row-major, nx · ny cells.
    cells: Vec<OnceLock<Cell>>,
}

/// One grid cell: its candidate chunks, the table sample nearest to its centre, and where the
/// certified fast path of [`CurveTube::project`] starts its next descent in this cell ([`fast`]):
/// the foot sample of the cell's last descent, at first `near`. That start is only a warm
/// start: the certificate proves the sample the descent ends at is the one the full scan would
/// refine whatever the descent started from, so it changes no bit of a result (a point far from
/// the cell's last one takes a longer descent, or the full scan).
struct Cell {
    items: Box<[u32]>,
    near: u32,
    start: AtomicU32,
}

impl Clone for Cell {
    fn clone(&self) -> Self {
        Cell { items: self.items.clone(), near: self.near, start: AtomicU32::new(self.start.load(Relaxed)) }
    }
}

/// A curve virtual tube.
#[derive(Clone)]
pub struct CurveTube {
    /// Waypoints actually used (a closing repeat of the first one dropped) (m).
    waypoints: Vec<Vector2<f64>>,
    closed: bool,
    half_width: HalfWidth,
    /// A lower bound of every half-width [`CurveTube::half_width`] returns, rounding included
    /// (m; [`cert`]).
    r_lo: f64,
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
    /// Per chunk, computed on first use: the certificates of its arc windows ([`fast`]).
    windows: Vec<OnceLock<fast::Windows>>,
    /// Per group of CHUNK table entries, computed on first use: the spline evaluations the
    /// refinement of each entry makes whatever the point ([`projection::NodeEvals`]).
    nodes: Vec<OnceLock<Box<[projection::NodeEvals; CHUNK]>>>,
    /// Identity for the projection memo ([`memo`]).
    id: u64,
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

impl CurveTube {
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
