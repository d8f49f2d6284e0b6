//! Shared library of the swarm runtime: the message contract, scenarios, the curve virtual tube
//! and the run metrics. Every process links it; formulas live here exactly once.

pub mod contract;
pub mod faults;
pub mod ipc;
pub mod latency;
pub mod launch;
pub mod metrics;
pub mod msg;
pub mod scenario;
pub mod schema;
pub mod tube;

pub use nalgebra::Vector2;
