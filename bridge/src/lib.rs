//! `swarm_bridge`: forwards chosen swarm services between one host's iceoryx2 domain and a Zenoh
//! session, so that agents, sensors and the world can run on different hosts.
//!
//! * Key expressions `swarm/<domain>/<service less "swarm/">` ([`keys`]); a message's payload
//!   is 1..n whole samples, their bytes exactly as the message contract lays them out, with a
//!   9-byte attachment (wake-up flag, send time; [`forward`]).
//! * A service flows one way: exported (local subscriber → Zenoh) on the host of its publisher,
//!   imported (Zenoh → local publisher) elsewhere. The bridge takes the exclusive publisher slot
//!   of an imported service only once the peer reports a live publisher for it, and refuses if
//!   a local process already owns it.
//! * At connect, and then every [`hello::HELLO_EVERY`], bridges exchange hellos ([`hello`]):
//!   contract hash (a peer of another contract is refused), live services and a clock sample
//!   (NTP-style offset and uncertainty).
//! * Link faults on the sending side ([`link`]): the scenario's `[link]` table; its loss is the
//!   runtime's pure function, modelled by the receivers in lock-step.

#![warn(missing_docs)]
#![allow(missing_docs)]

mod bridge;
pub mod certs;
pub mod config;
mod error;
pub mod forward;
mod gate;
pub mod hello;
pub mod keys;
pub mod link;
pub mod node;
mod ports;
mod shared;
pub mod stamps;
pub mod trust;

pub use bridge::{Bridge, BridgeReport, RunEvent};
pub use config::{BridgeConfig, RunRole, ZenohMode, ZenohOptions};
pub use error::BridgeError;
pub use keys::Service;
pub use link::{LinkCount, LinkSpec};
pub use trust::TlsFiles;
/// The Zenoh crate this bridge is built on (for outside clients and tests).
pub use zenoh;
