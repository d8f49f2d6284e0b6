//! Building the tube: the arc-length sample table, the chunks and the projection grid, and the
//! mapping between chord parameter u and arc length s.

use nalgebra::Vector2;

use super::spline::*;
use super::*;

mod grid;
use grid::{CellScratch, GridSrc};

/// The arc-length table before sampling the geometry: chord parameter, arc length and spline
/// segment of every entry, the largest spacing and the total length L (m).
struct ArcTable {
    tab_u: Vec<f64>,
    tab_s: Vec<f64>,
    tab_seg: Vec<u32>,
    ds_max: f64,
    length: f64,
}

/// Geometry sampled at every table entry: position, speed |dγ/du|, unit tangent, left normal and
/// signed curvature.
struct SampledGeometry {
    tab_x: Vec<f64>,
    tab_y: Vec<f64>,
    tab_speed: Vec<f64>,
    tab_t: Vec<Vector2<f64>>,
    tab_n: Vec<Vector2<f64>>,
    tab_k: Vec<f64>,
}

/// Chunks of CHUNK table intervals: inclusive index range and bounding circle (m).
struct Chunks {
    ch_lo: Vec<u32>,
    ch_hi: Vec<u32>,
    ch_cx: Vec<f64>,
    ch_cy: Vec<f64>,
    ch_r: Vec<f64>,
}

impl CurveTube {
    /// Builds the tube through `waypoints` (≥ 2 distinct for open, ≥ 3 for closed).
    ///
    /// Waypoints are in m, in travel order. For a closed tube the last waypoint is joined to the
    /// first; a final waypoint repeating the first one (closer than 1e-9 m) is accepted and
    /// dropped. Consecutive waypoints closer than 1e-9 m are rejected. Half-widths are in m.
    /// Does not check the curvature condition: call [`CurveTube::check_curvature`] for that.
    pub fn new(waypoints: &[Vector2<f64>], closed: bool, half_width: HalfWidth) -> Result<Self, TubeError> {
        let pts = Self::validate_waypoints(waypoints, closed)?;
        Self::validate_half_width(&half_width)?;

        // ---- spline and arc-length table ----
        let segs = build_spline(&pts, closed);
        let mut knots: Vec<f64> = segs.iter().map(|g| g.u0).collect();
        let u_total = segs.last().map(|g| g.u0 + g.h).unwrap_or(0.0);
        knots.push(u_total);
        let ArcTable { tab_u, tab_s, tab_seg, ds_max, length } = Self::arc_table(&segs, u_total);
        let SampledGeometry { tab_x, tab_y, tab_speed, tab_t, tab_n, tab_k } =
            Self::sample_geometry(&segs, &tab_u, &tab_s, &tab_seg, closed)?;

        // ---- chunks, super-chunks, grid ----
        let Chunks { ch_lo, ch_hi, ch_cx, ch_cy, ch_r } = Self::build_chunks(&tab_x, &tab_y, ds_max);
        let nch = ch_lo.len();
        let r_max = Self::max_half_width(&half_width);
        let r_lo = Self::min_half_width_bound(&half_width);
        let sup = Self::build_super(&ch_cx, &ch_cy, &ch_r);
        let grid = Self::build_grid(&tab_x, &tab_y, r_max);
        let n_nodes = tab_u.len();

        Ok(CurveTube {
            waypoints: pts,
            closed,
            half_width,
            r_lo,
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
            windows: (0..nch).map(|_| OnceLock::new()).collect(),
            nodes: (0..n_nodes.div_ceil(CHUNK)).map(|_| OnceLock::new()).collect(),
            grid,
            id: memo::new_id(),
        })
    }

    /// Checks the waypoints (finite, enough, no consecutive duplicates); returns those used.
    fn validate_waypoints(waypoints: &[Vector2<f64>], closed: bool) -> Result<Vec<Vector2<f64>>, TubeError> {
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
        Ok(pts)
    }

    /// Checks the half-width: a finite constant > 0, or a non-empty profile of valid knots.
    fn validate_half_width(half_width: &HalfWidth) -> Result<(), TubeError> {
        match half_width {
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
                    Self::validate_profile_knot(knots, i, s, r)?;
                }
            }
        }
        Ok(())
    }

    /// Checks profile knot i = (s, r): finite s, finite r > 0, s above the previous knot's.
    fn validate_profile_knot(knots: &[(f64, f64)], i: usize, s: f64, r: f64) -> Result<(), TubeError> {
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
        Ok(())
    }

    /// Resamples every spline segment uniformly in arc length (spacing ≤ TABLE_SPACING_MAX).
    fn arc_table(segs: &[Seg], u_total: f64) -> ArcTable {
        let mut tab_u = Vec::new();
        let mut tab_s = Vec::new();
        let mut tab_seg: Vec<u32> = Vec::new();
        let mut ds_max: f64 = 0.0;
        let mut s_acc = 0.0;
        for (i, g) in segs.iter().enumerate() {
            let len = Self::segment_length(g);
            let n = ((len / TABLE_SPACING_MAX - 1e-9).ceil() as usize).max(1);
            let ds = len / n as f64;
            ds_max = ds_max.max(ds);
            tab_u.push(g.u0);
            tab_s.push(s_acc);
            tab_seg.push(i as u32);
            let mut t_prev = 0.0;
            for k in 1..n {
                let t = Self::arc_step(g, t_prev, ds);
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
        let last_seg = (segs.len() - 1) as u32;
        tab_seg.push(last_seg); // unused sentinel (no interval after the last entry)
        ArcTable { tab_u, tab_s, tab_seg, ds_max, length: s_acc }
    }

    /// Arc length of segment g (m), by composite Gauss–Legendre.
    fn segment_length(g: &Seg) -> f64 {
        let pieces = ((g.h / 0.02).ceil() as usize).max(8);
        let w = g.h / pieces as f64;
        (0..pieces).map(|k| g.arc(k as f64 * w, (k + 1) as f64 * w)).sum()
    }

    /// Local parameter t ∈ [t_prev, h] with arc(t_prev, t) = ds, by Newton from the linear guess.
    fn arc_step(g: &Seg, t_prev: f64, ds: f64) -> f64 {
        let mut t = t_prev + ds / g.d1(t_prev).norm().max(1e-300);
        for _ in 0..30 {
            let f = g.arc(t_prev, t) - ds;
            let step = f / g.d1(t).norm().max(1e-300);
            t -= step;
            if step.abs() <= 1e-15 * (1.0 + g.h) {
                break;
            }
        }
        t.clamp(t_prev, g.h)
    }

    /// Evaluates position, tangent, normal and curvature at every table entry; Err where the
    /// spline degenerates (speed ≤ 1e-6 or non-finite). Closed: entry N is made exactly entry 0.
    fn sample_geometry(
        segs: &[Seg],
        tab_u: &[f64],
        tab_s: &[f64],
        tab_seg: &[u32],
        closed: bool,
    ) -> Result<SampledGeometry, TubeError> {
        let ntab = tab_u.len();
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
        Ok(SampledGeometry { tab_x, tab_y, tab_speed, tab_t, tab_n, tab_k })
    }

    /// Splits the table into chunks of CHUNK intervals, each with its bounding circle.
    fn build_chunks(tab_x: &[f64], tab_y: &[f64], ds_max: f64) -> Chunks {
        let nint = tab_x.len() - 1;
        let nch = nint.div_ceil(CHUNK);
        let mut ch_lo = Vec::with_capacity(nch);
        let mut ch_hi = Vec::with_capacity(nch);
        let mut ch_cx = Vec::with_capacity(nch);
        let mut ch_cy = Vec::with_capacity(nch);
        let mut ch_r = Vec::with_capacity(nch);
        for c in 0..nch {
            let lo = c * CHUNK;
            let hi = ((c + 1) * CHUNK).min(nint);
            let (cx, cy, r) = Self::chunk_circle(tab_x, tab_y, lo, hi);
            // Every curve point lies within arc length Δs/2 of a sample.
            ch_lo.push(lo as u32);
            ch_hi.push(hi as u32);
            ch_cx.push(cx);
            ch_cy.push(cy);
            ch_r.push(r + 0.5 * ds_max + 1e-12);
        }
        Chunks { ch_lo, ch_hi, ch_cx, ch_cy, ch_r }
    }

    /// Circle (centre of the bounding box, radius) around samples lo..=hi (m).
    fn chunk_circle(tab_x: &[f64], tab_y: &[f64], lo: usize, hi: usize) -> (f64, f64, f64) {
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
        (cx, cy, r)
    }

    /// Largest half-width (m): the constant, or the largest profile knot value.
    /// A lower bound of every half-width the profile evaluates to, rounding included (m): the
    /// least knot, less 8 ulp-widths of the largest (the smoothstep between two knots stays
    /// between them up to a few roundings; outside the knots the profile is constant).
    fn min_half_width_bound(half_width: &HalfWidth) -> f64 {
        match half_width {
            HalfWidth::Constant(r) => *r,
            HalfWidth::Profile(k) => {
                let lo = k.iter().map(|k| k.1).fold(f64::INFINITY, f64::min);
                lo - 8.0 * f64::EPSILON * Self::max_half_width(half_width)
            }
        }
    }

    fn max_half_width(half_width: &HalfWidth) -> f64 {
        match half_width {
            HalfWidth::Constant(r) => *r,
            HalfWidth::Profile(k) => k.iter().map(|k| k.1).fold(0.0, f64::max),
        }
    }

    /// Super-chunks: SUPER consecutive chunks with a bounding circle (centre x, y, radius, m).
    pub(super) fn build_super(ch_cx: &[f64], ch_cy: &[f64], ch_r: &[f64]) -> Vec<(f64, f64, f64)> {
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

    /// Uniform grid over the curve's bounding box grown by 2·r_max + 1 m, every cell still empty:
    /// [`CurveTube::cell_items`] fills a cell when a point first falls into it.
    fn build_grid(xs: &[f64], ys: &[f64], r_max: f64) -> Grid {
        let (x0, y0, cs, nx, ny) = Self::grid_frame(xs, ys, r_max);
        let cells = (0..nx * ny).map(|_| OnceLock::new()).collect();
        Grid { x0, y0, cs, inv_cs: 1.0 / cs, nx, ny, cells }
    }

    /// The chunks of grid cell `cell` that can hold the nearest sample (or the nearest curve
    /// point) of any point in it, sorted by distance from the cell centre; computed on first use.
    #[inline]
    pub(super) fn cell_items(&self, cell: usize) -> &[u32] {
        &self.cell(cell).items
    }

    /// Grid cell `cell`, computed on first use.
    #[inline]
    pub(super) fn cell(&self, cell: usize) -> &Cell {
        self.grid.cells[cell].get_or_init(|| self.compute_cell(cell))
    }

    /// The list of [`CurveTube::cell_items`] for `cell`, computed from the samples and chunks,
    /// and the sample nearest to the cell's centre.
    fn compute_cell(&self, cell: usize) -> Cell {
        let g = &self.grid;
        let (ix, iy) = (cell % g.nx, cell / g.nx);
        let cx = g.x0 + (ix as f64 + 0.5) * g.cs;
        let cy = g.y0 + (iy as f64 + 0.5) * g.cs;
        let src = GridSrc {
            xs: &self.tab_x,
            ys: &self.tab_y,
            ch_lo: &self.ch_lo,
            ch_hi: &self.ch_hi,
            ch_cx: &self.ch_cx,
            ch_cy: &self.ch_cy,
            ch_r: &self.ch_r,
            sup: &self.sup,
            ds_max: self.ds_max,
            hc: g.cs * std::f64::consts::FRAC_1_SQRT_2, // half-diagonal of a cell
        };
        let mut scratch = CellScratch { sdist: vec![0.0f64; self.sup.len()], near: Vec::new(), keep: Vec::new() };
        let mut items = Vec::new();
        src.cell_chunks(cx, cy, &mut scratch, &mut items);
        // The first chunk holds the sample nearest to the centre (sorted by that distance).
        let near = items.first().map_or(0, |&c| {
            let c = c as usize;
            let d2 = |j: &usize| (self.tab_x[*j] - cx).powi(2) + (self.tab_y[*j] - cy).powi(2);
            (self.ch_lo[c] as usize..=self.ch_hi[c] as usize).min_by(|a, b| d2(a).total_cmp(&d2(b))).unwrap_or(0)
        });
        Cell { items: items.into_boxed_slice(), near: near as u32, start: AtomicU32::new(near as u32) }
    }

    /// Number of grid cells computed so far (tests: the grid is filled lazily).
    #[cfg(test)]
    pub(super) fn cells_computed(&self) -> usize {
        self.grid.cells.iter().filter(|c| c.get().is_some()).count()
    }

    /// Grid origin, cell size and cell counts (x0, y0, cs, nx, ny) with at most GRID_MAX_CELLS cells.
    fn grid_frame(xs: &[f64], ys: &[f64], r_max: f64) -> (f64, f64, f64, usize, usize) {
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
        (x0, y0, cs, nx, ny)
    }

    // ------------------------------------------------------------------ spline evaluation

    /// Segment index holding chord parameter u ∈ [0, U] (clamped).
    #[inline]
    pub(super) fn seg_of_u(&self, u: f64) -> usize {
        let n = self.segs.len();
        let i = self.knots[1..n].partition_point(|&k| k <= u);
        i.min(n - 1)
    }

    /// Wraps u into [0, U] for a closed tube.
    #[inline]
    pub(super) fn wrap_u(&self, u: f64) -> f64 {
        if self.closed && !(0.0..=self.u_total).contains(&u) {
            u.rem_euclid(self.u_total)
        } else {
            u
        }
    }

    /// γ(u), γ'(u), γ''(u) (derivatives with respect to the chord parameter).
    #[inline]
    pub(super) fn eval_u(&self, u: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let u = self.wrap_u(u);
        let g = &self.segs[self.seg_of_u(u)];
        let t = u - g.u0;
        (g.pos(t), g.d1(t), g.d2(t))
    }

    /// Like [`Self::eval_u`], trying spline segment `hint` first.
    #[inline]
    pub(super) fn eval_u_hint(&self, u: f64, hint: usize) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let u = self.wrap_u(u);
        let h = &self.segs[hint];
        let g = if u >= h.u0 && u <= h.u0 + h.h { h } else { &self.segs[self.seg_of_u(u)] };
        let t = u - g.u0;
        (g.pos(t), g.d1(t), g.d2(t))
    }

    /// s(u) for u ∈ [0, U] near table entry k (tries the intervals next to k first).
    pub(super) fn s_of_u_hint(&self, u: f64, k: usize) -> f64 {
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
    pub(super) fn interval_of_u(&self, u: f64) -> usize {
        let n = self.tab_u.len();
        self.tab_u.partition_point(|&x| x <= u).saturating_sub(1).min(n - 2)
    }

    /// Arc length s(u), u ∈ [0, U].
    pub(super) fn s_of_u(&self, u: f64) -> f64 {
        let j = self.interval_of_u(u);
        let g = &self.segs[self.tab_seg[j] as usize];
        self.tab_s[j] + g.arc(self.tab_u[j] - g.u0, u - g.u0)
    }

    /// Chord parameter u(s) for s ∈ [0, L] (exact inverse of s(u), Newton on the quadrature).
    pub(super) fn u_of_s(&self, s: f64) -> f64 {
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
    pub(super) fn wrap_s(&self, s: f64) -> f64 {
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
}
