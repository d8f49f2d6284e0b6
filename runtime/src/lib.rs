//! Shared library of the swarm runtime, in layers:
//!
//! * [`model`] — scenarios, the curve virtual tube, metrics and fault logic (pure);
//! * [`wire`] — the message contract: payload types, the layout table, schemas, generators;
//! * `ipc` — iceoryx2 domains, services, ports, pacing and waiting (feature `ipc`, default);
//! * [`node`] — the child side of the launcher protocol, statistics and latency files.
//!
//! The old flat paths (`swarm_runtime::scenario`, `::tube`, `::launch`, …) stay available as
//! re-exports. Every process links this crate; formulas live here exactly once. Without the
//! default feature `ipc` the crate builds without iceoryx2, libc and ctrlc (`model`, `wire`,
//! and the pure part of `node`: arguments, control frames, statistics, latency).

#[cfg(feature = "ipc")]
pub mod ipc;
pub mod model;
pub mod node;
pub mod wire;

pub use model::{faults, link, metrics, progress, scenario, tube};
pub use node as launch;
pub use node::latency;
pub use wire::{contract, msg, schema};

pub use nalgebra::Vector2;
