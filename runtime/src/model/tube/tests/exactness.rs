use super::*;

#[test]
fn the_projection_memo_returns_exactly_the_uncached_value_per_tube() {
    let (a, b) = (paper_sim(), sine_tube());
    let mut rng = 0x1234_5678_u64;
    let mut next = || {
        rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..3000 {
        let p = v(-2.0 + 24.0 * next(), -3.0 + 6.0 * next());
        for _ in 0..2 {
            // the same point on two tubes: each gets its own
            assert_eq!(a.project(&p), a.project_uncached(&p));
            assert_eq!(b.project(&p), b.project_uncached(&p));
        }
        // a clone is the same geometry: the memo may serve it
        assert_eq!(a.clone().project(&p), a.project_uncached(&p));
    }
}

#[test]
fn projections_are_bit_identical_to_the_recorded_reference() {
    // Digests recorded with the projection as it was before the lazy grid and the faster scan
    // (commit abb5543): any change to any bit of any projection changes them.
    let cases: [(&str, CurveTube, &str); 4] = [
        ("paper-sim", paper_sim(), "5d9588324674a4d9"),
        ("robotarium", robotarium(), "0751b74d670ea0c5"),
        ("sine", sine_tube(), "eb0013a90f688cae"),
        ("hairpin", hairpin(), "168803eb189fd846"),
    ];
    let mut got = Vec::new();
    for (name, t, want) in cases {
        let pts = probe_points(&t, 0x5eed, 60_000);
        got.push((name, projection_digest(&t, &pts), want));
    }
    for (name, g, w) in &got {
        eprintln!("{name}: {g} (want {w})");
    }
    assert!(got.iter().all(|(_, g, w)| g == w), "projection digests changed: {got:?}");
}

#[test]
fn the_grid_is_filled_lazily_and_the_fill_order_changes_no_bit() {
    let t = paper_sim();
    assert_eq!(t.cells_computed(), 0, "a new tube computes no grid cell");
    let p = t.point(3.0) + t.normal(3.0) * 0.4;
    let first = t.project_uncached(&p);
    assert_eq!(t.cells_computed(), 1);
    assert_eq!(t.project_uncached(&p), first);
    t.project_uncached(&v(500.0, -300.0)); // outside the grid: no cell
    assert_eq!(t.cells_computed(), 1);
    // Two tubes filling their cells in opposite orders return the same bits.
    let u = paper_sim();
    let pts = probe_points(&t, 77, 4000);
    let fwd: Vec<_> = pts.iter().map(|q| t.project_uncached(q)).collect();
    let mut bwd: Vec<_> = pts.iter().rev().map(|q| u.project_uncached(q)).collect();
    bwd.reverse();
    assert_eq!(fwd, bwd);
    assert!(t.cells_computed() > 100, "{} cells", t.cells_computed());
}

#[test]
fn the_certified_fast_path_equals_the_full_scan_bit_for_bit() {
    // Random points of every kind (inside, at the walls, on the curve, far outside, near the
    // medial line), on tubes with and without close branches: the result through the fast path
    // is the full scan's, every bit; and the fast path does certify most points inside a tube.
    for (name, t) in
        [("paper-sim", paper_sim()), ("robotarium", robotarium()), ("sine", sine_tube()), ("hairpin", hairpin())]
    {
        let pts = probe_points(&t, 0xfa57, 60_000);
        let mut fast = 0;
        for p in &pts {
            assert_eq!(t.project_uncached(p), t.project_full_scan(p), "{name}: p = {p:?}");
            fast += t.grid_cell(p).and_then(|c| t.nearest_fast(p, c)).is_some() as usize;
        }
        // Inside-the-tube probes are a sixth of the points; most of them must certify.
        assert!(fast * 10 > pts.len(), "{name}: only {fast} of {} certified", pts.len());
    }
}

#[test]
fn the_window_certificates_of_one_pass_equal_those_computed_one_by_one() {
    for (name, t) in
        [("paper-sim", paper_sim()), ("robotarium", robotarium()), ("sine", sine_tube()), ("hairpin", hairpin())]
    {
        assert!(t.windows_match_one_by_one(), "{name}");
    }
}

#[test]
fn the_warm_started_descent_along_trajectories_equals_the_full_scan_bit_for_bit() {
    // Robots walking the tube as a simulation moves them (0.2–0.7 mm a step, weaving from wall
    // to wall and out to 1.2 r_t, projected in turn): every descent starts where its cell's last
    // one ended, often another robot's foot, and the result is still the full scan's, every bit.
    for (name, t) in
        [("paper-sim", paper_sim()), ("robotarium", robotarium()), ("sine", sine_tube()), ("hairpin", hairpin())]
    {
        let robots = 5;
        let (mut fast, mut all) = (0, 0);
        for k in 0..30_000 {
            for r in 0..robots {
                let s = 0.1 + 0.7 * r as f64 + k as f64 * (0.0002 + 0.0001 * r as f64);
                let w = (k as f64 * (0.0003 + 0.00007 * r as f64)).fract();
                let lateral = 1.2 * t.half_width(s) * (4.0 * (w - 0.5).abs() - 1.0);
                let p = t.point(s) + t.normal(s) * lateral;
                assert_eq!(t.project_uncached(&p), t.project_full_scan(&p), "{name}: robot {r}, step {k}, p = {p:?}");
                fast += t.grid_cell(&p).and_then(|c| t.nearest_fast(&p, c)).is_some() as usize;
                all += 1;
            }
        }
        // The fast path must be exercised (robotarium's tight ellipse, walked out to 1.2 r_t,
        // certifies about 40 % of its points, paper-sim most of them).
        eprintln!("{name}: {fast} of {all} certified");
        assert!(fast * 4 > all, "{name}: only {fast} of {all} certified");
    }
}
