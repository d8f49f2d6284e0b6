//! One `VectorField::step` with 10 neighbours, paper-sim parameters, robust controller.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;
use swarm_robot_agent::VectorField;
use swarm_runtime::model::scenario::{ControllerParams, Scenario};
use swarm_runtime::model::tube::Projection;
use swarm_runtime::wire::msg::NeighborRel;

fn paper_sim() -> ControllerParams {
    Scenario::paper_sim().controller
}

fn bench_step(c: &mut Criterion) {
    // p̂ near the wall of a straight tube (u3 active), 10 neighbours spread over all bands
    let p_hat = Vector2::new(2.0, 0.75);
    let m = Vector2::new(2.0, 0.0);
    let frame = Projection {
        s: 2.0,
        t_c: Vector2::new(1.0, 0.0),
        n: Vector2::new(0.0, 1.0),
        m,
        r_t: 1.0,
        offset: p_hat - m,
        d_t: 1.0 - 0.75,
    };
    let neighbors: Vec<NeighborRel> = (0..10)
        .map(|k| {
            let a = 0.63 * k as f64;
            let r = 0.35 + 0.16 * k as f64; // 0.35 … 1.79 m: avoidance, gap and cohesion bands
            NeighborRel { p: [r * a.cos(), r * a.sin()], v: [0.1 * a.sin(), -0.05 * a.cos()] }
        })
        .collect();
    let mut ctrl = VectorField::new(paper_sim(), 0.02);
    let v_hat = Vector2::new(0.8, -0.1);
    c.bench_function("controller_step_10_neighbors", |b| {
        b.iter(|| ctrl.step(black_box(&frame), black_box(v_hat), black_box(&neighbors), black_box(true)))
    });
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
