//! Replay and regression: `swarm diff` compares two recordings stream by stream ([`diff`]);
//! `swarm play` publishes a recording's streams into a live domain as their original
//! publishers did ([`play`]), optionally driving today's controllers against them.
//!
//! Both read a recording through [`source::Source`] (a run directory or an MCAP file), which
//! refuses a file that is cut, damaged or was repaired after its recorder died, with the
//! reason. [`rosbag2`] reads a rosbag2 directory of the swarm's ROS 2 topics into the same
//! form, so that `swarm play` plays it like a run directory.

pub mod diff;
mod error;
pub mod play;
pub mod rosbag2;
pub mod source;

pub use error::ReplayError;
pub use source::Source;
