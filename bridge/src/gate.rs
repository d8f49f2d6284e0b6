//! The importing bridge's gate on commands (docs/SECURITY.md, "No input ends a bridge"): the
//! world's command queue of a robot holds 16 samples, so whatever the peer sends, the bridge
//! publishes at most one command per Zenoh message and per robot, and only for a tick later than
//! the last one it published (newest-per-tick keeping). An agent publishes one command per
//! control tick, its ticks increasing, so a valid command is never held back; a flood of
//! past-tick or repeated commands is dropped here and counted (`bridge.json` `dropped`, reason
//! `past tick`), and cannot evict the robot's valid command from the world's queue.

use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::wire::msg::Command;
use swarm_runtime::wire::schema::from_bytes;

use crate::keys::Service;

/// One imported service's gate (a pass-through for every service but commands).
#[derive(Debug, Default)]
pub(crate) struct CommandGate {
    /// Tick (`header.sample_time_ns`) of the newest command published.
    last_tick: Option<u64>,
}

impl CommandGate {
    /// Keeps in `bytes` (whole samples of service `s`, oldest first) only the command with the
    /// latest tick, if that tick is later than the last one kept; returns how many samples it
    /// dropped. Other services, and bytes that are not whole samples (the import refuses them),
    /// are left as they are.
    pub(crate) fn admit(&mut self, s: Service, bytes: &mut Vec<u8>) -> usize {
        let Service::Robot(RobotTopic::Command, _) = s else { return 0 };
        let len = core::mem::size_of::<Command>();
        if bytes.is_empty() || !bytes.len().is_multiple_of(len) {
            return 0;
        }
        let n = bytes.len() / len;
        // the newest tick of the message (the last sample of it among equals)
        let newest = bytes
            .chunks_exact(len)
            .enumerate()
            .filter_map(|(k, b)| from_bytes::<Command>(b).map(|c| (c.header.sample_time_ns, k)))
            .max();
        match newest {
            Some((tick, k)) if self.last_tick.is_none_or(|last| tick > last) => {
                self.last_tick = Some(tick);
                if n > 1 {
                    bytes.copy_within(k * len..(k + 1) * len, 0);
                    bytes.truncate(len);
                }
                n - 1
            }
            _ => {
                bytes.clear();
                n
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::{Header, Odometry};
    use swarm_runtime::wire::schema::as_bytes;

    fn cmd(tick_ms: u64, seq: u64) -> Command {
        Command {
            header: Header { seq, sample_time_ns: tick_ms * 1_000_000, ..Default::default() },
            ..Default::default()
        }
    }

    fn bytes(cs: &[Command]) -> Vec<u8> {
        cs.iter().flat_map(|c| as_bytes(c).to_vec()).collect()
    }

    const CMD: Service = Service::Robot(RobotTopic::Command, 0);

    #[test]
    fn one_command_per_tick_passes_and_past_ticks_are_dropped() {
        let mut g = CommandGate::default();
        let mut b = bytes(&[cmd(20, 1)]);
        assert_eq!(g.admit(CMD, &mut b), 0);
        assert_eq!(b, bytes(&[cmd(20, 1)]));
        // the same tick again, an older one: dropped
        for c in [cmd(20, 2), cmd(0, 3)] {
            let mut b = bytes(&[c]);
            assert_eq!(g.admit(CMD, &mut b), 1);
            assert!(b.is_empty());
        }
        let mut b = bytes(&[cmd(40, 4)]);
        assert_eq!(g.admit(CMD, &mut b), 0);
        assert_eq!(b, bytes(&[cmd(40, 4)]));
    }

    #[test]
    fn a_flood_in_one_message_leaves_only_its_newest_command() {
        let mut g = CommandGate::default();
        let mut flood: Vec<Command> = (0..64).map(|k| cmd(k % 3 * 20, k)).collect();
        flood.push(cmd(60, 99));
        flood.push(cmd(0, 100));
        let mut b = bytes(&flood);
        assert_eq!(g.admit(CMD, &mut b), 65);
        assert_eq!(b, bytes(&[cmd(60, 99)]));
        // a second flood of past ticks: nothing
        let mut b = bytes(&(0..64).map(|k| cmd(k % 4 * 20, k)).collect::<Vec<_>>());
        assert_eq!(g.admit(CMD, &mut b), 64);
        assert!(b.is_empty());
    }

    #[test]
    fn other_services_and_partial_samples_pass_unchanged() {
        let mut g = CommandGate::default();
        let o = Odometry::default();
        let mut b = [as_bytes(&o), as_bytes(&o)].concat();
        assert_eq!(g.admit(Service::Robot(RobotTopic::Odometry, 0), &mut b), 0);
        assert_eq!(b.len(), 2 * core::mem::size_of::<Odometry>());
        let mut part = bytes(&[cmd(20, 1)])[..40].to_vec();
        assert_eq!(g.admit(CMD, &mut part), 0);
        assert_eq!(part.len(), 40);
    }
}
