//! The certified fast path of [`CurveTube::project`]: a descent along the table from where the
//! grid cell's last descent ended (at first the cell's sample nearest to its centre: a robot's
//! next point is a step from its last, so the descent is mostly zero or one sample), and a
//! certificate that the full scan would refine this very sample and nothing else. When the certificate holds the result is the full scan's bit
//! for bit (the same `refine` of the same sample, the same extension test); when it does not,
//! the full scan runs.
//!
//! Why it is exact. The full scan refines every discrete local minimum j of the squared sample
//! distance f_j = |γ_j − p|² (f_j ≤ both neighbours) that it meets with f_j ≤ thr², thr =
//! √F* + Δs_max, F* the smallest f_j of the whole table. The descent ends at a sample j1 with
//! f_j1 strictly below both neighbours (wherever it started: the argument below uses nothing
//! but j1, so the warm start changes which points certify, never a result). A window of chunks around j1's chunk c (arc length at
//! most A from any sample of c) certifies that j1 is the only such minimum in the whole table:
//! - inside the window every point of the curve is within d1 + A of p (d1 = √f_j1); where
//!   |κ|·(d1 + A) < 1, f(s) = |γ(s) − p|² is strictly convex in arc length (its second
//!   derivative 2(1 + κ (γ − p)·n) is positive), so the window's samples fall strictly towards
//!   j1 and rise after it: j1 is their only
//!   discrete local minimum, the smallest of them, and a window end is no minimum either (its
//!   inner neighbour is smaller);
//! - outside the window every sample is at least C − d1 from p, C the clearance between the
//!   chunk's curve and every chunk outside the window (bounding circles); when C − d1 > thr
//!   none of them is within thr, so F* = f_j1 and no other minimum qualifies.
//!
//! The convexity test asks |κ|·(d1 + A) < 0.99, so the sampled f_j differ by far more than
//! rounding wherever they are not at the bottom. |κ| over a window is the largest sampled |κ| × 1.25 (the curvature of a C² spline varies by
//! far less than that between samples 1 cm apart); margins of 1e-9 m cover rounding. A closed
//! tube's window never wraps over the seam (the seam's neighbourhood takes the full scan).

use nalgebra::Vector2;

use super::projection::{Foot, Minima};
use super::*;

/// Half-widths of the arc windows tried, in chunks on each side of the chunk.
const WINDOW_CHUNKS: [usize; 6] = [32, 16, 8, 4, 2, 1];
/// Safety factor on the largest sampled |κ| of a window.
const KAPPA_FACTOR: f64 = 1.25;
/// Most steps of the descent before giving up (then the full scan runs).
const MAX_DESCENT: usize = 64;

/// One window's certificate: curvature bound K (1/m), arc reach A (m) and clearance C (m);
/// K = ∞ for a window that does not exist (wraps a closed tube's seam).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Window {
    kappa: f64,
    reach: f64,
    clear: f64,
}

/// The certificates of a chunk's windows, in the order of [`WINDOW_CHUNKS`].
pub(super) type Windows = [Window; WINDOW_CHUNKS.len()];

impl CurveTube {
    /// The nearest-point search through the certified fast path, None when it cannot certify.
    #[inline]
    pub(super) fn nearest_fast(&self, p: &Vector2<f64>, cell: usize) -> Option<(Foot, f64)> {
        // Warm start: from where the cell's last descent ended (a relaxed hint; any sample is a
        // valid start, and the certificate below does not depend on it).
        let start = &self.cell(cell).start;
        let (j1, f1) = self.descend(p, start.load(Relaxed) as usize)?;
        start.store(j1 as u32, Relaxed);
        let c = (j1 / CHUNK).min(self.ch_lo.len() - 1);
        let d1 = f1.sqrt();
        let thr = d1 + self.ds_max;
        let ws = self.windows[c].get_or_init(|| self.chunk_windows(c));
        let ok = ws.iter().any(|w| w.kappa * (d1 + w.reach) < 0.99 && w.clear - d1 > thr + 1e-9 * (1.0 + thr));
        if !ok {
            return None;
        }
        let mut mins = Minima { idx: [0; MAX_MINIMA], f: [0.0; MAX_MINIMA], n: 0 };
        mins.push(j1, f1);
        Some(self.refine_minima(p, f1, &mins))
    }

    /// From sample j0, steps to the smaller neighbour while it is strictly smaller; returns the
    /// sample j1 strictly below both neighbours and f_j1. None on a tie, at a closed tube's seam,
    /// or after [`MAX_DESCENT`] steps.
    ///
    /// A step keeps the two values it already has (the sample it leaves becomes the neighbour
    /// behind) and computes only the new one ahead: the same values, the same decisions.
    #[inline]
    fn descend(&self, p: &Vector2<f64>, j0: usize) -> Option<(usize, f64)> {
        let n = self.tab_x.len(); // N + 1
        let mut j = j0;
        let f_at = |j: usize, d: isize| self.f_at(p, j as isize + d);
        let (mut fl, mut f, mut fr) = (f_at(j, -1), f_at(j, 0), f_at(j, 1));
        for _ in 0..MAX_DESCENT {
            if self.closed && (j == 0 || j + 2 >= n) {
                return None;
            }
            if f < fl && f < fr {
                return Some((j, f));
            }
            if fl == f || fr == f || fl == fr {
                return None;
            }
            if fl < fr {
                j -= 1;
                (fr, f, fl) = (f, fl, f_at(j, -1));
            } else {
                j += 1;
                (fl, f, fr) = (f, fr, f_at(j, 1));
            }
        }
        None
    }

    /// The certificates of chunk c's windows: one pass over the other chunks gives every
    /// window's clearance (each window's minimum over the very chunks outside it, in the same
    /// order, as a window computed alone takes it).
    fn chunk_windows(&self, c: usize) -> Windows {
        let nch = self.ch_lo.len();
        let span = WINDOW_CHUNKS.map(|w| (c.saturating_sub(w), (c + w).min(nch - 1)));
        let mut clear = [f64::INFINITY; WINDOW_CHUNKS.len()];
        for e in 0..nch {
            let d = self.chunk_clearance(c, e);
            for (m, &(c0, c1)) in clear.iter_mut().zip(&span) {
                if e < c0 || e > c1 {
                    *m = m.min(d);
                }
            }
        }
        std::array::from_fn(|k| self.window_of(c, WINDOW_CHUNKS[k], clear[k]))
    }

    /// Clearance between the bounding circles of chunks c and e (m).
    #[inline]
    fn chunk_clearance(&self, c: usize, e: usize) -> f64 {
        dist(self.ch_cx[e] - self.ch_cx[c], self.ch_cy[e] - self.ch_cy[c]) - self.ch_r[e] - self.ch_r[c]
    }

    /// The certificate of the window of `w` chunks on each side of chunk c, whose clearance
    /// (the least [`Self::chunk_clearance`] to a chunk outside it) is `clear`.
    fn window_of(&self, c: usize, w: usize, clear: f64) -> Window {
        let nch = self.ch_lo.len();
        if self.closed && (c < w || c + w >= nch) {
            return Window { kappa: f64::INFINITY, reach: 0.0, clear: 0.0 };
        }
        let (c0, c1) = (c.saturating_sub(w), (c + w).min(nch - 1));
        let (j0, j1) = (self.ch_lo[c0] as usize, self.ch_hi[c1] as usize);
        let kmax = (j0..=j1).map(|j| self.tab_k[j].abs()).fold(0.0, f64::max);
        let (lo, hi) = (self.ch_lo[c] as usize, self.ch_hi[c] as usize);
        let reach = (self.tab_s[j1] - self.tab_s[lo]).max(self.tab_s[hi] - self.tab_s[j0]);
        Window { kappa: KAPPA_FACTOR * kmax + 1e-12, reach: reach + 1e-9, clear: clear - 1e-9 }
    }

    /// Tests: does [`Self::chunk_windows`] give, for every chunk, the very bits of each window
    /// computed alone?
    #[cfg(test)]
    pub(super) fn windows_match_one_by_one(&self) -> bool {
        let bits = |w: &Window| [w.kappa.to_bits(), w.reach.to_bits(), w.clear.to_bits()];
        (0..self.ch_lo.len()).all(|c| {
            let ws = self.chunk_windows(c);
            WINDOW_CHUNKS.iter().zip(&ws).all(|(&w, got)| bits(got) == bits(&self.chunk_window_alone(c, w)))
        })
    }

    /// The certificate of one window computed alone (tests: the reference of
    /// [`Self::chunk_windows`]).
    #[cfg(test)]
    fn chunk_window_alone(&self, c: usize, w: usize) -> Window {
        let nch = self.ch_lo.len();
        let (c0, c1) = (c.saturating_sub(w), (c + w).min(nch - 1));
        let clear =
            (0..nch).filter(|&e| e < c0 || e > c1).map(|e| self.chunk_clearance(c, e)).fold(f64::INFINITY, f64::min);
        self.window_of(c, w, clear)
    }
}
