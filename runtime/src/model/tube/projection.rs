//! Projection of a point to the nearest point of the (extended) curve: grid lookup, chunk scan,
//! Newton refinement on the spline, straight extensions.

use nalgebra::Vector2;

use super::*;

/// The discrete local minima of the squared sample distance met during one scan.
pub(super) struct Minima {
    pub(super) idx: [usize; MAX_MINIMA],
    pub(super) f: [f64; MAX_MINIMA],
    pub(super) n: usize,
}

impl Minima {
    pub(super) fn push(&mut self, j: usize, f: f64) {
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

/// γ(u) and γ'(u) as evaluated at chord parameter u (spline segment hint of the table entry).
#[derive(Clone, Copy)]
pub(super) struct Eval {
    u: f64,
    q: Vector2<f64>,
    d1: Vector2<f64>,
}

/// γ, γ', γ'' as [`CurveTube::eval_u_hint`] gives them.
type Ev3 = (Vector2<f64>, Vector2<f64>, Vector2<f64>);

/// What the refinement of table entry k evaluates whatever the point: the spline at both ends
/// of its bracket and at its start u_k, with k's segment hint. A pure function of the tube and
/// k, kept so that a refinement does not evaluate them again: the very same bits.
#[derive(Clone, Copy)]
pub(super) struct NodeEvals {
    a: Ev3,
    b: Ev3,
    k: Ev3,
}

/// Result of the nearest-point search.
pub(super) enum Foot {
    /// On the spline at chord parameter u (wrapped into [0, U] for a closed tube), near table
    /// entry k, with γ(u), γ'(u) when already evaluated at this very u.
    Curve(f64, usize, Option<Eval>),
    /// On a straight extension of an open tube, at arc length s.
    Ray(f64),
}

impl CurveTube {
    // ------------------------------------------------------------------ projection

    /// Squared distance from p to table sample j, with the closed wrap / open ends (∞).
    #[inline]
    pub(super) fn f_at(&self, p: &Vector2<f64>, j: isize) -> f64 {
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
    ///
    /// A chunk away from the table's ends takes a branch-free path: the squared distances of its
    /// samples and of their two outer neighbours first, then the same tests in the same order
    /// as [`Self::scan_chunk_edge`] (the same values, pushes and updates, bit for bit).
    #[inline]
    fn scan_chunk(&self, p: &Vector2<f64>, c: usize, best_f: &mut f64, mins: &mut Minima) {
        let lo = self.ch_lo[c] as usize;
        let hi = self.ch_hi[c] as usize;
        if lo == 0 || hi + 1 >= self.tab_x.len() {
            return self.scan_chunk_edge(p, c, best_f, mins);
        }
        let (xs, ys) = (&self.tab_x[lo - 1..=hi + 1], &self.tab_y[lo - 1..=hi + 1]);
        let mut f = [0.0f64; CHUNK + 3];
        for ((fi, x), y) in f.iter_mut().zip(xs).zip(ys) {
            let (dx, dy) = (x - p.x, y - p.y);
            *fi = dx * dx + dy * dy;
        }
        for i in 1..xs.len() - 1 {
            let cur = f[i];
            if cur <= f[i - 1] && cur <= f[i + 1] {
                mins.push(lo + i - 1, cur);
            }
            if cur < *best_f {
                *best_f = cur;
            }
        }
    }

    /// [`Self::scan_chunk`] for a chunk at an end of the table (wrap or open end).
    fn scan_chunk_edge(&self, p: &Vector2<f64>, c: usize, best_f: &mut f64, mins: &mut Minima) {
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

    /// The bracket [a, b] = [u_{k−1}, u_{k+1}] of the refinement of table entry k (wrapping or
    /// clamped at the ends) and its spline segment hint.
    #[inline]
    fn bracket(&self, k: usize) -> (f64, f64, usize) {
        let last = self.tab_u.len() - 1;
        let a = if k > 0 {
            self.tab_u[k - 1]
        } else if self.closed {
            self.tab_u[last - 1] - self.u_total
        } else {
            0.0
        };
        let b = if k < last { self.tab_u[k + 1] } else { self.u_total };
        (a, b, self.tab_seg[k.min(last - 1)] as usize)
    }

    /// The evaluations [`Self::refine`] of entry k makes whatever the point, computed for the
    /// CHUNK entries of k's group on first use.
    #[inline]
    fn node_evals(&self, k: usize) -> &NodeEvals {
        let group = self.nodes[k / CHUNK].get_or_init(|| {
            Box::new(std::array::from_fn(|i| {
                let k = ((k / CHUNK) * CHUNK + i).min(self.tab_u.len() - 1);
                let (a, b, hint) = self.bracket(k);
                NodeEvals {
                    a: self.eval_u_hint(a, hint),
                    b: self.eval_u_hint(b, hint),
                    k: self.eval_u_hint(self.tab_u[k], hint),
                }
            }))
        });
        &group[k % CHUNK]
    }

    /// Minimises ‖γ(u) − p‖² around table sample k, on [u_{k−1}, u_{k+1}], by a safeguarded
    /// Newton iteration on g(u) = (γ(u) − p)·γ'(u). Returns (u, squared distance, γ(u) and γ'(u)
    /// when the iteration evaluated them at that very u); u may lie slightly outside [0, U] for a
    /// closed tube (wrap it). The evaluations at a, b and u_k come from [`Self::node_evals`].
    fn refine(&self, p: &Vector2<f64>, k: usize) -> (f64, f64, Option<Eval>) {
        let (a, b, hint) = self.bracket(k);
        let g_of = |(q, d1, d2): Ev3| {
            let r = q - p;
            (r.dot(&d1), d1.dot(&d1) + r.dot(&d2), r.dot(&r))
        };
        let gfun = |u: f64| g_of(self.eval_u_hint(u, hint));
        let nodes = self.node_evals(k);
        let uk = self.tab_u[k];
        let (ga, _, fa) = g_of(nodes.a);
        let (gb, _, fb) = g_of(nodes.b);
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
            return (best.0, best.1, None);
        }
        let (mut lo, mut hi) = (a, b);
        let at_uk = uk > a && uk < b;
        let mut u = if at_uk { uk } else { 0.5 * (a + b) };
        for i in 0..80 {
            let (g, dg, _) = if i == 0 && at_uk { g_of(nodes.k) } else { gfun(u) };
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
        let (q, d1, _) = self.eval_u_hint(u, hint);
        let r = q - p;
        (u, r.dot(&r), Some(Eval { u, q, d1 }))
    }

    /// Nearest point of the (extended) curve to p: through the certified fast path when
    /// `try_fast` and it certifies ([`super::fast`]), else by the full scan; the same bits
    /// either way.
    fn nearest(&self, p: &Vector2<f64>, try_fast: bool) -> Foot {
        let cell = self.grid_cell(p);
        let fast = if try_fast { cell.and_then(|c| self.nearest_fast(p, c)) } else { None };
        let (foot, foot_f) = fast.unwrap_or_else(|| {
            let mut best_f = f64::INFINITY;
            let mut mins = Minima { idx: [0; MAX_MINIMA], f: [0.0; MAX_MINIMA], n: 0 };
            match cell {
                Some(cell) => self.scan_cell(p, cell, &mut best_f, &mut mins),
                None => self.scan_all_chunks(p, &mut best_f, &mut mins),
            }
            self.refine_minima(p, best_f, &mins)
        });
        if self.closed {
            foot
        } else {
            self.extension_foot(p, foot, foot_f)
        }
    }

    /// Index of the grid cell holding p, None when p is outside the grid.
    #[inline]
    pub(super) fn grid_cell(&self, p: &Vector2<f64>) -> Option<usize> {
        let gx = (p.x - self.grid.x0) * self.grid.inv_cs;
        let gy = (p.y - self.grid.y0) * self.grid.inv_cs;
        if gx >= 0.0 && gy >= 0.0 && gx < self.grid.nx as f64 && gy < self.grid.ny as f64 {
            Some(gy as usize * self.grid.nx + gx as usize)
        } else {
            None
        }
    }

    /// Scans the candidate chunks of grid cell `cell`, skipping those beyond the best sample so far.
    #[inline]
    fn scan_cell(&self, p: &Vector2<f64>, cell: usize, best_f: &mut f64, mins: &mut Minima) {
        let mut best_d = f64::INFINITY;
        for &c in self.cell_items(cell) {
            let c = c as usize;
            let (dx, dy) = (self.ch_cx[c] - p.x, self.ch_cy[c] - p.y);
            let lim = best_d + self.ch_r[c];
            if dx * dx + dy * dy > lim * lim {
                continue;
            }
            let before = *best_f;
            self.scan_chunk(p, c, best_f, mins);
            if *best_f < before {
                best_d = best_f.sqrt();
            }
        }
    }

    /// Outside the grid: scan of all chunks, pruned through the super-chunks.
    #[inline]
    fn scan_all_chunks(&self, p: &Vector2<f64>, best_f: &mut f64, mins: &mut Minima) {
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
                self.scan_chunk(p, c, best_f, mins);
            }
        }
    }

    /// Refines every discrete local minimum that can hold the global one; returns the best foot
    /// on the spline (u wrapped and clamped into [0, U]) and its squared distance.
    #[inline]
    pub(super) fn refine_minima(&self, p: &Vector2<f64>, best_f: f64, mins: &Minima) -> (Foot, f64) {
        let thr = best_f.sqrt() + self.ds_max;
        let thr2 = thr * thr;
        let mut foot = Foot::Curve(0.0, 0, None);
        let mut foot_f = f64::INFINITY;
        let mut have = false;
        for k in 0..mins.n {
            if mins.f[k] > thr2 {
                continue;
            }
            let (u, f, e) = self.refine(p, mins.idx[k]);
            if !have || f < foot_f {
                have = true;
                foot_f = f;
                foot = Foot::Curve(u, mins.idx[k], e);
            }
        }
        if let Foot::Curve(u, k, e) = foot {
            let w = self.wrap_u(u).clamp(0.0, self.u_total);
            // The evaluation is reused only for the very same bits of u.
            foot = Foot::Curve(w, k, e.filter(|e| e.u.to_bits() == w.to_bits()));
        }
        (foot, foot_f)
    }

    /// Open tube: the foot on a straight end extension when strictly nearer than `foot`, else `foot`.
    #[inline]
    fn extension_foot(&self, p: &Vector2<f64>, mut foot: Foot, mut foot_f: f64) -> Foot {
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
        foot
    }

    /// Cross-section through p.
    ///
    /// s is the arc length of the nearest point of the curve (including the straight extensions
    /// of an open tube, so s < 0 before the start and s > L after the end; s ∈ [0, L) closed).
    /// All lengths in m.
    pub fn project(&self, p: &Vector2<f64>) -> Projection {
        super::memo::project(self.id, p, || self.project_uncached(p))
    }

    /// [`CurveTube::project`] without the memo.
    pub fn project_uncached(&self, p: &Vector2<f64>) -> Projection {
        self.project_with(p, true)
    }

    /// [`CurveTube::project_uncached`] by the full scan only (tests: the fast path's reference).
    #[cfg(test)]
    pub(super) fn project_full_scan(&self, p: &Vector2<f64>) -> Projection {
        self.project_with(p, false)
    }

    /// The cross-section through p, trying the fast path if `try_fast`.
    #[inline]
    fn project_with(&self, p: &Vector2<f64>, try_fast: bool) -> Projection {
        let (s, m, t_c) = match self.nearest(p, try_fast) {
            Foot::Curve(u, k, e) => {
                let last = self.tab_u.len() - 1;
                let (m, d1) = match e {
                    Some(e) => (e.q, e.d1),
                    None => {
                        let (m, d1, _) = self.eval_u_hint(u, self.tab_seg[k.min(last - 1)] as usize);
                        (m, d1)
                    }
                };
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
}
