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
/// `faults.push_truth(t_ns, truth)` first for this time. `truth` is the current truth (whose
/// active flags say which robots count). The process and `swarm sim` both call this.
pub fn sense_faulty(
    faults: &mut SensorFaults,
    truth: &[RobotTruth],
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
        Some(old) => sense(old, i, r_d, scratch, out),
        None => sense(truth, i, r_d, scratch, out),
    }
    faults.perturb(i, t_ns, active, out);
    true
}

/// Fills `out` (count, truncated, table; not the header) with robot i's neighbour set.
/// `scratch` is reused between calls to avoid allocation in the sensing loop.
/// An inactive robot i senses nothing.
pub fn sense(truth: &[RobotTruth], i: usize, r_d: f64, scratch: &mut Vec<(f64, usize)>, out: &mut Neighbors) {
    scratch.clear();
    let me = &truth[i];
    if me.active & FLAG_ACTIVE != 0 {
        for (j, other) in truth.iter().enumerate() {
            if j == i || other.active & FLAG_ACTIVE == 0 {
                continue;
            }
            let dx = me.p[0] - other.p[0];
            let dy = me.p[1] - other.p[1];
            let d2 = dx * dx + dy * dy;
            if d2 <= r_d * r_d {
                scratch.push((d2, j));
            }
        }
    }
    // Nearest first; equal distances keep index order (deterministic).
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
