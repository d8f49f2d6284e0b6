//! Relative sensing (docs/MODEL.md §2, the paper's Assumption 1) as a pure function: for robot i, every
//! other active robot j within the detection radius r_d, with the exact relative position
//! p̃_ij = p_i − p_j and velocity ṽ_ij = v_i − v_j (world frame), no identity of j, nearest first,
//! capped at [`NEIGHBOR_CAPACITY`] with the number left out reported.
//!
//! [`task::Sensor`] owns the per-sample policy (which samples, faults, placeholders, stamping);
//! [`node`] runs it in the `relative_sensor` process over iceoryx2.

#[cfg(feature = "ipc")]
pub mod node;
pub mod task;

use swarm_runtime::model::faults::SensorFaults;
use swarm_runtime::wire::msg::{NeighborRel, Neighbors, RobotTruth, FLAG_ACTIVE, NEIGHBOR_CAPACITY};

/// Robot i's neighbour sample at time `t_ns` under the sensor faults (dropout, delay, noise):
/// `false` if nothing is delivered (dropped, or `t_ns` is before the delay); else `out` is filled
/// from the delayed
/// truth (`faults.source()`, or `truth` without a delay) with the extra noise added. Call
/// `faults.push_truth(t_ns, truth)` first for this time, and `near.index(..)` of the table sensed
/// (`faults.source()`, or `truth`). `truth` is the current truth (whose active flags say which
/// robots count). The process and `swarm sim` both call this.
#[allow(clippy::too_many_arguments)]
pub fn sense_faulty(
    faults: &mut SensorFaults,
    truth: &[RobotTruth],
    near: &Near,
    i: usize,
    t_ns: u64,
    r_d: f64,
    scratch: &mut Vec<(f64, usize)>,
    out: &mut Neighbors,
) -> bool {
    let active = truth[i].active & FLAG_ACTIVE != 0;
    if t_ns < faults.delay_ns() {
        // nothing is old enough yet
        return false;
    }
    if faults.dropped(i, t_ns, active) {
        return false;
    }
    match faults.source() {
        Some(old) => sense_near(old, near, i, r_d, scratch, out),
        None => sense_near(truth, near, i, r_d, scratch, out),
    }
    faults.perturb(i, t_ns, active, out);
    true
}

/// Fills `out` (count, truncated, table; not the header) with robot i's neighbour set.
/// `scratch` is reused between calls to avoid allocation in the sensing loop.
/// An inactive robot i senses nothing. This is the rule's definition: it looks at every other
/// robot (O(M) per robot); [`sense_near`] gives the same result, bit for bit, looking only at
/// the robots near i along one axis.
pub fn sense(truth: &[RobotTruth], i: usize, r_d: f64, scratch: &mut Vec<(f64, usize)>, out: &mut Neighbors) {
    scratch.clear();
    let me = &truth[i];
    if me.active & FLAG_ACTIVE != 0 {
        for (j, other) in truth.iter().enumerate() {
            if j != i {
                consider(me, other, j, r_d, scratch);
            }
        }
    }
    fill(truth, me, scratch, out);
}

/// Robot j (`other`) into `scratch` if it is active and within r_d of `me`: the squared
/// distance exactly as the rule computes it.
#[inline]
fn consider(me: &RobotTruth, other: &RobotTruth, j: usize, r_d: f64, scratch: &mut Vec<(f64, usize)>) {
    if other.active & FLAG_ACTIVE == 0 {
        return;
    }
    let dx = me.p[0] - other.p[0];
    let dy = me.p[1] - other.p[1];
    let d2 = dx * dx + dy * dy;
    if d2 <= r_d * r_d {
        scratch.push((d2, j));
    }
}

/// The candidates in `scratch` sorted nearest first (equal distances by index: deterministic),
/// the first [`NEIGHBOR_CAPACITY`] into `out`, the rest of the table zero.
fn fill(truth: &[RobotTruth], me: &RobotTruth, scratch: &mut [(f64, usize)], out: &mut Neighbors) {
    scratch.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let kept = scratch.len().min(NEIGHBOR_CAPACITY);
    out.count = kept as u32;
    out.truncated = (scratch.len() - kept) as u32;
    for (slot, &(_, j)) in out.rel.iter_mut().zip(scratch.iter()) {
        let o = &truth[j];
        *slot = NeighborRel { p: [me.p[0] - o.p[0], me.p[1] - o.p[1]], v: [me.v[0] - o.v[0], me.v[1] - o.v[1]] };
    }
    for slot in out.rel.iter_mut().skip(kept) {
        *slot = NeighborRel::default();
    }
}

/// The robots of one truth table sorted along the axis (x or y) on which they spread the most,
/// so that [`sense_near`] looks at each robot's neighbours along that axis only: O(M log M) per
/// table instead of the M² pairs of [`sense`]. Reused between tables (no allocation once grown).
#[derive(Debug, Clone, Default)]
pub struct Near {
    axis: usize,
    /// Robot indices in the order of their coordinate on `axis` (`total_cmp`, then index).
    order: Vec<usize>,
    /// Per robot, its position in `order`.
    rank: Vec<usize>,
}

impl Near {
    /// Sorts the robots of `truth` (call once per table, before [`sense_near`] on it).
    pub fn index(&mut self, truth: &[RobotTruth]) {
        let spread = |a: usize| {
            let finite = truth.iter().map(|r| r.p[a]).filter(|x| x.is_finite());
            let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
            hi - lo
        };
        self.axis = if spread(1) > spread(0) { 1 } else { 0 };
        let a = self.axis;
        self.order.clear();
        self.order.extend(0..truth.len());
        self.order.sort_unstable_by(|&i, &j| truth[i].p[a].total_cmp(&truth[j].p[a]).then(i.cmp(&j)));
        self.rank.resize(truth.len(), 0);
        for (k, &i) in self.order.iter().enumerate() {
            self.rank[i] = k;
        }
    }
}

/// [`sense`], bit for bit, with the table indexed by `near` ([`Near::index`] of this very
/// `truth`): from robot i outwards along the axis in both directions, stopping at the first
/// robot whose axis distance alone, squared as the rule squares it, exceeds r_d². That is exact:
/// the axis difference grows monotonically outwards (rounded subtraction is monotone), so does
/// its rounded square, and the rule's squared distance (that square plus a non-negative one,
/// rounded) is never below it — every robot past the stop is out of range for the rule too (NaN
/// stops the scan; NaN coordinates sort to the ends and are never in range). The candidates are
/// the same set with the same squared distances, so the same sort gives the same order.
pub fn sense_near(
    truth: &[RobotTruth],
    near: &Near,
    i: usize,
    r_d: f64,
    scratch: &mut Vec<(f64, usize)>,
    out: &mut Neighbors,
) {
    scratch.clear();
    let me = &truth[i];
    if me.active & FLAG_ACTIVE != 0 {
        let (a, r2, k) = (near.axis, r_d * r_d, near.rank[i]);
        let within = |j: usize| {
            let d = me.p[a] - truth[j].p[a];
            d * d <= r2
        };
        for &j in near.order[k + 1..].iter().take_while(|&&j| within(j)) {
            consider(me, &truth[j], j, r_d, scratch);
        }
        for &j in near.order[..k].iter().rev().take_while(|&&j| within(j)) {
            consider(me, &truth[j], j, r_d, scratch);
        }
    }
    fill(truth, me, scratch, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(x: f64, y: f64, vx: f64, active: bool) -> RobotTruth {
        RobotTruth { p: [x, y], v: [vx, 0.0], active: if active { FLAG_ACTIVE } else { 0 }, ..Default::default() }
    }

    #[test]
    fn nearest_first_within_radius_exact_relative_state() {
        let t = vec![
            robot(0.0, 0.0, 1.0, true),
            robot(1.5, 0.0, 0.0, true),
            robot(0.0, -0.5, 0.5, true),
            robot(3.0, 0.0, 0.0, true),
        ];
        let mut out = Neighbors::default();
        sense(&t, 0, 2.0, &mut Vec::new(), &mut out);
        assert_eq!(out.count, 2);
        assert_eq!(out.truncated, 0);
        assert_eq!(out.rel[0].p, [0.0, 0.5]);
        assert_eq!(out.rel[0].v, [0.5, 0.0]);
        assert_eq!(out.rel[1].p, [-1.5, 0.0]);
        assert_eq!(out.rel[2], NeighborRel::default());
    }

    #[test]
    fn retired_robots_are_not_sensed_and_sense_nothing() {
        let t = vec![robot(0.0, 0.0, 0.0, true), robot(0.5, 0.0, 0.0, false)];
        let mut out = Neighbors::default();
        sense(&t, 0, 2.0, &mut Vec::new(), &mut out);
        assert_eq!(out.count, 0);
        sense(&t, 1, 2.0, &mut Vec::new(), &mut out);
        assert_eq!(out.count, 0);
    }

    /// A deterministic pseudo-random stream (xorshift), no dependency.
    fn rng(seed: u64) -> impl FnMut() -> f64 {
        // (spread the small seeds over the state: xorshift needs a few steps to mix)
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn the_indexed_search_is_the_rule_bit_for_bit() {
        let mut near = Near::default();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut checked = 0;
        for seed in 1..60u64 {
            let mut r = rng(seed);
            let m = 1 + (r() * 140.0) as usize;
            let r_d = 0.2 + 2.0 * r();
            let (w, h) = (0.1 + 30.0 * r(), 0.1 + 30.0 * r());
            let mut t: Vec<RobotTruth> = (0..m)
                .map(|_| {
                    // a coarse grid now and then: exact ties of distance and coordinate
                    let q = |x: f64| if seed % 3 == 0 { (x * 4.0).round() / 4.0 } else { x };
                    robot(q(w * r()), q(h * r()), r() - 0.5, r() > 0.1)
                })
                .collect();
            if seed % 5 == 0 {
                // robots exactly r_d apart along an axis, the edge cases of the rule
                t.push(robot(t[0].p[0] + r_d, t[0].p[1], 0.0, true));
                t.push(robot(t[0].p[0], t[0].p[1] - r_d, 0.0, true));
                t.push(robot(t[0].p[0] - r_d * (1.0 + f64::EPSILON), t[0].p[1], 0.0, true));
            }
            if seed % 7 == 0 {
                t.push(robot(f64::NAN, 1.0, 0.0, true));
                t.push(robot(1.0, f64::NAN, 0.0, true));
                t.push(robot(f64::INFINITY, 0.0, 0.0, true));
                t.push(robot(-f64::NAN, 0.0, 0.0, true));
            }
            near.index(&t);
            for i in 0..t.len() {
                let (mut want, mut got) = (Neighbors::default(), Neighbors::default());
                sense(&t, i, r_d, &mut a, &mut want);
                sense_near(&t, &near, i, r_d, &mut b, &mut got);
                assert_eq!((got.count, got.truncated), (want.count, want.truncated), "seed {seed} robot {i}");
                let bits = |n: &Neighbors| {
                    n.rel.iter().flat_map(|x| [x.p, x.v]).flatten().map(f64::to_bits).collect::<Vec<_>>()
                };
                assert_eq!(bits(&got), bits(&want), "seed {seed} robot {i}");
                assert_eq!(a, b, "seed {seed} robot {i}: the same candidates in the same order");
                checked += want.count as usize;
            }
        }
        assert!(checked > 10_000, "the sets are not trivially empty: {checked}");
    }

    #[test]
    fn capped_at_capacity_with_truncation_reported() {
        let n = NEIGHBOR_CAPACITY + 5;
        let t: Vec<_> = (0..=n).map(|k| robot(0.01 * k as f64, 0.0, 0.0, true)).collect();
        let mut out = Neighbors::default();
        sense(&t, 0, 2.0, &mut Vec::new(), &mut out);
        assert_eq!(out.count as usize, NEIGHBOR_CAPACITY);
        assert_eq!(out.truncated, 5);
        // the kept ones are the nearest
        assert!((out.rel[0].p[0] + 0.01).abs() < 1e-12);
        assert!((out.rel[NEIGHBOR_CAPACITY - 1].p[0] + 0.01 * NEIGHBOR_CAPACITY as f64).abs() < 1e-12);
    }
}
