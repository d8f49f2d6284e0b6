//! `CurveTube::project_uncached` on the `paper-sim` tube (open, r_t = 1 m, ≈ 21 m), for points
//! spread inside the tube (s uniform on [0, L], lateral offset uniform on ±0.95 r_t) and far
//! outside; `project` through the memo; `CurveTube::new` (the grid's cells are filled lazily,
//! so this is the build a process pays at start-up).
//! Run: `cargo bench -p swarm-runtime --bench tube`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use swarm_runtime::model::tube::{CurveTube, HalfWidth};
use swarm_runtime::Vector2;

fn paper_sim() -> CurveTube {
    let wp = [(0.0, 0.0), (5.0, 1.2), (10.0, -0.8), (15.0, 0.8), (20.0, 0.0)];
    let wp: Vec<_> = wp.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
    CurveTube::new(&wp, false, HalfWidth::Constant(1.0)).expect("paper-sim tube")
}

/// `n` points inside the tube, lateral offset uniform on ±`frac`·r_t, from a fixed-seed LCG
/// (deterministic).
fn points(t: &CurveTube, n: usize, frac: f64) -> Vec<Vector2<f64>> {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let s = t.length() * next();
            let off = frac * (2.0 * next() - 1.0);
            t.point(s) + t.normal(s) * off
        })
        .collect()
}

fn bench_project(c: &mut Criterion) {
    let tube = paper_sim();
    let pts = points(&tube, 1024, 0.95);
    let mut i = 0usize;
    // Without the memo (1024 points cycling would partly hit it): the projection itself.
    c.bench_function("project/paper-sim/inside", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(tube.project_uncached(black_box(&pts[i])))
        })
    });
    let far: Vec<_> = pts.iter().map(|p| p * 3.0 + Vector2::new(-20.0, 15.0)).collect();
    c.bench_function("project/paper-sim/outside-grid", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(tube.project_uncached(black_box(&far[i])))
        })
    });
    // Within 0.3 r_t of the axis, where most points take the certified fast path.
    let axis = points(&tube, 1024, 0.3);
    c.bench_function("project/paper-sim/near-axis", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(tube.project_uncached(black_box(&axis[i])))
        })
    });
    // Through the memo, each point twice in a row (as a world step: finishing line, metrics);
    // 65 536 points, so the first call misses the 1024-slot memo.
    let many = points(&tube, 1 << 16, 0.95);
    c.bench_function("project/paper-sim/memo-twice", |b| {
        b.iter(|| {
            i = (i + 1) & 0xffff;
            black_box(tube.project(black_box(&many[i])));
            black_box(tube.project(black_box(&many[i])))
        })
    });
    c.bench_function("new/paper-sim", |b| b.iter(|| black_box(paper_sim())));
}

criterion_group!(benches, bench_project);
criterion_main!(benches);
