//! Parameter sets and hand-built tube frames shared by the unit tests.

use nalgebra::Vector2;
use swarm_runtime::model::scenario::{ControllerParams, Scenario};
use swarm_runtime::model::tube::Projection;
use swarm_runtime::wire::msg::NeighborRel;

/// The paper's simulation parameters (docs/MODEL.md §4) from the built-in scenario, robust controller,
/// k_v = 2, with the feed-forward on (the tests exercise it).
pub fn paper_sim() -> ControllerParams {
    ControllerParams {
        feedforward: swarm_runtime::model::scenario::FeedForward::Backward,
        ..Scenario::paper_sim().controller
    }
}

/// The paper's Robotarium parameters (docs/MODEL.md §4) from the built-in scenario, feed-forward on.
pub fn robotarium() -> ControllerParams {
    ControllerParams {
        feedforward: swarm_runtime::model::scenario::FeedForward::Backward,
        ..Scenario::robotarium().controller
    }
}

/// The sources' §9 sanity set: r_s = 0.5, r_a = 0.7, ε = 1e-6, all gains 1.
pub fn sources_sanity() -> ControllerParams {
    ControllerParams {
        k2: 1.0,
        k3: 1.0,
        k4: 1.0,
        k5: 1.0,
        r_s: 0.5,
        r_a: 0.7,
        r_c: 1.5,
        r_d: 3.0,
        v_m: 3.0,
        ..paper_sim()
    }
}

/// Frame of a point p in a straight tube along +x with axis y = 0 and half-width r_t.
pub fn straight_frame(p: Vector2<f64>, r_t: f64) -> Projection {
    let m = Vector2::new(p.x, 0.0);
    let offset = p - m;
    Projection {
        s: p.x,
        t_c: Vector2::new(1.0, 0.0),
        n: Vector2::new(0.0, 1.0),
        m,
        r_t,
        offset,
        d_t: r_t - offset.y.abs(),
    }
}

/// Frame of a point p in a straight tube with unit tangent t (axis through the origin).
pub fn rotated_frame(p: Vector2<f64>, t: Vector2<f64>, r_t: f64) -> Projection {
    let n = Vector2::new(-t.y, t.x);
    let along = p.dot(&t);
    let m = t * along;
    let offset = p - m;
    Projection { s: along, t_c: t, n, m, r_t, offset, d_t: r_t - offset.norm() }
}

/// A neighbour record from p̃_ij and ṽ_ij.
pub fn rel(p: Vector2<f64>, v: Vector2<f64>) -> NeighborRel {
    NeighborRel { p: [p.x, p.y], v: [v.x, v.y] }
}
