//! The DDS side: a ROS 2 context in one DDS domain (`ROS_DOMAIN_ID`), on chosen interfaces
//! only, and the QoS of each topic the bridge publishes (docs/ROS2.md, QoS).

use std::net::IpAddr;

use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, DEFAULT_PUBLISHER_QOS};

use crate::msg::RosMessage;
use crate::Ros2Error;

/// Highest `ROS_DOMAIN_ID` (the DDS port arithmetic leaves 0–232 on one host).
pub const MAX_ROS_DOMAIN_ID: u16 = 232;

/// The domain id from `--ros-domain-id`, else `ROS_DOMAIN_ID`, else 0; checked.
pub fn ros_domain_id(flag: Option<u16>) -> Result<u16, Ros2Error> {
    let id = match flag {
        Some(id) => id,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(s) if !s.trim().is_empty() => s.trim().parse::<u16>().map_err(|_| {
                Ros2Error::Config(format!("ROS_DOMAIN_ID={s:?} is not a number: set it to 0–{MAX_ROS_DOMAIN_ID}"))
            })?,
            _ => 0,
        },
    };
    if id > MAX_ROS_DOMAIN_ID {
        return Err(Ros2Error::Config(format!(
            "ROS 2 domain id {id} is out of range: give 0–{MAX_ROS_DOMAIN_ID} (--ros-domain-id or ROS_DOMAIN_ID)"
        )));
    }
    Ok(id)
}

/// A ROS 2 context in DDS domain `domain_id` whose discovery and traffic use only the
/// interfaces with addresses `interfaces` (empty: every interface, DDS's default).
pub fn context(domain_id: u16, interfaces: &[IpAddr]) -> Result<Context, Ros2Error> {
    let mut b = rustdds::DomainParticipantBuilder::new(domain_id);
    if !interfaces.is_empty() {
        b = b.with_only_networks(interfaces.iter().copied());
    }
    let dp =
        b.build().map_err(|e| Ros2Error::Dds(format!("creating the DDS participant in domain {domain_id}: {e}")))?;
    Context::from_domain_participant(dp).map_err(|e| Ros2Error::Dds(format!("creating the ROS 2 context: {e}")))
}

/// The bridge's node `/swarm_ros2` (no `rosout`).
pub fn node(ctx: &Context) -> Result<Node, Ros2Error> {
    let name = NodeName::new("/", "swarm_ros2").map_err(|e| Ros2Error::Dds(format!("node name: {e}")))?;
    ctx.new_node(name, NodeOptions::new().enable_rosout(false))
        .map_err(|e| Ros2Error::Dds(format!("creating the ROS 2 node: {e:?}")))
}

/// The kinds of topic, by QoS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QosKind {
    /// The robots' states (odom, odom_estimate, neighbors): reliable, keep last 5, so that
    /// readers of either kind match — rviz2's displays (reliable by default) and nodes with
    /// ROS 2's `SensorDataQoS` (best effort, which then gets best effort). A full window fails
    /// the write (counted): a slow reader never holds the bridge.
    State,
    /// Commands and markers: reliable, keep last 10, volatile (ROS 2's default profile).
    Default,
    /// `/tf`: reliable, keep last 100 (what tf2's listener asks for).
    Tf,
    /// A substitute's input (`*_in`): read reliable, keep last 32 (a ROS 2 node publishes with
    /// the default, reliable profile; lock-step must not lose its samples).
    Substitute,
    /// `/clock`: reliable, keep last 1 (rclcpp's `ClockQoS` asks best effort depth 1, which a
    /// reliable writer serves).
    Clock,
}

/// The QoS of a kind. A reliable writer never waits for a full window: it fails the write
/// (counted), the bridge goes on.
pub fn qos(kind: QosKind) -> QosProfile {
    let reliable = Reliability::Reliable { when_full: WhenFull::Fail };
    let base = QosProfile { durability: Durability::Volatile, ..DEFAULT_PUBLISHER_QOS };
    match kind {
        QosKind::State => QosProfile { reliability: reliable, history: History::KeepLast { depth: 5 }, ..base },
        QosKind::Default => QosProfile { reliability: reliable, history: History::KeepLast { depth: 10 }, ..base },
        QosKind::Substitute => QosProfile { reliability: reliable, history: History::KeepLast { depth: 32 }, ..base },
        QosKind::Tf => QosProfile { reliability: reliable, history: History::KeepLast { depth: 100 }, ..base },
        QosKind::Clock => QosProfile { reliability: reliable, history: History::KeepLast { depth: 1 }, ..base },
    }
}

/// The ROS 2 topic `name` (absolute, `/…`) of message type `M`.
pub fn topic<M: RosMessage>(node: &Node, name: &str, kind: QosKind) -> Result<rustdds::Topic, Ros2Error> {
    let (ns, base) = name.rsplit_once('/').ok_or_else(|| Ros2Error::Dds(format!("topic name {name}")))?;
    let ns = if ns.is_empty() { "/" } else { ns };
    let n = Name::new(ns, base).map_err(|e| Ros2Error::Dds(format!("topic name {name}: {e}")))?;
    node.create_topic(&n, MessageTypeName::new(M::PACKAGE, M::NAME), &qos(kind))
        .map_err(|e| Ros2Error::Dds(format!("creating topic {name}: {e:?}")))
}

/// A publisher of `M` on `name`.
pub fn publisher<M: RosMessage>(node: &mut Node, name: &str, kind: QosKind) -> Result<Publisher<M>, Ros2Error> {
    let t = topic::<M>(node, name, kind)?;
    node.create_publisher::<M>(&t, None).map_err(|e| Ros2Error::Dds(format!("creating the publisher on {name}: {e:?}")))
}

/// The interfaces of `--dds-interface` (addresses; `all`: every interface): none given, this
/// host's loopback only.
pub fn interfaces(given: &[String]) -> Result<Vec<IpAddr>, Ros2Error> {
    if given.is_empty() {
        return Ok(vec![IpAddr::from([127, 0, 0, 1])]);
    }
    if given.iter().any(|g| g == "all") {
        return Ok(Vec::new());
    }
    given
        .iter()
        .map(|g| {
            g.parse::<IpAddr>().map_err(|_| {
                Ros2Error::Config(format!(
                    "--dds-interface {g:?} is not an IP address: give an interface's address, or `all`"
                ))
            })
        })
        .collect()
}
