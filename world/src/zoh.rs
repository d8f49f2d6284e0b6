//! The plant's exact step: the double integrator `ṗ = v, v̇ = a` with the acceleration held
//! between commands (zero-order hold, docs/MODEL.md §2), over a whole physics step or split at
//! the instants new commands became visible inside it (realtime, docs/MODEL.md §5.1). Over an
//! interval τ with a held, the solution is exact: `p += v·τ + ½·a·τ²`, `v += a·τ`; a step split
//! at τ₁ is the composition of the two exact sub-steps, so it is exact too.

use swarm_runtime::Vector2;

/// From `after_ns` into the current physics step on, the robot's held acceleration is `a`
/// (m/s²): a command that became visible inside the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switch {
    /// Time from the start of the step to the instant the command became visible (ns).
    pub after_ns: u64,
    /// The new held acceleration (m/s²).
    pub a: Vector2<f64>,
}

/// Advances position `p` (m) and velocity `v` (m/s) over `tau` seconds with acceleration `a`
/// held, exactly. Returns the displacement (m).
pub fn hold(p: &mut Vector2<f64>, v: &mut Vector2<f64>, a: Vector2<f64>, tau: f64) -> Vector2<f64> {
    let dp = *v * tau + a * (0.5 * tau * tau);
    *p += dp;
    *v += a * tau;
    dp
}

/// One physics step of `dt_ns` (= `dt_s` seconds): the held acceleration `a` until the first
/// switch, each switch's from its instant on (`switches` sorted by `after_ns`, each ≤ `dt_ns`);
/// `a` ends as the last one held. Returns the displacement. Without switches it is exactly
/// [`hold`] over `dt_s`, and so is a single switch at `after_ns` = 0 (bit-identical).
pub fn step(
    p: &mut Vector2<f64>,
    v: &mut Vector2<f64>,
    a: &mut Vector2<f64>,
    switches: &[Switch],
    dt_s: f64,
    dt_ns: u64,
) -> Vector2<f64> {
    if switches.is_empty() {
        return hold(p, v, *a, dt_s);
    }
    // a segment as long as the step is `dt_s` itself (a switch at the start: the unsplit step)
    let secs = |ns: u64| if ns == dt_ns { dt_s } else { ns as f64 * 1e-9 };
    let mut dp = Vector2::zeros();
    let mut from_ns = 0;
    for s in switches {
        let at = s.after_ns.clamp(from_ns, dt_ns);
        dp += hold(p, v, *a, secs(at - from_ns));
        *a = s.a;
        from_ns = at;
    }
    dp + hold(p, v, *a, secs(dt_ns - from_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_NS: u64 = 1_000_000;
    const DT: f64 = 1e-3;

    fn start() -> (Vector2<f64>, Vector2<f64>) {
        (Vector2::new(0.3, -1.2), Vector2::new(0.7, 0.25))
    }

    #[test]
    fn a_split_step_is_the_two_exact_sub_steps() {
        let (a0, a1) = (Vector2::new(0.5, -2.0), Vector2::new(-1.5, 3.0));
        for after_ns in [1, 137_000, 500_000, 999_999] {
            let (mut p, mut v) = start();
            let mut a = a0;
            let dp = step(&mut p, &mut v, &mut a, &[Switch { after_ns, a: a1 }], DT, DT_NS);
            // by hand: old acceleration up to the instant, the new one after
            let (mut q, mut w) = start();
            let tau = after_ns as f64 * 1e-9;
            let d1 = hold(&mut q, &mut w, a0, tau);
            let d2 = hold(&mut q, &mut w, a1, (DT_NS - after_ns) as f64 * 1e-9);
            assert_eq!((p, v, a), (q, w, a1), "after {after_ns} ns");
            assert_eq!(dp, d1 + d2);
            // and the closed form of the piecewise-constant acceleration
            let (p0, v0) = start();
            let rest = DT - tau;
            let v_exact = v0 + a0 * tau + a1 * rest;
            let p_exact = p0 + v0 * DT + a0 * (0.5 * tau * tau + tau * rest) + a1 * (0.5 * rest * rest);
            assert!((v - v_exact).norm() < 1e-15 && (p - p_exact).norm() < 1e-15, "after {after_ns} ns");
        }
    }

    #[test]
    fn a_switch_at_the_step_start_or_none_is_the_unsplit_step() {
        let (a0, a1) = (Vector2::new(0.5, -2.0), Vector2::new(-1.5, 3.0));
        let (mut p, mut v) = start();
        let mut a = a1;
        let whole = hold(&mut p, &mut v, a1, DT);
        let (mut q, mut w) = start();
        let mut b = a0;
        let split = step(&mut q, &mut w, &mut b, &[Switch { after_ns: 0, a: a1 }], DT, DT_NS);
        assert_eq!((p, v, whole, b), (q, w, split, a1), "a switch at the start: bit-identical");
        let (mut q, mut w) = start();
        let d = step(&mut q, &mut w, &mut a, &[], DT, DT_NS);
        assert_eq!((p, v, d), (q, w, whole), "no switch: bit-identical");
    }

    #[test]
    fn several_switches_apply_in_turn_and_one_at_the_step_end_only_holds_on() {
        let acc = [Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0), Vector2::new(-1.0, -1.0)];
        let sw = [Switch { after_ns: 200_000, a: acc[1] }, Switch { after_ns: 700_000, a: acc[2] }];
        let (mut p, mut v) = start();
        let mut a = acc[0];
        step(&mut p, &mut v, &mut a, &sw, DT, DT_NS);
        let (mut q, mut w) = start();
        hold(&mut q, &mut w, acc[0], 200_000e-9);
        hold(&mut q, &mut w, acc[1], 500_000e-9);
        hold(&mut q, &mut w, acc[2], 300_000e-9);
        assert_eq!((p, v, a), (q, w, acc[2]));
        // a command visible at the very end acts from the next step: this one is the old hold
        let (mut p, mut v) = start();
        let mut a = acc[0];
        step(&mut p, &mut v, &mut a, &[Switch { after_ns: DT_NS, a: acc[1] }], DT, DT_NS);
        let (mut q, mut w) = start();
        hold(&mut q, &mut w, acc[0], DT);
        assert_eq!((p, v, a), (q, w, acc[1]));
    }
}
