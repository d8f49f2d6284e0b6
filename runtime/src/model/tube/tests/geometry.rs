use super::*;

#[test]
fn straight_line_matches_analytic() {
    let a = v(1.0, 2.0);
    let b = v(7.0, 10.0); // length 10, direction (0.6, 0.8)
    let t = CurveTube::new(&[a, b], false, HalfWidth::Constant(1.5)).unwrap();
    let dir = v(0.6, 0.8);
    let nrm = v(-0.8, 0.6);
    assert!((t.length() - 10.0).abs() < 1e-12, "length {}", t.length());
    assert!(!t.closed());
    for (along, across) in [(0.0, 0.0), (3.3, 0.7), (5.0, -1.2), (9.99, 1.49), (7.0, -3.0), (2.5, 1.5)] {
        let p = a + dir * along + nrm * across;
        let pr = t.project(&p);
        assert!((pr.s - along).abs() < 1e-9, "s {} vs {along}", pr.s);
        assert!((pr.m - (a + dir * along)).norm() < 1e-9, "m {:?}", pr.m);
        assert!((pr.t_c - dir).norm() < 1e-12, "t_c {:?}", pr.t_c);
        assert!((pr.n - nrm).norm() < 1e-12, "n {:?}", pr.n);
        assert!((pr.d_t - (1.5 - across.abs())).abs() < 1e-9, "d_t {}", pr.d_t);
        assert!((pr.offset - nrm * across).norm() < 1e-9);
        assert_eq!(pr.r_t, 1.5);
    }
    for s in [0.0, 1.234, 5.0, 10.0] {
        assert!((t.point(s) - (a + dir * s)).norm() < 1e-9);
        assert!((t.tangent(s) - dir).norm() < 1e-12);
        assert!((t.normal(s) - nrm).norm() < 1e-12);
        assert!(t.curvature(s).abs() < 1e-9);
    }
}

#[test]
fn closed_circle_matches_analytic() {
    // A periodic cubic spline through 16 samples of a circle of radius 5 deviates from the
    // circle by ≈ 3.2e-4 m (radius) and ≈ 1.3 % (curvature, largest at the waypoints); the
    // tolerances below are set accordingly: radius 5e-4 m, curvature 2 %, arc length 2e-3 m
    // (after scaling by L / 2π5), tangent 1e-3, d_t 1e-3 m, m 2e-3 m.
    let r = 5.0;
    let t = CurveTube::new(&circle(16, r), true, HalfWidth::Constant(1.0)).unwrap();
    assert!(t.closed());
    let l_true = 2.0 * PI * r;
    assert!((t.length() - l_true).abs() < 1e-2, "length {} vs {l_true}", t.length());
    let mut kerr: f64 = 0.0;
    let mut rerr: f64 = 0.0;
    for smp in t.samples() {
        rerr = rerr.max((smp.point.norm() - r).abs());
        kerr = kerr.max((smp.curvature * r - 1.0).abs());
    }
    assert!(rerr < 5e-4, "radius error {rerr}");
    assert!(kerr < 0.02, "relative curvature error {kerr}");
    let mut rng = Lcg(7);
    for _ in 0..500 {
        let th = 2.0 * PI * rng.next();
        let rho = r + 1.8 * (rng.next() - 0.5);
        let p = v(rho * th.cos(), rho * th.sin());
        let pr = t.project(&p);
        assert!(pr.s >= 0.0 && pr.s < t.length());
        let s_expect = th * t.length() / (2.0 * PI);
        let ds = (pr.s - s_expect).abs();
        let ds = ds.min(t.length() - ds);
        assert!(ds < 2e-3, "s {} vs {s_expect}", pr.s);
        let tan = v(-th.sin(), th.cos());
        assert!((pr.t_c - tan).norm() < 1e-3, "t_c {:?} vs {tan:?}", pr.t_c);
        assert!((pr.n - v(-th.cos(), -th.sin())).norm() < 1e-3);
        assert!((pr.d_t - (1.0 - (rho - r).abs())).abs() < 1e-3, "d_t {} rho {rho}", pr.d_t);
        assert!((pr.m - v(r * th.cos(), r * th.sin())).norm() < 2e-3);
    }
    // Wrapping of s.
    assert!((t.point(t.length() + 1.0) - t.point(1.0)).norm() < 1e-9);
    assert!((t.point(-1.0) - t.point(t.length() - 1.0)).norm() < 1e-9);
    assert!((t.point(t.length()) - t.point(0.0)).norm() < 1e-9);
}

#[test]
fn closing_repeat_is_dropped() {
    let mut pts = circle(12, 3.0);
    let a = CurveTube::new(&pts, true, HalfWidth::Constant(0.5)).unwrap();
    pts.push(pts[0]);
    let b = CurveTube::new(&pts, true, HalfWidth::Constant(0.5)).unwrap();
    assert_eq!(a.waypoints().len(), 12);
    assert_eq!(b.waypoints().len(), 12);
    assert_eq!(a.length(), b.length());
    let p = v(1.0, 2.9);
    assert_eq!(a.project(&p), b.project(&p));
}

#[test]
fn sine_curve_matches_brute_force() {
    let t = sine_tube();
    let l = t.length();
    let mut rng = Lcg(42);
    for _ in 0..2000 {
        let s = -1.0 + (l + 2.0) * rng.next();
        let off = 2.0 * (rng.next() - 0.5) * 0.9;
        let p = t.point(s) + t.normal(s) * off;
        let pr = t.project(&p);
        let dist = pr.offset.norm();
        // Foot of the perpendicular, to ~1e-9 m.
        assert!(pr.offset.dot(&pr.t_c).abs() < 1e-9, "not perpendicular: {pr:?}");
        assert!((t.point(pr.s) - pr.m).norm() < 1e-9, "m != γ(s)");
        assert!((t.tangent(pr.s) - pr.t_c).norm() < 1e-9);
        // Never worse than the best table sample, and close to it.
        let (bd, bs) = brute_nearest(&t, &p);
        assert!(dist <= bd + 1e-12, "{dist} > brute {bd}");
        if (0.0..=l).contains(&pr.s) {
            // The nearest sample is at most Δs/2 from the foot along the curve.
            let h2 = (0.5 * TABLE_SPACING_MAX).powi(2);
            assert!(bd * bd - dist * dist <= h2 * (1.0 + 0.5 * dist) + 1e-12, "brute {bd} vs {dist}");
            assert!((pr.s - bs).abs() <= 0.5 * TABLE_SPACING_MAX + 1e-9, "s {} vs brute {bs}", pr.s);
        }
        // The point was built on the normal at s, inside the tube: it projects back to s.
        assert!((pr.s - s).abs() < 1e-7, "s {} vs generated {s}", pr.s);
        assert!((pr.d_t - (0.8 - off.abs())).abs() < 1e-7);
    }
}

#[test]
fn refinement_is_a_local_minimum_of_the_continuous_curve() {
    // Dense check around the returned s: no curve point within ±0.05 m of arc is nearer.
    let t = paper_sim();
    let mut rng = Lcg(3);
    for _ in 0..200 {
        let p = v(-1.0 + 22.0 * rng.next(), -2.5 + 5.0 * rng.next());
        let pr = t.project(&p);
        let d = pr.offset.norm();
        for k in -500..=500 {
            let s = pr.s + k as f64 * 1e-4;
            assert!((t.point(s) - p).norm() >= d - 1e-12, "s {s} nearer than {}", pr.s);
        }
    }
}

/// Reference: distance from p to the continuous curve for s ∈ [lo, hi], by golden-section
/// search (the distance must be unimodal there).
fn reference_distance(t: &CurveTube, p: &Vector2<f64>, lo: f64, hi: f64) -> f64 {
    let d = |s: f64| (t.point(s) - p).norm();
    let (mut a, mut b) = (lo, hi);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    while b - a > 1e-12 {
        let (c, e) = (b - g * (b - a), a + g * (b - a));
        if d(c) < d(e) {
            b = e;
        } else {
            a = c;
        }
    }
    d(0.5 * (a + b))
}

#[test]
fn near_ties_between_branches_pick_the_truly_nearest() {
    // An asymmetric hairpin; on the line between its branches, find by bisection the height
    // y* where both branches are equally far, then probe y* ± δ with δ far below the error of
    // table distances (~(Δs/2)²/(2·2 m) ≈ 6e-6 m): only refining every candidate minimum on
    // the continuous curve picks the right branch.
    let t = CurveTube::new(
        &[v(0.0, 0.0), v(10.0, 0.3), v(12.0, 2.2), v(9.0, 4.0), v(0.0, 4.1)],
        false,
        HalfWidth::Constant(0.5),
    )
    .unwrap();
    let tip = t.samples().max_by(|a, b| a.point.x.total_cmp(&b.point.x)).unwrap().s;
    let l = t.length();
    let mut wrong_sample = 0;
    for k in 0..12 {
        let x = 1.0 + 0.5 * k as f64;
        // Windows of ±0.3 m around each branch's nearest sample to (x, 2).
        let c = v(x, 2.0);
        let near = |lo: f64, hi: f64| {
            t.samples()
                .filter(|q| q.s >= lo && q.s <= hi)
                .min_by(|a, b| (a.point - c).norm().total_cmp(&(b.point - c).norm()))
                .unwrap()
                .s
        };
        let (s_lo, s_hi) = (near(0.0, tip), near(tip, l));
        let diff = |y: f64| {
            let p = v(x, y);
            reference_distance(&t, &p, s_lo - 0.3, s_lo + 0.3) - reference_distance(&t, &p, s_hi - 0.3, s_hi + 0.3)
        };
        let (mut ya, mut yb) = (1.0, 3.0); // diff < 0 at ya (lower nearer), > 0 at yb
        for _ in 0..60 {
            let ym = 0.5 * (ya + yb);
            if diff(ym) < 0.0 {
                ya = ym;
            } else {
                yb = ym;
            }
        }
        for delta in [-1e-7, -1e-8, 1e-8, 1e-7] {
            let p = v(x, 0.5 * (ya + yb) + delta);
            let dd = diff(p.y);
            assert!(dd.abs() > 1e-10 && dd.signum() == delta.signum(), "reference diff {dd}");
            let pr = t.project(&p);
            assert_eq!(pr.s > tip, delta > 0.0, "x = {x}, δ = {delta}: s = {} (tip at {tip})", pr.s);
            assert!(pr.offset.dot(&pr.t_c).abs() < 1e-9);
            let (_, bs) = brute_nearest(&t, &p);
            if (bs > tip) != (delta > 0.0) {
                wrong_sample += 1;
            }
        }
    }
    // Meaningful only if the table alone gets some of them wrong.
    assert!(wrong_sample > 0, "table never wrong");
}

#[test]
fn d_t_sign() {
    let t = paper_sim();
    for s in [0.5, 3.0, 7.7, 12.0, 18.0] {
        let (g, n) = (t.point(s), t.normal(s));
        for off in [-0.99, -0.5, 0.0, 0.3, 0.99] {
            let pr = t.project(&(g + n * off));
            assert!(pr.d_t > 0.0, "inside but d_t = {}", pr.d_t);
        }
        for off in [-1.5, -1.01, 1.01, 1.3] {
            let pr = t.project(&(g + n * off));
            assert!(pr.d_t < 0.0, "outside but d_t = {}", pr.d_t);
        }
    }
}

#[test]
fn finishing_line() {
    let t = paper_sim();
    let l = t.length();
    let end = t.point(l);
    let te = t.tangent(l);
    let ne = t.normal(l);
    for off in [-0.9, 0.0, 0.9] {
        assert!(!t.has_passed(&(end - te * 1e-6 + ne * off)));
        assert!(!t.has_passed(&(end - te * 0.5 + ne * off)));
        assert!(t.has_passed(&(end + te * 1e-6 + ne * off)));
        assert!(t.has_passed(&(end + te * 2.0 + ne * off)));
    }
    assert!(!t.has_passed(&t.point(0.0)));
    assert!(!t.has_passed(&t.point(10.0)));
    assert!(!t.has_passed(&v(-5.0, 0.0)));
    // Closed: never.
    let c = robotarium();
    for k in 0..100 {
        let s = c.length() * k as f64 / 100.0;
        assert!(!c.has_passed(&c.point(s)));
        assert!(!c.has_passed(&(c.point(s) + c.normal(s) * 0.2)));
    }
    assert!(!c.has_passed(&v(100.0, 0.0)));
}

#[test]
fn straight_extensions_beyond_open_ends() {
    let t = paper_sim();
    let l = t.length();
    let (p0, t0) = (t.point(0.0), t.tangent(0.0));
    let (pl, tl) = (t.point(l), t.tangent(l));
    for e in [0.1, 1.0, 5.0] {
        assert!((t.point(-e) - (p0 - t0 * e)).norm() < 1e-12);
        assert!((t.point(l + e) - (pl + tl * e)).norm() < 1e-12);
        assert_eq!(t.tangent(-e), t0);
        assert_eq!(t.tangent(l + e), tl);
        assert_eq!(t.curvature(-e), 0.0);
        assert_eq!(t.curvature(l + e), 0.0);
        // Points off the extension project onto it.
        let n0 = v(-t0.y, t0.x);
        let pr = t.project(&(p0 - t0 * e + n0 * 0.4));
        assert!((pr.s + e).abs() < 1e-9, "s {}", pr.s);
        assert!((pr.d_t - 0.6).abs() < 1e-9);
        let nl = v(-tl.y, tl.x);
        let pr = t.project(&(pl + tl * e - nl * 0.7));
        assert!((pr.s - (l + e)).abs() < 1e-9, "s {}", pr.s);
        assert!((pr.d_t - 0.3).abs() < 1e-9);
        assert_eq!(pr.t_c, tl);
    }
    // Continuity at the ends (natural spline: κ → 0 there).
    for s in [0.0, l] {
        assert!((t.point(s - 1e-7) - t.point(s + 1e-7)).norm() < 1e-6);
        assert!((t.tangent(s - 1e-7) - t.tangent(s + 1e-7)).norm() < 1e-6);
        assert!(t.curvature(s + 1e-7).abs() < 1e-5 && t.curvature(s - 1e-7).abs() < 1e-5);
    }
}

#[test]
fn curvature_check() {
    let bad = CurveTube::new(&circle(12, 1.0), true, HalfWidth::Constant(1.2)).unwrap();
    let e = bad.check_curvature().unwrap_err();
    assert_eq!(e.field, "half_width");
    assert!(e.message.contains("s = ") && e.message.contains("1.2"), "{}", e.message);
    let good = CurveTube::new(&circle(12, 1.0), true, HalfWidth::Constant(0.5)).unwrap();
    assert!(good.check_curvature().is_ok());
    let prof = CurveTube::new(&circle(12, 1.0), true, HalfWidth::Profile(vec![(0.0, 0.5), (3.0, 1.1)])).unwrap();
    let e = prof.check_curvature().unwrap_err();
    assert_eq!(e.field, "half_width_profile");
    assert!(paper_sim().check_curvature().is_ok());
    assert!(robotarium().check_curvature().is_ok());
    let (rmin, _) = bad.min_curvature_radius();
    assert!((rmin - 1.0).abs() < 0.05, "{rmin}");
}

#[test]
fn new_rejects_bad_input() {
    let hw = || HalfWidth::Constant(1.0);
    let e = |r: Result<CurveTube, TubeError>| r.unwrap_err();
    assert_eq!(e(CurveTube::new(&[], false, hw())).field, "waypoints");
    assert_eq!(e(CurveTube::new(&[v(0.0, 0.0)], false, hw())).field, "waypoints");
    assert_eq!(e(CurveTube::new(&[v(0.0, 0.0), v(1.0, 0.0)], true, hw())).field, "waypoints");
    // Three points with a closing repeat are only two distinct ones.
    let er = e(CurveTube::new(&[v(0.0, 0.0), v(1.0, 0.0), v(0.0, 0.0)], true, hw()));
    assert_eq!(er.field, "waypoints");
    assert!(er.message.contains("at least 3"), "{}", er.message);
    let er = e(CurveTube::new(&[v(0.0, 0.0), v(f64::NAN, 0.0), v(2.0, 0.0)], false, hw()));
    assert_eq!(er.field, "waypoints");
    assert!(er.message.contains("waypoint 1"), "{}", er.message);
    assert_eq!(e(CurveTube::new(&[v(0.0, 0.0), v(f64::INFINITY, 0.0)], false, hw())).field, "waypoints");
    let er = e(CurveTube::new(&[v(0.0, 0.0), v(1.0, 1.0), v(1.0, 1.0), v(2.0, 0.0)], false, hw()));
    assert_eq!(er.field, "waypoints");
    assert!(er.message.contains("duplicate"), "{}", er.message);
    let pts = [v(0.0, 0.0), v(1.0, 0.0)];
    for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert_eq!(e(CurveTube::new(&pts, false, HalfWidth::Constant(r))).field, "half_width");
    }
    let prof = |k: Vec<(f64, f64)>| e(CurveTube::new(&pts, false, HalfWidth::Profile(k))).field;
    assert_eq!(prof(vec![]), "half_width_profile");
    assert_eq!(prof(vec![(0.0, 1.0), (0.0, 2.0)]), "half_width_profile");
    assert_eq!(prof(vec![(1.0, 1.0), (0.5, 2.0)]), "half_width_profile");
    assert_eq!(prof(vec![(0.0, 1.0), (1.0, 0.0)]), "half_width_profile");
    assert_eq!(prof(vec![(0.0, -1.0)]), "half_width_profile");
    assert_eq!(prof(vec![(f64::NAN, 1.0)]), "half_width_profile");
    assert_eq!(prof(vec![(0.0, f64::INFINITY)]), "half_width_profile");
    // Valid ones.
    assert!(CurveTube::new(&pts, false, HalfWidth::Profile(vec![(0.3, 0.7)])).is_ok());
    assert!(CurveTube::new(&[v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)], true, hw()).is_ok());
    // new() does not run the curvature check.
    assert!(CurveTube::new(&circle(12, 1.0), true, HalfWidth::Constant(3.0)).is_ok());
    assert!(format!("{er}").starts_with("waypoints: "));
}

#[test]
fn profile_is_smooth_and_constant_outside() {
    let knots = vec![(2.0, 0.5), (5.0, 1.0), (6.0, 0.8), (15.0, 0.8), (18.0, 1.2)];
    let t =
        CurveTube::new(&[v(0.0, 0.0), v(10.0, 0.0), v(20.0, 2.0)], false, HalfWidth::Profile(knots.clone())).unwrap();
    for &(s, r) in &knots {
        assert!((t.half_width(s) - r).abs() < 1e-15);
        // Continuous value and (zero) slope at the knots.
        assert!((t.half_width(s - 1e-9) - r).abs() < 1e-9);
        assert!((t.half_width(s + 1e-9) - r).abs() < 1e-9);
        assert!(t.half_width_derivative(s - 1e-9).abs() < 1e-6);
        assert!(t.half_width_derivative(s + 1e-9).abs() < 1e-6);
    }
    assert_eq!(t.half_width(-3.0), 0.5);
    assert_eq!(t.half_width(0.0), 0.5);
    assert_eq!(t.half_width(100.0), 1.2);
    assert_eq!(t.half_width(10.0), 0.8);
    // Midpoint of a smoothstep, and monotone between knots.
    assert!((t.half_width(3.5) - 0.75).abs() < 1e-12);
    let mut prev = t.half_width(2.0);
    let mut s = 2.0;
    while s < 5.0 {
        s += 1e-3;
        let r = t.half_width(s);
        assert!(r >= prev - 1e-15 && r - prev < 1e-3 * 0.5 * 1.5 / 3.0 + 1e-12);
        prev = r;
    }
    // Derivative is the slope of the value.
    for s in [2.7, 5.4, 16.0] {
        let fd = (t.half_width(s + 1e-6) - t.half_width(s - 1e-6)) / 2e-6;
        assert!((fd - t.half_width_derivative(s)).abs() < 1e-6);
    }
    // project() reports r_t(s(p)).
    let pr = t.project(&v(3.5, 0.2));
    assert!((pr.r_t - t.half_width(pr.s)).abs() < 1e-15);
    assert!((pr.d_t - (pr.r_t - pr.offset.norm())).abs() < 1e-15);
    assert!(pr.s > 3.0 && pr.s < 4.0 && pr.r_t > 0.6 && pr.r_t < 0.9, "{pr:?}");
}

#[test]
fn evaluation_is_continuous_in_s() {
    for t in [paper_sim(), robotarium(), sine_tube()] {
        let l = t.length();
        let h = 1e-4;
        let mut s = -0.2;
        let (mut p, mut tg, mut k) = (t.point(s), t.tangent(s), t.curvature(s));
        while s < l + 0.2 {
            s += h;
            let (p2, tg2, k2) = (t.point(s), t.tangent(s), t.curvature(s));
            assert!(((p2 - p).norm() - h).abs() < 1e-9, "|Δγ| {} at s = {s}", (p2 - p).norm());
            assert!((tg2 - tg).norm() < 5.0 * h, "tangent jump at s = {s}");
            assert!((k2 - k).abs() < 0.05, "curvature jump {k} → {k2} at s = {s}");
            assert!((tg2.norm() - 1.0).abs() < 1e-12);
            assert!((t.normal(s) - v(-tg2.y, tg2.x)).norm() < 1e-15);
            p = p2;
            tg = tg2;
            k = k2;
        }
    }
}

#[test]
fn table_is_dense_and_arc_length() {
    for t in [paper_sim(), robotarium(), sine_tube()] {
        let smp: Vec<_> = t.samples().collect();
        assert_eq!(smp[0].s, 0.0);
        for w in smp.windows(2) {
            let ds = w[1].s - w[0].s;
            assert!(ds > 0.0 && ds <= TABLE_SPACING_MAX + 1e-12);
            // Chord ≈ arc over 1 cm.
            let chord = (w[1].point - w[0].point).norm();
            assert!(ds - chord >= -1e-12 && ds - chord < 1e-6);
        }
        // Waypoints lie on the curve.
        for w in t.waypoints() {
            let pr = t.project(w);
            assert!(pr.offset.norm() < 1e-9, "waypoint {w:?} off the curve by {}", pr.offset.norm());
        }
    }
}

#[test]
fn no_nan_far_away_or_on_the_curve() {
    let tubes = [
        paper_sim(),
        robotarium(),
        sine_tube(),
        CurveTube::new(&circle(12, 5.0), true, HalfWidth::Constant(1.0)).unwrap(),
    ];
    for t in &tubes {
        for far in [30.0, 1e3, 1e6, 1e12, 1e100, 1e300] {
            for (cx, cy) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (0.6, -0.8), (-0.7, 0.7)] {
                let pr = t.project(&v(cx * far, cy * far));
                assert_finite(&pr);
                assert!(pr.d_t < 0.0);
            }
        }
        for smp in t.samples().step_by(7) {
            let pr = t.project(&smp.point);
            assert_finite(&pr);
            assert!(pr.offset.norm() < 1e-9);
            assert!((pr.d_t - t.half_width(pr.s)).abs() < 1e-9);
        }
        let l = t.length();
        for k in 0..333 {
            let s = l * k as f64 / 333.0 + 0.001_234;
            let pr = t.project(&t.point(s));
            assert_finite(&pr);
            assert!(pr.offset.norm() < 1e-9);
        }
        // Degenerate spots: the centre of a circle, points of the medial axis.
        assert_finite(&t.project(&v(0.0, 0.0)));
        assert_finite(&t.project(&v(10.0, 0.0)));
    }
    // Centre of a circle: every point is nearest; the answer is still a foot on the curve.
    let c = &tubes[3];
    let pr = c.project(&v(0.0, 0.0));
    assert!((pr.offset.norm() - 5.0).abs() < 2e-3);
    assert!(pr.offset.norm() <= c.samples().map(|s| s.point.norm()).fold(f64::INFINITY, f64::min) + 1e-12);
}

#[test]
fn projection_is_deterministic_and_clone_is_equal() {
    let t = paper_sim();
    let u = t.clone();
    let mut rng = Lcg(11);
    for _ in 0..200 {
        let p = v(-5.0 + 30.0 * rng.next(), -6.0 + 12.0 * rng.next());
        assert_eq!(t.project(&p), t.project(&p));
        assert_eq!(t.project(&p), u.project(&p));
    }
    let dbg = format!("{t:?}");
    assert!(dbg.len() < 1000 && dbg.contains("length"));
}

#[test]
fn outside_grid_fallback_agrees_with_brute_force() {
    for t in [paper_sim(), robotarium()] {
        let mut rng = Lcg(5);
        for _ in 0..200 {
            let ang = 2.0 * PI * rng.next();
            let rad = 10.0 + 40.0 * rng.next();
            let p = v(rad * ang.cos() + 10.0, rad * ang.sin());
            let pr = t.project(&p);
            let (bd, _) = brute_nearest(&t, &p);
            let dist = pr.offset.norm();
            assert!(dist <= bd + 1e-9, "{dist} > {bd}");
            if (0.0..=t.length()).contains(&pr.s) {
                assert!(pr.offset.dot(&pr.t_c).abs() < 1e-8 * (1.0 + dist));
            }
        }
    }
}

#[test]
fn builtin_tube_report() {
    let a = paper_sim();
    let (ra, sa) = a.min_curvature_radius();
    println!("paper-sim: L = {:.4} m, min curvature radius {ra:.4} m at s = {sa:.3} m", a.length());
    assert!((20.0..=28.0).contains(&a.length()));
    assert!(ra >= 2.5);
    let b = robotarium();
    let (rb, sb) = b.min_curvature_radius();
    println!("robotarium: L = {:.4} m, min curvature radius {rb:.4} m at s = {sb:.3} m", b.length());
    assert!(rb > 0.3);
}
