//! The paper's potentials and their derivatives with respect to their scalar argument
//! (docs/MODEL.md §4.4):
//!
//! - V_m,ij(‖p̃‖) = k2·σ(‖p̃‖, 2r_s, r_s+r_a) / ((1+ε_m)‖p̃‖ − 2r_s·s(‖p̃‖/(2r_s), ε_s)), robot avoidance;
//! - V_t,i(d_t) = k3·σ(d_t, r_s, r_a) / ((1+ε_t)·d_t − r_s·s(d_t/r_s, ε_s)), tube keeping;
//! - V_a,ij(‖p̃‖) = k4·δ(‖p̃‖, r_c, r_d), cohesion.
//!
//! V_m and V_t share one shape, [`Barrier`]. These are the raw formulas: the barriers are
//! meant for a positive argument (they are singular at 0, where the denominator ε·x vanishes);
//! the floors that keep the control terms finite are applied by the caller (`terms`).
//! Require ε_m, ε_t > 0 (else the denominator vanishes on a whole interval), r_s < r_a, r_c < r_d.

use swarm_runtime::model::scenario::ControllerParams;

use crate::smooth::{ddelta, delta, ds, dsigma, s, sigma};

/// The barrier shape b(x) = k·σ(x, d1, d2) / ((1+ε)·x − r·s(x/r, ε_s)) shared by V_m and V_t.
///
/// Its denominator is positive for x > 0 (it equals ε·x on x ≤ r·x1, the region past contact),
/// so b > 0 there, b is ≈ k/(ε·r) at contact x = r, and b = 0 for x ≥ d2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    /// Gain k (k2 or k3, m²/s).
    pub k: f64,
    /// Knot d1 of the numerator σ, where it reaches 1 (m).
    pub d1: f64,
    /// Knot d2 of the numerator σ, where it reaches 0: no interaction beyond (m).
    pub d2: f64,
    /// ε of the denominator, ε_m or ε_t (dimensionless).
    pub eps: f64,
    /// Contact distance r of the denominator, 2r_s or r_s (m).
    pub r: f64,
    /// ε_s, fillet radius of s (dimensionless).
    pub eps_s: f64,
}

impl Barrier {
    /// Robot-avoidance barrier V_m,ij as a function of ‖p̃_ij‖.
    pub fn robot(p: &ControllerParams) -> Self {
        Self { k: p.k2, d1: 2.0 * p.r_s, d2: p.r_s + p.r_a, eps: p.eps_m, r: 2.0 * p.r_s, eps_s: p.eps_s }
    }

    /// Tube-keeping barrier V_t,i as a function of d_t,i.
    pub fn tube(p: &ControllerParams) -> Self {
        Self { k: p.k3, d1: p.r_s, d2: p.r_a, eps: p.eps_t, r: p.r_s, eps_s: p.eps_s }
    }

    /// Denominator (1+ε)·x − r·s(x/r, ε_s) (m), evaluated as ε·x + r·(x/r − s(x/r, ε_s)):
    /// the same value without the cancellation of two ≈ x terms, so that past contact
    /// (s(y) = y) it is exactly ε·x rounded once.
    #[inline]
    fn den(&self, x: f64) -> f64 {
        let y = x / self.r;
        self.eps * x + self.r * (y - s(y, self.eps_s))
    }

    /// d(denominator)/dx = (1+ε) − s'(x/r, ε_s) (dimensionless), evaluated as ε + (1 − s').
    #[inline]
    fn dden(&self, x: f64) -> f64 {
        self.eps + (1.0 - ds(x / self.r, self.eps_s))
    }

    /// b(x) (m/s · m); exactly 0 for x ≥ d2.
    #[inline]
    pub fn value(&self, x: f64) -> f64 {
        if x >= self.d2 {
            return 0.0;
        }
        self.k * sigma(x, self.d1, self.d2) / self.den(x)
    }

    /// db/dx = k·(σ'·D − σ·D')/D² (m/s); exactly 0 for x ≥ d2, < 0 for 0 < x < d2.
    #[inline]
    pub fn deriv(&self, x: f64) -> f64 {
        if x >= self.d2 {
            return 0.0;
        }
        let d = self.den(x);
        let num = dsigma(x, self.d1, self.d2) * d - sigma(x, self.d1, self.d2) * self.dden(x);
        self.k * num / (d * d)
    }
}

/// V_m,ij(‖p̃_ij‖), robot-avoidance barrier (m²/s); `dist` = ‖p_i − p_j‖ (m), meant > 0.
pub fn v_m_ij(p: &ControllerParams, dist: f64) -> f64 {
    Barrier::robot(p).value(dist)
}

/// ∂V_m,ij/∂‖p̃_ij‖ (m/s); ≤ 0 for dist > 0, 0 for dist ≥ r_s + r_a.
pub fn dv_m_ij(p: &ControllerParams, dist: f64) -> f64 {
    Barrier::robot(p).deriv(dist)
}

/// V_t,i(d_t,i), tube-keeping barrier (m²/s); `d_t` = distance to the wall (m), meant > 0.
pub fn v_t_i(p: &ControllerParams, d_t: f64) -> f64 {
    Barrier::tube(p).value(d_t)
}

/// ∂V_t,i/∂d_t,i (m/s); ≤ 0 for d_t > 0, 0 for d_t ≥ r_a.
pub fn dv_t_i(p: &ControllerParams, d_t: f64) -> f64 {
    Barrier::tube(p).deriv(d_t)
}

/// V_a,ij(‖p̃_ij‖) = k4·δ(‖p̃_ij‖, r_c, r_d), cohesion potential (m²/s).
pub fn v_a_ij(p: &ControllerParams, dist: f64) -> f64 {
    p.k4 * delta(dist, p.r_c, p.r_d)
}

/// ∂V_a,ij/∂‖p̃_ij‖ = k4·δ'(‖p̃_ij‖, r_c, r_d) (m/s); ≥ 0, non-zero only on (r_c, r_d).
pub fn dv_a_ij(p: &ControllerParams, dist: f64) -> f64 {
    p.k4 * ddelta(dist, p.r_c, p.r_d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::smooth::s_knots;
    use crate::test_support::{paper_sim, robotarium, sources_sanity};

    /// Central finite difference with step h.
    fn fd(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
        (f(x + h) - f(x - h)) / (2.0 * h)
    }

    /// Checks f' against central differences at `n` points strictly inside (a, b), with a step
    /// scaled to the distance to the nearest end (the barriers are steep near contact).
    fn check_fd(name: &str, f: impl Fn(f64) -> f64, df: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) {
        for k in 1..n {
            let x = a + (b - a) * k as f64 / n as f64;
            let gap = (x - a).min(b - x);
            let h = 1e-4 * gap;
            let num = fd(&f, x, h);
            let ana = df(x);
            // relative truncation + the rounding noise of f (≈ 1e-13 absolute from the
            // monomial cubic near its knots, amplified by 1/h)
            let tol = 1e-6 * ana.abs().max(1e-3) + 1e-12 * (f(x).abs() + 1.0) / h;
            assert!((num - ana).abs() <= tol, "{name}: x={x} analytic={ana} fd={num}");
        }
    }

    fn all_params() -> Vec<ControllerParams> {
        let mut v = vec![paper_sim(), robotarium(), sources_sanity()];
        // a wide fillet so that the arc branch of s is exercised by finite differences
        let mut wide = sources_sanity();
        wide.eps_s = 1e-2;
        wide.eps_m = 1e-2;
        wide.eps_t = 1e-2;
        v.push(wide);
        v
    }

    #[test]
    fn sanity_values_from_the_sources() {
        // sources §9: r_s = 0.5, r_a = 0.7, ε = 1e-6, k = 1
        let p = sources_sanity();
        let tight = |got: f64, want: f64| (got - want).abs() <= 1e-4 * want.abs();
        assert!(tight(v_m_ij(&p, 1.1), 5.0), "V_m(1.1) = {}", v_m_ij(&p, 1.1));
        assert!(tight(dv_m_ij(&p, 1.1), -125.0), "dV_m(1.1) = {}", dv_m_ij(&p, 1.1));
        assert!(tight(v_t_i(&p, 0.6), 5.0), "V_t(0.6) = {}", v_t_i(&p, 0.6));
        assert!(tight(dv_t_i(&p, 0.6), -125.0), "dV_t(0.6) = {}", dv_t_i(&p, 0.6));
        // and the exact values including the ε terms: σ = 1/2, σ' = −7.5, D = 0.1 + 1.1e-6
        let d = 0.1 + 1.1e-6;
        assert!((v_m_ij(&p, 1.1) - 0.5 / d).abs() < 1e-10);
        assert!((dv_m_ij(&p, 1.1) - (-7.5 * d - 0.5 * (1.0 + 1e-6)) / (d * d)).abs() < 1e-9);
        let d = 0.1 + 0.6e-6;
        assert!((v_t_i(&p, 0.6) - 0.5 / d).abs() < 1e-10);
        // other rows of the table
        assert!((v_m_ij(&p, 1.001) / 998.9 - 1.0).abs() < 1e-3, "V_m(1.001) = {}", v_m_ij(&p, 1.001));
        assert!((dv_m_ij(&p, 1.001) / -9.98e5 - 1.0).abs() < 1e-3, "dV_m(1.001) = {}", dv_m_ij(&p, 1.001));
        // (the table gives these two to 2 digits)
        assert!((v_m_ij(&p, 1.0) / 9.2e5 - 1.0).abs() < 0.05 / 9.2, "V_m(1.0) = {}", v_m_ij(&p, 1.0));
        assert!((v_t_i(&p, 0.501) / 999.4 - 1.0).abs() < 1e-3, "V_t(0.501) = {}", v_t_i(&p, 0.501));
        assert!((v_t_i(&p, 0.5) / 1.8e6 - 1.0).abs() < 0.05 / 1.8, "V_t(0.5) = {}", v_t_i(&p, 0.5));
    }

    #[test]
    fn dv_m_matches_finite_differences() {
        for p in all_params() {
            let b = Barrier::robot(&p);
            let (x1, x2) = s_knots(p.eps_s);
            let f = |x| v_m_ij(&p, x);
            let df = |x| dv_m_ij(&p, x);
            // past contact, linear branch of s: V = k2/(ε_m x)
            check_fd("V_m past contact", f, df, 1e-3 * b.r, b.r * x1, 60);
            // on the fillet (σ = 1 up to d1 = 2r_s, which lies inside the fillet)
            if p.eps_s >= 1e-3 {
                // the fillet is ~ε_s·r wide: finite differences need a wide one
                check_fd("V_m fillet a", f, df, b.r * x1, b.d1, 20);
                check_fd("V_m fillet b", f, df, b.d1, b.r * x2, 20);
            }
            // between contact and the end of the avoidance band
            check_fd("V_m band", f, df, b.r * x2, b.d2, 200);
            // beyond: zero
            check_fd("V_m outside", f, df, b.d2, 10.0 * b.d2, 20);
            assert_eq!(dv_m_ij(&p, b.d2), 0.0);
            assert_eq!(v_m_ij(&p, 5.0 * b.d2), 0.0);
        }
    }

    #[test]
    fn dv_t_matches_finite_differences() {
        for p in all_params() {
            let b = Barrier::tube(&p);
            let (x1, x2) = s_knots(p.eps_s);
            let f = |x| v_t_i(&p, x);
            let df = |x| dv_t_i(&p, x);
            check_fd("V_t past contact", f, df, 1e-3 * b.r, b.r * x1, 60);
            if p.eps_s >= 1e-3 {
                // the fillet is ~ε_s·r wide: finite differences need a wide one
                check_fd("V_t fillet a", f, df, b.r * x1, b.d1, 20);
                check_fd("V_t fillet b", f, df, b.d1, b.r * x2, 20);
            }
            check_fd("V_t band", f, df, b.r * x2, b.d2, 200);
            check_fd("V_t outside", f, df, b.d2, 10.0 * b.d2, 20);
            assert_eq!(dv_t_i(&p, b.d2), 0.0);
        }
    }

    #[test]
    fn dv_a_matches_finite_differences() {
        for p in all_params() {
            let f = |x| v_a_ij(&p, x);
            let df = |x| dv_a_ij(&p, x);
            check_fd("V_a below", f, df, 0.0, p.r_c, 20);
            check_fd("V_a band", f, df, p.r_c, p.r_d, 200);
            check_fd("V_a above", f, df, p.r_d, 3.0 * p.r_d, 20);
            assert_eq!(v_a_ij(&p, p.r_d), p.k4);
            assert_eq!(v_a_ij(&p, p.r_c), 0.0);
        }
    }

    #[test]
    fn barriers_are_positive_and_falling_for_positive_arguments() {
        for p in all_params() {
            for b in [Barrier::robot(&p), Barrier::tube(&p)] {
                let mut prev = f64::INFINITY;
                for k in 1..=2000 {
                    let x = b.d2 * k as f64 / 2000.0;
                    let v = b.value(x);
                    assert!(v >= 0.0 && v.is_finite(), "{b:?} x={x} v={v}");
                    assert!(v <= prev, "{b:?} not falling at x={x}");
                    let d = b.deriv(x);
                    assert!(d <= 0.0 && d.is_finite(), "{b:?} x={x} dv={d}");
                    if x < b.d2 {
                        assert!(d < 0.0, "{b:?} x={x} dv={d}");
                    }
                    prev = v;
                }
            }
        }
    }
}
