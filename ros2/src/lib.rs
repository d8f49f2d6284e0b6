//! ROS 2 without ROS: the bridge between one run's iceoryx2 domain and one ROS 2 DDS domain
//! (`swarm ros2`, `swarm run --ros2`), on `ros2-client`/`rustdds` (pure Rust, no ROS
//! installation), and the rosbag2 export of a recording.
//!
//! - [`msg`]: the ROS 2 message types (common_interfaces and `swarm_msgs`) as serde types in CDR
//!   field order, with their `.msg` definitions;
//! - [`map`]: the one mapping of contract samples onto ROS 2 topics, rates and stamps;
//! - [`dds`]: the DDS participant (domain id, interfaces) and the QoS per topic;
//! - [`bridge`]: the `swarm ros2` process; [`substitute`]: ROS 2 publishers in place of a
//!   stream;
//! - [`rosbag2`]: `swarm export --rosbag2`.
//!
//! docs/ROS2.md has the mapping table, the QoS and how a lab plugs in its ROS 2 nodes.

pub mod bridge;
pub mod dds;
pub mod map;
pub mod msg;
pub mod rosbag2;
pub mod substitute;

#[cfg(test)]
mod tests;

pub use bridge::{run_bridge, BridgeOptions, ROS2};

/// What can go wrong setting up the ROS 2 side.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    /// A bad setting (one line: what and how to fix it).
    #[error("{0}")]
    Config(String),
    /// DDS refused something.
    #[error("DDS: {0}")]
    Dds(String),
}
