//! The wire layer: what travels between the processes, as data. Builds without iceoryx2.
//!
//! * [`layout`] — the layout table and the `payload!` macro that declares each payload struct
//!   together with its row of the table;
//! * [`msg`] — the payload types and the contract's constants;
//! * [`topics`] — service names, their QoS, the domain naming;
//! * [`schema`] — ROS 1 definitions of the recordings, derived from the layout table;
//! * [`contract`] — the generated C header, Python module and Markdown tables.

pub mod layout;

pub mod contract;
pub mod msg;
pub mod schema;
pub mod topics;

pub use layout::Payload;
