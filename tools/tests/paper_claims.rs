//! The paper's claims (docs/MODEL.md §4), reproduced with the in-process reference simulation.

use swarm_runtime::model::scenario::{ControllerKind, FeedForward, Scenario, StartSpec, Terms};
use swarm_sim::{self, Sim};

fn paper(kind: ControllerKind, seed: u64, noise: bool) -> Scenario {
    let mut sc = Scenario::paper_sim();
    sc.controller.kind = kind;
    sc.seed = seed;
    sc.noise.enabled = noise;
    sc
}

/// Claim (a), Theorems 1–2: without noise every robot passes, no collision, no boundary contact.
#[test]
fn claim_a_no_noise_all_pass_safely() {
    let mut passed_at = Vec::new();
    for kind in [ControllerKind::Original, ControllerKind::Robust] {
        let prep = paper(kind, 1, false).prepare().unwrap();
        let (s, _) = swarm_sim::run(&prep, None, false).unwrap();
        eprintln!("{kind:?}: {s:?}");
        assert_eq!(s.collisions, 0, "{kind:?} collided");
        assert_eq!(s.dt_all_min, 0.0, "{kind:?} touched the boundary: d_t,all reached {}", s.dt_all_min);
        assert_eq!(s.dt_all_integral, 0.0);
        assert!(s.min_separation_m.unwrap() >= 2.0 * 0.2, "{kind:?} min separation {:?}", s.min_separation_m);
        assert_eq!(s.passed, 6, "{kind:?}: only {} of 6 passed within 33 s", s.passed);
        assert!(s.all_passed_at_s.unwrap() <= 33.0);
        passed_at.push(s.all_passed_at_s);
    }
    eprintln!("all passed at: original {:?}, robust {:?}", passed_at[0], passed_at[1]);
}

/// Theorem 2 at every swarm size: without noise, with the built-in feed-forward (filtered,
/// τ = 0.2 s) and k_v, neither controller collides or touches the boundary at M = 6, 10, 25 in
/// `paper-sim` and `robotarium` (the twelve runs on parallel threads).
#[test]
fn ideal_case_is_safe_at_every_swarm_size() {
    let mut cases = Vec::new();
    for base in [Scenario::paper_sim(), Scenario::robotarium()] {
        for m in [6, 10, 25] {
            for kind in [ControllerKind::Original, ControllerKind::Robust] {
                let mut sc = base.clone();
                sc.robots = m;
                sc.controller.kind = kind;
                sc.noise.enabled = false;
                cases.push(sc);
            }
        }
    }
    let summaries: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = cases
            .iter()
            .map(|sc| s.spawn(move || swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap().0))
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (sc, s) in cases.iter().zip(&summaries) {
        let what = format!("{} M = {} {}", sc.name, sc.robots, s.controller);
        eprintln!(
            "{what}: collisions {}, min separation {:?}, passed {}, median progress {:.3}",
            s.collisions, s.min_separation_m, s.passed, s.median_progress_fraction
        );
        assert_eq!(s.collisions, 0, "{what} collided");
        assert!(s.min_separation_m.unwrap() >= 2.0 * sc.controller.r_s, "{what}: {:?}", s.min_separation_m);
        assert_eq!(s.dt_all_min, 0.0, "{what} touched the boundary");
    }
}

/// Claim (b): with the paper's drift, `robust` keeps robots inside better than `original`.
#[test]
fn claim_b_robust_keeps_robots_inside_better() {
    let seeds = 20;
    let mut better = 0;
    let (mut sum_o, mut sum_r) = (0.0, 0.0);
    for seed in 1..=seeds {
        let o = swarm_sim::run(&paper(ControllerKind::Original, seed, true).prepare().unwrap(), None, false).unwrap().0;
        let r = swarm_sim::run(&paper(ControllerKind::Robust, seed, true).prepare().unwrap(), None, false).unwrap().0;
        eprintln!("seed {seed}: original {:.4} robust {:.4}", o.dt_all_integral, r.dt_all_integral);
        sum_o += o.dt_all_integral;
        sum_r += r.dt_all_integral;
        better += (r.dt_all_integral < o.dt_all_integral) as u32;
    }
    eprintln!(
        "mean original {:.4}, robust {:.4}, robust better on {better}/{seeds}",
        sum_o / seeds as f64,
        sum_r / seeds as f64
    );
    assert!(sum_r < sum_o, "robust mean ∫|d_t,all| {} is not below original {}", sum_r / 20.0, sum_o / 20.0);
    assert!(better >= 16, "robust better on only {better} of {seeds} seeds");
}

/// Stationary per-axis variance of the true velocities (after `burn_in_s`).
fn velocity_variance(sc: &Scenario, burn_in_s: f64) -> f64 {
    let prep = sc.prepare().unwrap();
    let mut sim = Sim::new(&prep, false);
    let burn = (burn_in_s / sc.timing.physics_dt_s) as u64;
    let (mut sum, mut sum2, mut n) = (0.0, 0.0, 0u64);
    while !sim.done() {
        sim.step(None).unwrap();
        if sim.world().step() > burn {
            for r in sim.world().robots() {
                for x in [r.v.x, r.v.y] {
                    sum += x;
                    sum2 += x * x;
                    n += 1;
                }
            }
        }
    }
    let mean = sum / n as f64;
    sum2 / n as f64 - mean * mean
}

/// The stationary per-axis velocity variance that the sampled loop of this test must show, from
/// its closed form (docs/PAPER.md (c)), independent of the controller code: one velocity mode of
/// loop gain `g` (g = 1: the original law a = −k_v·v̂, and the swarm's mean velocity under u5;
/// g = 1 + k5·N: the N − 1 other modes of the complete neighbour graph) is the AR(1) recursion
/// v ← (1 − k_v·T·g)·v − k_v·T·n per control period T, the noise n of variance `sigma_v` held
/// over the period, whose stationary variance at the ticks is P = k_v·T·σ_v / (g·(2 − k_v·T·g));
/// sampled after each physics step s = dt, 2·dt, …, T into the period (as the test samples),
/// v(s) = (1 − s·k_v·g)·v − s·k_v·n. T → 0 gives P ∝ 1/(2g), and with it Lemma 2's ratio.
fn sampled_mode_variance(g: f64, k_v: f64, period: f64, dt: f64, sigma_v: f64) -> f64 {
    let p = k_v * period * sigma_v / (g * (2.0 - k_v * period * g));
    let steps = (period / dt).round() as u32;
    let sum: f64 = (1..=steps)
        .map(|m| {
            let s = m as f64 * dt;
            (1.0 - s * k_v * g).powi(2) * p + (s * k_v).powi(2) * sigma_v
        })
        .sum();
    sum / steps as f64
}

/// One Lemma 2 case with `n` robots: the measured variances and the sampled loop's closed form.
struct Lemma2 {
    var_original: f64,
    var_robust: f64,
    /// The closed form of the sampled loop (`sampled_mode_variance`): original, robust.
    exact: (f64, f64),
    /// Lemma 2's continuous-time ratio (k5+1)/(k5·N+1).
    lemma: f64,
}

/// Lemma 2's case with `n` robots. Its precondition — every robot within r_d of every other, all
/// the time — holds by construction: r_d = 1 km (with the default 2 m, random-walking pairs at
/// N = 2 were beyond r_d 25–70 % of the time on some seeds, and the ratio drifted towards 1).
fn lemma2(n: usize, seed: u64) -> Lemma2 {
    let mut base = Scenario::paper_sim();
    base.name = "lemma2".into();
    base.seed = seed;
    base.controller.r_d = 1e3;
    base.robots = n;
    base.duration_s = 400.0;
    base.noise.sigma_p = 0.0;
    base.noise.sigma_v = 1.0;
    base.controller.v_m = 1e6; // saturation never engages
    base.controller.feedforward = FeedForward::Off;
    // A closed circular tube (no finishing line), robots in a cluster much smaller than r_d.
    base.tube.waypoints = (0..16)
        .map(|k| {
            let th = k as f64 * std::f64::consts::TAU / 16.0;
            [30.0 * th.cos(), 30.0 * th.sin()]
        })
        .collect();
    base.tube.closed = true;
    base.tube.half_width = Some(5.0);
    base.start = StartSpec::Grid { cols: 3, spacing_m: 0.5, s0_m: 0.0 };
    let mut original = base.clone();
    original.controller.kind = ControllerKind::Original;
    original.controller.terms = Terms { u1: false, u2: false, u3: false, u4: false, u5: false };
    let mut robust = base.clone();
    robust.controller.kind = ControllerKind::Robust;
    robust.controller.terms = Terms { u1: false, u2: false, u3: false, u4: false, u5: true };
    let (k5, k_v) = (base.controller.k5, base.controller.k_v);
    let (period, dt, sigma_v) = (base.timing.control_period_s, base.timing.physics_dt_s, base.noise.sigma_v);
    let mode = |g: f64| sampled_mode_variance(g, k_v, period, dt, sigma_v);
    let exact_o = mode(1.0);
    let exact_r = (mode(1.0) + (n as f64 - 1.0) * mode(1.0 + k5 * n as f64)) / n as f64;
    let case = Lemma2 {
        var_original: velocity_variance(&original, 10.0),
        var_robust: velocity_variance(&robust, 10.0),
        exact: (exact_o, exact_r),
        lemma: (k5 + 1.0) / (k5 * n as f64 + 1.0),
    };
    eprintln!(
        "N = {n}, seed {seed}: var original {:.5} (sampled loop {:.5}), robust {:.5} ({:.5}); ratio {:.4}, \
         sampled loop {:.4}, Lemma 2 {:.4}",
        case.var_original,
        exact_o,
        case.var_robust,
        exact_r,
        case.var_robust / case.var_original,
        exact_r / exact_o,
        case.lemma
    );
    case
}

/// Claim (c), Lemma 2: with only u5 acting (no feedforward, no position noise, saturation never
/// engaged), N robots all within r_d: var(robust)/var(original) = (k5+1)/(k5·N+1) in continuous
/// time. The controller runs sampled (T = 20 ms, zero-order hold), which raises the ratio by a
/// known amount (+0.4 % at N = 2 to +3.9 % at N = 10, docs/PAPER.md (c)): each measured
/// variance and ratio must match the sampled loop's closed form within 10 % (the spread of a
/// 390 s estimate is a few per cent), for every N of {2, 4, 6, 10} and every seed of 1–3 (the
/// runs on parallel threads); the closed form itself must tend to Lemma 2 (within 5 % here).
#[test]
fn claim_c_lemma2_velocity_variance_ratio() {
    let cases: Vec<(usize, u64)> =
        [2usize, 4, 6, 10].iter().flat_map(|&n| (1..=3).map(move |seed| (n, seed))).collect();
    let results: Vec<Lemma2> = std::thread::scope(|s| {
        let hs: Vec<_> = cases.iter().map(|&(n, seed)| s.spawn(move || lemma2(n, seed))).collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let near = |measured: f64, expected: f64, tol: f64| (measured / expected - 1.0).abs() < tol;
    for ((n, seed), c) in cases.iter().zip(results) {
        let (ratio, exact_ratio) = (c.var_robust / c.var_original, c.exact.1 / c.exact.0);
        assert!(
            near(c.var_original, c.exact.0, 0.10),
            "N = {n}, seed {seed}: original {} vs {}",
            c.var_original,
            c.exact.0
        );
        assert!(near(c.var_robust, c.exact.1, 0.10), "N = {n}, seed {seed}: robust {} vs {}", c.var_robust, c.exact.1);
        assert!(near(ratio, exact_ratio, 0.10), "N = {n}, seed {seed}: ratio {ratio} vs sampled loop {exact_ratio}");
        assert!(near(exact_ratio, c.lemma, 0.05), "N = {n}: sampled loop {exact_ratio} vs Lemma 2 {}", c.lemma);
    }
}

/// Beyond the paper (docs/PAPER.md (d)): a narrowing to a half-width of 0.5 m
/// (`examples/scenarios/narrowing.toml`, no noise, 60 s). `original` passes it safely; `robust`
/// jams at its entrance, safe but never through, and without its cohesion term u4 it passes.
/// A finding, pinned so that a change of the controllers that alters it updates docs/PAPER.md.
#[test]
fn finding_the_cohesion_term_jams_robust_at_a_narrowing() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenarios/narrowing.toml");
    let base = Scenario::load(path).unwrap();
    let run = |kind: ControllerKind, u4: bool| {
        let mut sc = base.clone();
        sc.controller.kind = kind;
        sc.controller.terms.u4 = u4;
        sc.noise.enabled = false;
        swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap().0
    };
    let original = run(ControllerKind::Original, false);
    let robust = run(ControllerKind::Robust, true);
    let robust_no_u4 = run(ControllerKind::Robust, false);
    for (what, s) in [("original", &original), ("robust", &robust), ("robust without u4", &robust_no_u4)] {
        eprintln!(
            "{what}: passed {}, median progress {:.3}, collisions {}",
            s.passed, s.median_progress_fraction, s.collisions
        );
        assert_eq!(s.collisions, 0, "{what} collided");
        assert_eq!(s.dt_all_min, 0.0, "{what} touched the boundary");
    }
    assert_eq!(original.passed, 6, "original passes the narrowing");
    assert_eq!(robust_no_u4.passed, 6, "robust without u4 passes the narrowing");
    assert_eq!(robust.passed, 0, "robust jams");
    // the narrowing begins at s = 10 m of the 26 m tube: the jam is at its entrance
    assert!(robust.median_progress_fraction < 0.55, "robust got {:.3} of the way", robust.median_progress_fraction);
}
