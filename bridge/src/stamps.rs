//! Stamps of the peer's clock, converted to this host's on import (docs/MODEL.md §5.1, "across
//! hosts"). A split run has one clock, the world host's CLOCK_MONOTONIC. The only stamp made on
//! another clock that the world compares with its own is a remote command's publish stamp
//! (`header.publish_time_ns`, the agents host's clock): the bridge that imports commands
//! rewrites it with its estimate of the peer's offset before it publishes the command locally,
//! so the world decides when a command acts on its own clock. The command's input stamps
//! (`odom_publish_time_ns`, `nbr_publish_time_ns`) are the world host's already — the agents
//! host's bridge imports odometry, neighbours and truth with their stamps unchanged, and the
//! agent copies them — so they are left as they are; so is every stamp of the other services.

use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::wire::msg::Command;
use swarm_runtime::wire::schema::{as_bytes, from_bytes};

use crate::keys::Service;

/// A stamp of the peer's clock on this host's: `peer_ns − offset_ns` (`offset_ns` = peer −
/// local), 0 if that would lie before this clock's zero.
pub fn peer_to_local(peer_ns: u64, offset_ns: i64) -> u64 {
    (peer_ns as i128 - offset_ns as i128).clamp(0, u64::MAX as i128) as u64
}

/// Rewrites, in place, the peer-clock stamps of the whole samples of imported service `s` in
/// `bytes` (a message as the in loop received it) onto this host's clock, `offset_ns` (peer −
/// local) the bridge's estimate. Only commands carry such a stamp (module doc); other services
/// and bytes that are not whole samples are left unchanged (the import refuses the latter).
/// Returns how many stamps it converted.
pub fn to_local(s: Service, bytes: &mut [u8], offset_ns: i64) -> usize {
    let Service::Robot(RobotTopic::Command, _) = s else { return 0 };
    let len = core::mem::size_of::<Command>();
    if bytes.is_empty() || !bytes.len().is_multiple_of(len) {
        return 0;
    }
    let mut n = 0;
    for b in bytes.chunks_exact_mut(len) {
        let Some(mut c) = from_bytes::<Command>(b) else { continue };
        c.header.publish_time_ns = peer_to_local(c.header.publish_time_ns, offset_ns);
        b.copy_from_slice(as_bytes(&c));
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::{Header, Odometry};

    fn cmd(publish: u64, odom: u64, nbr: u64) -> Command {
        Command {
            header: Header { seq: 3, sample_time_ns: 20_000_000, publish_time_ns: publish, source: 1, _pad: 0 },
            a_c: [0.5, -0.25],
            odom_publish_time_ns: odom,
            nbr_publish_time_ns: nbr,
            compute_ns: 1234,
            ..Default::default()
        }
    }

    #[test]
    fn a_command_publish_stamp_moves_to_the_local_clock_and_nothing_else_changes() {
        let s = Service::Robot(RobotTopic::Command, 1);
        let (a, b) = (cmd(1_000_500_000_000, 600_000, 610_000), cmd(1_001_000_000_000, 700_000, 720_000));
        let mut bytes = [as_bytes(&a), as_bytes(&b)].concat();
        // the peer is 1000 s ahead
        assert_eq!(to_local(s, &mut bytes, 1_000_000_000_000), 2);
        let len = core::mem::size_of::<Command>();
        let (a2, b2): (Command, Command) = (from_bytes(&bytes[..len]).unwrap(), from_bytes(&bytes[len..]).unwrap());
        assert_eq!(a2.header.publish_time_ns, 500_000_000);
        assert_eq!(b2.header.publish_time_ns, 1_000_000_000);
        let back = |mut c: Command, p| {
            c.header.publish_time_ns = p;
            c
        };
        assert_eq!(a2, back(a, 500_000_000), "only the publish stamp changes");
        assert_eq!(b2, back(b, 1_000_000_000));
        // behind: the offset is negative
        let mut one = as_bytes(&a).to_vec();
        to_local(s, &mut one, -5);
        assert_eq!(from_bytes::<Command>(&one).unwrap().header.publish_time_ns, 1_000_500_000_005);
    }

    #[test]
    fn other_services_and_broken_messages_are_left_alone() {
        let o = Odometry { header: Header { publish_time_ns: 77, ..Default::default() }, ..Default::default() };
        let mut bytes = as_bytes(&o).to_vec();
        assert_eq!(to_local(Service::Robot(RobotTopic::Odometry, 0), &mut bytes, 10), 0);
        assert_eq!(bytes, as_bytes(&o));
        let mut part = as_bytes(&cmd(99, 1, 2))[..40].to_vec();
        let before = part.clone();
        assert_eq!(to_local(Service::Robot(RobotTopic::Command, 0), &mut part, 10), 0);
        assert_eq!(part, before, "a partial sample is not touched");
        assert_eq!(to_local(Service::Robot(RobotTopic::Command, 0), &mut [], 10), 0);
    }

    #[test]
    fn conversion_never_wraps() {
        assert_eq!(peer_to_local(5, 10), 0);
        assert_eq!(peer_to_local(u64::MAX, -10), u64::MAX);
        assert_eq!(peer_to_local(100, -i64::MAX), 100 + i64::MAX as u64);
    }
}
