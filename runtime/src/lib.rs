//! Shared library of the swarm runtime, in layers:
//!
//! * [`model`] — scenarios, the curve virtual tube, metrics and fault logic (pure);
//! * [`wire`] — the message contract: payload types, the layout table, schemas, generators;
//! * `ipc` — iceoryx2 domains, services, ports, pacing and waiting (feature `ipc`, default);
//! * [`protocol`] — the child side of the launcher protocol: arguments, control frames, real-time
//!   settings;
//! * [`report`] — what a process writes about itself: statistics, latency, atomic files.
//!
//! Every process links this crate; formulas live here exactly once. Without the default feature
//! `ipc` the crate builds without iceoryx2, libc and ctrlc (`model`, `wire`, and the pure parts
//! of `protocol` and `report`).

#[cfg(feature = "ipc")]
pub mod ipc;
pub mod model;
pub mod protocol;
pub mod report;
pub mod wire;

pub use nalgebra::Vector2;
