//! The projection grid's cell build: which chunks a grid cell must search, refined from
//! super-chunks to chunks to samples (used by the table build, `super`).

use super::*;

/// What the grid build reads: samples, chunks, super-chunks (m), Δs_max and the cell half-diagonal.
pub(super) struct GridSrc<'a> {
    pub(super) xs: &'a [f64],
    pub(super) ys: &'a [f64],
    pub(super) ch_lo: &'a [u32],
    pub(super) ch_hi: &'a [u32],
    pub(super) ch_cx: &'a [f64],
    pub(super) ch_cy: &'a [f64],
    pub(super) ch_r: &'a [f64],
    pub(super) sup: &'a [(f64, f64, f64)],
    pub(super) ds_max: f64,
    pub(super) hc: f64,
}

/// Buffers of a cell's computation (super-chunk distances, candidate chunks).
pub(super) struct CellScratch {
    pub(super) sdist: Vec<f64>,
    pub(super) near: Vec<(f64, u32)>,
    pub(super) keep: Vec<(f64, u32)>,
}

impl GridSrc<'_> {
    /// Appends to `items` the chunks of the cell centred at (cx, cy), sorted by sample distance.
    ///
    /// Upper bound on the nearest-sample distance for any point of the cell, refined from
    /// super-chunks to chunks to samples; a chunk is kept when its lower bound (over the cell, for
    /// every point of its continuous curve piece) is below it.
    #[inline]
    pub(super) fn cell_chunks(&self, cx: f64, cy: f64, scratch: &mut CellScratch, items: &mut Vec<u32>) {
        let mut ub = self.super_bound(cx, cy, &mut scratch.sdist);
        self.near_chunks(cx, cy, &scratch.sdist, &mut ub, &mut scratch.near);
        self.keep_chunks(cx, cy, &scratch.near, &mut ub, &mut scratch.keep);
        let (hc, ds_max) = (self.hc, self.ds_max);
        let keep = &mut scratch.keep;
        keep.retain(|&(dmin, _)| dmin - hc - 0.5 * ds_max - 1e-12 <= ub);
        keep.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        items.extend(keep.iter().map(|k| k.1));
    }

    /// Stores the distances from (cx, cy) to the super-chunk centres; returns their upper bound.
    #[inline]
    fn super_bound(&self, cx: f64, cy: f64, sdist: &mut [f64]) -> f64 {
        let mut ub = f64::INFINITY;
        for (k, s) in self.sup.iter().enumerate() {
            let d = dist(s.0 - cx, s.1 - cy);
            sdist[k] = d;
            ub = ub.min(d + s.2 + self.hc);
        }
        ub
    }

    /// Lists (centre distance, chunk) for the chunks of unpruned super-chunks, tightening ub.
    #[inline]
    fn near_chunks(&self, cx: f64, cy: f64, sdist: &[f64], ub: &mut f64, near: &mut Vec<(f64, u32)>) {
        let nch = self.ch_lo.len();
        let hc = self.hc;
        near.clear();
        for (k, s) in self.sup.iter().enumerate() {
            if sdist[k] - s.2 - hc > *ub {
                continue;
            }
            for c in k * SUPER..((k + 1) * SUPER).min(nch) {
                let d = dist(self.ch_cx[c] - cx, self.ch_cy[c] - cy);
                *ub = ub.min(d + self.ch_r[c] + hc);
                near.push((d, c as u32));
            }
        }
    }

    /// Lists (nearest-sample distance, chunk) for the unpruned chunks of `near`, tightening ub.
    #[inline]
    fn keep_chunks(&self, cx: f64, cy: f64, near: &[(f64, u32)], ub: &mut f64, keep: &mut Vec<(f64, u32)>) {
        let hc = self.hc;
        keep.clear();
        for &(d, c) in near {
            let c = c as usize;
            if d - self.ch_r[c] - hc > *ub {
                continue;
            }
            let dmin = self.chunk_sample_dist(c, cx, cy);
            *ub = ub.min(dmin + hc);
            keep.push((dmin, c as u32));
        }
    }

    /// Distance from (cx, cy) to the nearest sample of chunk c (m).
    #[inline]
    fn chunk_sample_dist(&self, c: usize, cx: f64, cy: f64) -> f64 {
        let mut dmin2 = f64::INFINITY;
        for j in self.ch_lo[c] as usize..=self.ch_hi[c] as usize {
            let (dx, dy) = (self.xs[j] - cx, self.ys[j] - cy);
            dmin2 = dmin2.min(dx * dx + dy * dy);
        }
        dmin2.sqrt()
    }
}
