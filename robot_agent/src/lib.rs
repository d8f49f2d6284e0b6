//! The paper's original and robust vector-field controllers (docs/MODEL.md §4).
//!
//! - [`smooth`]: δ, σ, s, sat and their derivatives;
//! - [`potential`]: the potentials V_m, V_t, V_a and their derivatives;
//! - [`terms`]: the terms u1..u5, the floors of the singular regions, v_c;
//! - [`controller`]: the acceleration law a_c = k_v·(v_c − v̂) + v̇_c (eq. AccNoVA);
//! - [`law`]: the control-law API ([`law::Controller`]: a tick's estimate, neighbours and
//!   scenario in, a_c out), with the paper's `original` and `robust` as two implementations;
//! - [`inputs`]: validation of the input samples, stream deadlines, the brake/hold fallbacks;
//! - [`task`]: robot i's agent per control tick ([`task::Agent`]), pure, as both the process
//!   and the simulation run it;
//! - [`node`]: the `robot_agent` process side (iceoryx2 ports, realtime and lock-step loops).
//!
//! Robot i evaluates the tube terms at its own estimate p̂_i (the caller passes the tube
//! projection of p̂_i) and the relative terms from the relative sensor's (p̃_ij, ṽ_ij).

pub mod controller;
pub mod inputs;
pub mod law;
#[cfg(feature = "ipc")]
pub mod node;
pub mod potential;
pub mod smooth;
pub mod task;
pub mod terms;

#[cfg(test)]
mod test_support;

pub use controller::{ControlOutput, VectorField};
pub use law::{Action, Controller, Tick};
pub use potential::{dv_a_ij, dv_m_ij, dv_t_i, v_a_ij, v_m_ij, v_t_i, Barrier};
pub use smooth::{ddelta, delta, ds, dsigma, s, sat, sigma};
pub use terms::{d_t_floor, dist_floor, terms, velocity_command, TermValues, DIST_FLOOR_REL, D_T_FLOOR_REL};

use swarm_runtime::model::tube::CurveTube;
use swarm_runtime::wire::msg::NeighborRel;
use swarm_runtime::Vector2;

/// One control tick of robot i, as both the `robot_agent` process and the reference simulation
/// run it: project the robot's own estimate p̂ onto the tube, then step the controller.
pub fn control_tick(
    ctrl: &mut VectorField,
    tube: &CurveTube,
    p_hat: Vector2<f64>,
    v_hat: Vector2<f64>,
    neighbors: &[NeighborRel],
    active: bool,
) -> ControlOutput {
    let frame = tube.project(&p_hat);
    ctrl.step(&frame, v_hat, neighbors, active)
}
