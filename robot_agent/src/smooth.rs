//! The paper's smooth helper functions and their first derivatives (docs/MODEL.md §4.2):
//! the rising cubic δ, the falling σ = 1 − δ, the arc-fillet saturation s, the vector
//! saturation sat, and an overflow/underflow-safe Euclidean norm.
//!
//! All are pure scalar code built from IEEE-exact operations (+ − × ÷ √), so they give the same
//! bits on every platform.

use nalgebra::Vector2;

/// tan 67.5° = 1 + √2 (exact identity), used for the fillet's right knot x2.
pub const TAN_67_5_DEG: f64 = 1.0 + std::f64::consts::SQRT_2;
/// sin 45° = 1/√2 (exact identity), used for the fillet's left knot x1.
pub const SIN_45_DEG: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// The paper's coefficients (A, B, C, D) of the cubic of δ on [d1, d2]:
/// A = 2/(d1−d2)³, B = −3(d1+d2)/(d1−d2)³, C = 6d1d2/(d1−d2)³, D = d1²(d1−3d2)/(d1−d2)³.
#[inline]
fn delta_coeffs(d1: f64, d2: f64) -> (f64, f64, f64, f64) {
    let h = d1 - d2;
    let h3 = h * h * h;
    (2.0 / h3, -3.0 * (d1 + d2) / h3, 6.0 * d1 * d2 / h3, d1 * d1 * (d1 - 3.0 * d2) / h3)
}

/// δ(x, d1, d2), the paper's rising smooth zero-one function (d1 < d2): 0 for x ≤ d1, 1 for
/// x ≥ d2, the cubic A x³ + B x² + C x + D in between (C¹: zero slope at both knots).
#[inline]
pub fn delta(x: f64, d1: f64, d2: f64) -> f64 {
    if x <= d1 {
        0.0
    } else if x >= d2 {
        1.0
    } else {
        let (a, b, c, d) = delta_coeffs(d1, d2);
        ((a * x + b) * x + c) * x + d
    }
}

/// ∂δ/∂x (x, d1, d2): 3A x² + 2B x + C on (d1, d2), 0 elsewhere (units 1/[x]).
#[inline]
pub fn ddelta(x: f64, d1: f64, d2: f64) -> f64 {
    if x <= d1 || x >= d2 {
        0.0
    } else {
        let (a, b, c, _) = delta_coeffs(d1, d2);
        (3.0 * a * x + 2.0 * b) * x + c
    }
}

/// σ(x, d1, d2) = 1 − δ(x, d1, d2), the falling smooth one-zero function used in the barrier
/// numerators: 1 for x ≤ d1, 0 for x ≥ d2.
#[inline]
pub fn sigma(x: f64, d1: f64, d2: f64) -> f64 {
    1.0 - delta(x, d1, d2)
}

/// ∂σ/∂x (x, d1, d2) = −∂δ/∂x (units 1/[x]).
#[inline]
pub fn dsigma(x: f64, d1: f64, d2: f64) -> f64 {
    -ddelta(x, d1, d2)
}

/// Knots (x1, x2) of the arc fillet of s(·, ε): x2 = 1 + ε/tan 67.5°, x1 = x2 − ε·sin 45°.
#[inline]
pub fn s_knots(eps: f64) -> (f64, f64) {
    let x2 = 1.0 + eps / TAN_67_5_DEG;
    (x2 - eps * SIN_45_DEG, x2)
}

/// s(x, ε), the smooth saturation of the barrier denominators (dimensionless): x for x ≤ x1,
/// the arc (1 − ε) + √(ε² − (x − x2)²) of radius ε on [x1, x2] (tangent to y = x at x1 and to
/// y = 1 at x2, so s is C¹), 1 for x ≥ x2.
///
/// The paper defines s on x ≥ 0 only; for x < 0 this uses the linear branch s(x) = x (slope 1),
/// which continues the barrier denominators as ε·x (see `potential`).
#[inline]
pub fn s(x: f64, eps: f64) -> f64 {
    let (x1, x2) = s_knots(eps);
    if x <= x1 {
        x
    } else if x >= x2 {
        1.0
    } else {
        let dx = x - x2;
        (1.0 - eps) + (eps * eps - dx * dx).sqrt()
    }
}

/// ∂s/∂x (x, ε): 1 for x ≤ x1 (also x < 0), (x2 − x)/√(ε² − (x − x2)²) on (x1, x2), 0 for
/// x ≥ x2. On the arc the radicand is ≥ ε²/2, so this is finite.
#[inline]
pub fn ds(x: f64, eps: f64) -> f64 {
    let (x1, x2) = s_knots(eps);
    if x <= x1 {
        1.0
    } else if x >= x2 {
        0.0
    } else {
        let dx = x - x2;
        -dx / (eps * eps - dx * dx).sqrt()
    }
}

/// Euclidean norm ‖v‖ that neither overflows nor underflows (exact IEEE operations only, so it
/// is bit-reproducible): the plain √(x² + y²) in the normal range, rescaled outside it.
/// Returns 0 only for v = 0, +∞ if a component is infinite, NaN if a component is NaN.
#[inline]
pub fn norm(v: &Vector2<f64>) -> f64 {
    let (ax, ay) = (v.x.abs(), v.y.abs());
    if v.x.is_nan() || v.y.is_nan() {
        return f64::NAN;
    }
    let big = ax.max(ay);
    if big > 1e-150 && big < 1e150 {
        (v.x * v.x + v.y * v.y).sqrt()
    } else if big == 0.0 || big.is_infinite() {
        big
    } else {
        let (sx, sy) = (ax / big, ay / big);
        big * (sx * sx + sy * sy).sqrt()
    }
}

/// Unit vector v/‖v‖ and ‖v‖, or None when v = 0 or v is not finite.
#[inline]
pub fn unit(v: &Vector2<f64>) -> Option<(Vector2<f64>, f64)> {
    let n = norm(v);
    if n > 0.0 && n.is_finite() {
        Some((v / n, n))
    } else {
        None
    }
}

/// sat(x, v_m), direction-preserving saturation (units of x): x if ‖x‖ ≤ v_m, else
/// v_m·x/‖x‖. A vector with infinite components saturates along its limit direction
/// (the signs of its infinite components); NaN propagates.
#[inline]
pub fn sat(x: Vector2<f64>, v_m: f64) -> Vector2<f64> {
    let n = norm(&x);
    if n <= v_m || n.is_nan() {
        x
    } else if n.is_finite() {
        (x / n) * v_m
    } else {
        let lim = |c: f64| if c.is_infinite() { c.signum() } else { 0.0 };
        let d = Vector2::new(lim(x.x), lim(x.y));
        (d / norm(&d)) * v_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Smoothstep 3τ² − 2τ³ with τ = (x − d1)/(d2 − d1): an independent form of δ.
    fn smoothstep(x: f64, d1: f64, d2: f64) -> f64 {
        let t = ((x - d1) / (d2 - d1)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    }

    const KNOTS: [(f64, f64); 5] = [(0.4, 0.5), (0.2, 0.3), (1.0, 2.0), (2.0, 4.0), (0.3, 1.0)];

    #[test]
    fn delta_values_at_and_around_knots() {
        for &(d1, d2) in &KNOTS {
            assert_eq!(delta(d1, d1, d2), 0.0);
            assert_eq!(delta(d1 - 1.0, d1, d2), 0.0);
            assert_eq!(delta(d2, d1, d2), 1.0);
            assert_eq!(delta(d2 + 1.0, d1, d2), 1.0);
            // the paper's coefficients give the rising smoothstep
            for k in 0..=100 {
                let x = d1 - 0.1 + (d2 - d1 + 0.2) * k as f64 / 100.0;
                assert!((delta(x, d1, d2) - smoothstep(x, d1, d2)).abs() < 1e-12, "{x} in [{d1},{d2}]");
            }
            assert!((delta(0.5 * (d1 + d2), d1, d2) - 0.5).abs() < 1e-12);
            // midpoint slope of a C¹ cubic step is 1.5/(d2 − d1)
            assert!((ddelta(0.5 * (d1 + d2), d1, d2) - 1.5 / (d2 - d1)).abs() < 1e-9);
        }
    }

    #[test]
    fn delta_is_c1_at_knots() {
        for &(d1, d2) in &KNOTS {
            let h = 1e-9 * (d2 - d1);
            // value continuity
            assert!(delta(d1 + h, d1, d2).abs() < 1e-12);
            assert!((delta(d2 - h, d1, d2) - 1.0).abs() < 1e-12);
            // slope continuity: 0 outside, → 0 inside
            assert!(ddelta(d1 + h, d1, d2).abs() < 1e-6 / (d2 - d1));
            assert!(ddelta(d2 - h, d1, d2).abs() < 1e-6 / (d2 - d1));
            assert_eq!(ddelta(d1 - h, d1, d2), 0.0);
            assert_eq!(ddelta(d2 + h, d1, d2), 0.0);
        }
    }

    #[test]
    fn ddelta_matches_finite_differences() {
        for &(d1, d2) in &KNOTS {
            for k in 1..100 {
                let x = d1 + (d2 - d1) * k as f64 / 100.0;
                let h = 1e-6 * (d2 - d1);
                let fd = (delta(x + h, d1, d2) - delta(x - h, d1, d2)) / (2.0 * h);
                assert!((fd - ddelta(x, d1, d2)).abs() < 1e-6 / (d2 - d1), "x={x}");
                let fd = (sigma(x + h, d1, d2) - sigma(x - h, d1, d2)) / (2.0 * h);
                assert!((fd - dsigma(x, d1, d2)).abs() < 1e-6 / (d2 - d1), "x={x}");
            }
        }
    }

    #[test]
    fn sigma_is_one_minus_delta_and_falls() {
        for &(d1, d2) in &KNOTS {
            assert_eq!(sigma(d1 - 0.5, d1, d2), 1.0);
            assert_eq!(sigma(d1, d1, d2), 1.0);
            assert_eq!(sigma(d2, d1, d2), 0.0);
            assert_eq!(sigma(d2 + 0.5, d1, d2), 0.0);
            let mut prev = 1.0;
            for k in 0..=50 {
                let x = d1 + (d2 - d1) * k as f64 / 50.0;
                let v = sigma(x, d1, d2);
                assert_eq!(v, 1.0 - delta(x, d1, d2));
                assert_eq!(dsigma(x, d1, d2), -ddelta(x, d1, d2));
                assert!(v <= prev + 1e-15);
                assert!(dsigma(x, d1, d2) <= 1e-12);
                prev = v;
            }
        }
    }

    #[test]
    fn fillet_knots_use_degrees() {
        let deg = std::f64::consts::PI / 180.0;
        assert!((TAN_67_5_DEG - (67.5 * deg).tan()).abs() < 1e-14);
        assert!((SIN_45_DEG - (45.0 * deg).sin()).abs() < 1e-15);
        let (x1, x2) = s_knots(0.1);
        assert!((x2 - (1.0 + 0.1 * (std::f64::consts::SQRT_2 - 1.0))).abs() < 1e-15);
        assert!((x2 - x1 - 0.1 / std::f64::consts::SQRT_2).abs() < 1e-15);
        assert!(x1 < 1.0 && 1.0 < x2);
    }

    #[test]
    fn s_is_identity_below_x1_and_one_above_x2() {
        for &eps in &[1e-1, 1e-2, 1e-3, 1e-6] {
            let (x1, x2) = s_knots(eps);
            for &x in &[-3.0, -1e-9, 0.0, 0.1, 0.5, 0.9, x1] {
                assert_eq!(s(x, eps), x);
                assert_eq!(ds(x, eps), 1.0);
            }
            for &x in &[x2, x2 + 1e-9, 1.5, 10.0, 1e300] {
                assert_eq!(s(x, eps), 1.0);
                assert_eq!(ds(x, eps), 0.0);
            }
            // arc stays between the two lines and below both
            for k in 1..100 {
                let x = x1 + (x2 - x1) * k as f64 / 100.0;
                let v = s(x, eps);
                assert!(v <= x.min(1.0) + 1e-15 && v > x1 - 1e-15, "eps={eps} x={x} s={v}");
                let d = ds(x, eps);
                assert!(d > 0.0 && d < 1.0, "eps={eps} x={x} ds={d}");
            }
        }
    }

    #[test]
    fn s_is_c1_at_the_fillet_knots() {
        for &eps in &[1e-1, 1e-2, 1e-3, 1e-6] {
            let (x1, x2) = s_knots(eps);
            let h = 1e-7 * eps;
            assert!((s(x1 + h, eps) - (x1 + h)).abs() < 1e-6 * eps, "value at x1, eps={eps}");
            assert!((s(x2 - h, eps) - 1.0).abs() < 1e-6 * eps, "value at x2, eps={eps}");
            assert!((ds(x1 + h, eps) - 1.0).abs() < 1e-3, "slope at x1+, eps={eps}: {}", ds(x1 + h, eps));
            assert!(ds(x2 - h, eps).abs() < 1e-3, "slope at x2-, eps={eps}: {}", ds(x2 - h, eps));
        }
    }

    #[test]
    fn ds_matches_finite_differences_on_the_arc() {
        for &eps in &[1e-1, 1e-2, 1e-3] {
            let (x1, x2) = s_knots(eps);
            for k in 1..50 {
                let x = x1 + (x2 - x1) * k as f64 / 50.0;
                let h = 1e-5 * (x2 - x1);
                let fd = (s(x + h, eps) - s(x - h, eps)) / (2.0 * h);
                assert!((fd - ds(x, eps)).abs() < 1e-6, "eps={eps} x={x} fd={fd} ds={}", ds(x, eps));
            }
        }
    }

    #[test]
    fn sat_preserves_direction() {
        let x = Vector2::new(3.0, 4.0);
        assert_eq!(sat(x, 10.0), x);
        assert_eq!(sat(x, 5.0), x);
        let y = sat(x, 1.0);
        assert!((y - Vector2::new(0.6, 0.8)).norm() < 1e-15);
        assert_eq!(sat(Vector2::zeros(), 1.0), Vector2::zeros());
        let big = sat(Vector2::new(1e300, -1e300), 2.0);
        assert!((big - Vector2::new(2.0, -2.0) / std::f64::consts::SQRT_2).norm() < 1e-15);
        let inf = sat(Vector2::new(f64::INFINITY, 7.0), 2.0);
        assert_eq!(inf, Vector2::new(2.0, 0.0));
        let inf2 = sat(Vector2::new(f64::NEG_INFINITY, f64::INFINITY), 1.0);
        assert!((inf2 - Vector2::new(-1.0, 1.0) / std::f64::consts::SQRT_2).norm() < 1e-15);
    }

    #[test]
    fn norm_is_safe() {
        assert_eq!(norm(&Vector2::new(3.0, 4.0)), 5.0);
        assert_eq!(norm(&Vector2::zeros()), 0.0);
        assert!((norm(&Vector2::new(3e-200, 4e-200)) / 5e-200 - 1.0).abs() < 1e-15);
        assert!((norm(&Vector2::new(3e200, 4e200)) / 5e200 - 1.0).abs() < 1e-15);
        assert!(norm(&Vector2::new(5e-324, 0.0)) > 0.0);
        assert_eq!(norm(&Vector2::new(f64::INFINITY, 1.0)), f64::INFINITY);
        assert!(norm(&Vector2::new(f64::NAN, 1.0)).is_nan());
        assert!(unit(&Vector2::zeros()).is_none());
        let (u, n) = unit(&Vector2::new(5e-324, 0.0)).unwrap();
        assert_eq!((u, n), (Vector2::new(1.0, 0.0), 5e-324));
    }
}
