//! The message contract (SPEC §6): every payload that travels between swarm processes.
//!
//! All payloads are `#[repr(C)]`, plain old data of `f64`/`u64`/`u32` with explicit padding,
//! carry a stable iceoryx2 type name (`swarm::…`) and start with a [`Header`]. Their sizes and
//! field offsets are fixed by the `const` asserts at the bottom of this file, so that a C, C++ or
//! Python publisher can produce them byte for byte. Vectors are `[x, y]` in the world frame, SI
//! units; times are integer nanoseconds.

use iceoryx2::prelude::*;

/// Largest swarm a run can carry (size of the truth payload's robot table).
pub const MAX_ROBOTS: usize = 128;
/// How many neighbours one [`Neighbors`] sample can carry (nearest first).
pub const NEIGHBOR_CAPACITY: usize = 32;

/// `Odometry::flags` / `RobotTruth::active`: the robot has not passed the finishing line.
pub const FLAG_ACTIVE: u32 = 1;
/// `Command::flags`: the agent idles (its robot has passed); the command is zero.
pub const FLAG_IDLE: u32 = 2;
/// `Command::flags`: a safe fallback, not the controller's output: the neighbour set of this
/// tick was rejected, missing or silent, so the agent brakes (v_c = 0, a_c = −k_v·v̂).
pub const FLAG_FALLBACK_BRAKE: u32 = 4;
/// `Command::flags`: a safe fallback: the odometry of this tick was rejected, missing or silent
/// (no trustworthy v̂ to brake against), so the agent holds zero acceleration (a_c = 0, v_c = 0).
pub const FLAG_FALLBACK_HOLD: u32 = 8;
/// `Command::flags`: the agent has no command for this tick (it is stalled); the world keeps the
/// held command, whose age grows towards the command timeout. Lockstep agents send it so the
/// world need not wait for them.
pub const FLAG_NO_COMMAND: u32 = 16;

/// `Neighbors::truncated` of a lock-step placeholder: the simulated relative sensor dropped the
/// sample of `header.sample_time_ns` (fault injection) or has none yet (an added delay at the
/// start), and sends this instead (`count` = 0) so that the agent knows the tick has passed. An
/// agent never uses it as a neighbour set.
pub const NEIGHBORS_PLACEHOLDER: u32 = u32::MAX;

/// Header at the start of every payload.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::Header")]
pub struct Header {
    /// Per-publisher sequence number, starting at 0, +1 per sample.
    pub seq: u64,
    /// Time of the physical state the sample describes (ns of simulated time, t = k·dt).
    pub sample_time_ns: u64,
    /// When the sample was published (ns, CLOCK_MONOTONIC of the publishing host).
    pub publish_time_ns: u64,
    /// Robot index the sample belongs to (`u32::MAX` for swarm-wide samples such as truth).
    pub source: u32,
    /// Explicit padding, always 0.
    pub _pad: u32,
}

/// `Header::source` of swarm-wide samples.
pub const SOURCE_SWARM: u32 = u32::MAX;

/// One robot's ground truth, as published by the world.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::RobotTruth")]
pub struct RobotTruth {
    /// True position p (m).
    pub p: [f64; 2],
    /// True velocity v (m/s).
    pub v: [f64; 2],
    /// Acceleration applied over the step that follows this state (m/s²).
    pub a: [f64; 2],
    /// Odometry drift p̂ − p (m).
    pub drift: [f64; 2],
    /// [`FLAG_ACTIVE`] while the robot has not passed the finishing line, else 0.
    pub active: u32,
    /// Explicit padding, always 0.
    pub _pad: u32,
}

/// `swarm/world/truth`: every robot's true state at one physics step.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::Truth")]
pub struct Truth {
    pub header: Header,
    /// Number of valid entries in `robots`.
    pub count: u32,
    /// Explicit padding, always 0.
    pub _pad: u32,
    /// Robot table, index = robot index; entries at and past `count` are zero.
    pub robots: [RobotTruth; MAX_ROBOTS],
}

impl Default for Truth {
    fn default() -> Self {
        Self { header: Header::default(), count: 0, _pad: 0, robots: [RobotTruth::default(); MAX_ROBOTS] }
    }
}

/// `swarm/robot/{i}/odometry`: robot i's own, drifting, estimate of its state.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::Odometry")]
pub struct Odometry {
    pub header: Header,
    /// Estimated position p̂ (m).
    pub p_hat: [f64; 2],
    /// Estimated velocity v̂ (m/s).
    pub v_hat: [f64; 2],
    /// [`FLAG_ACTIVE`] while the robot has not passed the finishing line.
    pub flags: u32,
    /// Explicit padding, always 0.
    pub _pad: u32,
}

/// One neighbour j of robot i: exact relative state, world frame, no identity of j.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::NeighborRel")]
pub struct NeighborRel {
    /// p̃_ij = p_i − p_j (m).
    pub p: [f64; 2],
    /// ṽ_ij = v_i − v_j (m/s).
    pub v: [f64; 2],
}

/// `swarm/robot/{i}/neighbors`: robot i's neighbours within r_d, nearest first.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::Neighbors")]
pub struct Neighbors {
    pub header: Header,
    /// Valid entries in `rel` (≤ [`NEIGHBOR_CAPACITY`]).
    pub count: u32,
    /// Neighbours within r_d left out because the capacity was reached.
    pub truncated: u32,
    /// Neighbour table, nearest first; entries at and past `count` are zero.
    pub rel: [NeighborRel; NEIGHBOR_CAPACITY],
}

impl Default for Neighbors {
    fn default() -> Self {
        Self { header: Header::default(), count: 0, truncated: 0, rel: [NeighborRel::default(); NEIGHBOR_CAPACITY] }
    }
}

impl Neighbors {
    /// The valid part of the neighbour table.
    pub fn valid(&self) -> &[NeighborRel] {
        &self.rel[..(self.count as usize).min(NEIGHBOR_CAPACITY)]
    }

    /// The lock-step placeholder for tick `t_ns` ([`NEIGHBORS_PLACEHOLDER`]).
    pub fn placeholder(t_ns: u64) -> Self {
        Self {
            header: Header { sample_time_ns: t_ns, ..Default::default() },
            truncated: NEIGHBORS_PLACEHOLDER,
            ..Default::default()
        }
    }

    /// Is this a lock-step placeholder rather than a neighbour set?
    pub fn is_placeholder(&self) -> bool {
        self.count == 0 && self.truncated == NEIGHBORS_PLACEHOLDER
    }
}

/// `swarm/robot/{i}/command`: robot i's control output for one control tick.
///
/// `header.sample_time_ns` is the sample time of the odometry the command was computed from.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::Command")]
pub struct Command {
    pub header: Header,
    /// Acceleration command a_c (m/s²).
    pub a_c: [f64; 2],
    /// Velocity command v_c (m/s).
    pub v_c: [f64; 2],
    /// Sequence number of the odometry sample used.
    pub odom_seq: u64,
    /// Sample time of the odometry sample used (ns).
    pub odom_sample_time_ns: u64,
    /// Publish time of the odometry sample used (ns, CLOCK_MONOTONIC).
    pub odom_publish_time_ns: u64,
    /// Sequence number of the neighbours sample used.
    pub nbr_seq: u64,
    /// Sample time of the neighbours sample used (ns).
    pub nbr_sample_time_ns: u64,
    /// Publish time of the neighbours sample used (ns, CLOCK_MONOTONIC).
    pub nbr_publish_time_ns: u64,
    /// Wall time the controller step took (ns).
    pub compute_ns: u64,
    /// [`FLAG_IDLE`] when the agent idles, [`FLAG_NO_COMMAND`] when it has no command.
    pub flags: u32,
    /// Explicit padding, always 0.
    pub _pad: u32,
}

/// `swarm/recorder/progress`: the recorder's report of how far it has recorded. In lockstep the
/// world waits on it so that no subscriber queue of the recorder can overflow.
///
/// `header.sample_time_ns` is the sample time of the newest truth sample the recorder received
/// before its last pass over every queue: everything published before that truth sample is
/// recorded.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::RecorderProgress")]
pub struct RecorderProgress {
    pub header: Header,
    /// Messages written to the recording so far.
    pub messages: u64,
    /// Messages found missing so far (gaps in a publisher's sequence numbers).
    pub lost: u64,
}

// ---- layout guards: the contract's sizes and offsets, checked at compile time ----
use core::mem::{offset_of, size_of};
const _: () = assert!(size_of::<Header>() == 32);
const _: () = assert!(offset_of!(Header, seq) == 0);
const _: () = assert!(offset_of!(Header, sample_time_ns) == 8);
const _: () = assert!(offset_of!(Header, publish_time_ns) == 16);
const _: () = assert!(offset_of!(Header, source) == 24);
const _: () = assert!(size_of::<RobotTruth>() == 72);
const _: () = assert!(offset_of!(RobotTruth, v) == 16);
const _: () = assert!(offset_of!(RobotTruth, a) == 32);
const _: () = assert!(offset_of!(RobotTruth, drift) == 48);
const _: () = assert!(offset_of!(RobotTruth, active) == 64);
const _: () = assert!(size_of::<Truth>() == 40 + 72 * MAX_ROBOTS);
const _: () = assert!(offset_of!(Truth, count) == 32);
const _: () = assert!(offset_of!(Truth, robots) == 40);
const _: () = assert!(size_of::<Odometry>() == 72);
const _: () = assert!(offset_of!(Odometry, p_hat) == 32);
const _: () = assert!(offset_of!(Odometry, v_hat) == 48);
const _: () = assert!(offset_of!(Odometry, flags) == 64);
const _: () = assert!(size_of::<NeighborRel>() == 32);
const _: () = assert!(size_of::<Neighbors>() == 40 + 32 * NEIGHBOR_CAPACITY);
const _: () = assert!(offset_of!(Neighbors, count) == 32);
const _: () = assert!(offset_of!(Neighbors, truncated) == 36);
const _: () = assert!(offset_of!(Neighbors, rel) == 40);
const _: () = assert!(size_of::<Command>() == 128);
const _: () = assert!(offset_of!(Command, a_c) == 32);
const _: () = assert!(offset_of!(Command, v_c) == 48);
const _: () = assert!(offset_of!(Command, odom_seq) == 64);
const _: () = assert!(offset_of!(Command, odom_sample_time_ns) == 72);
const _: () = assert!(offset_of!(Command, odom_publish_time_ns) == 80);
const _: () = assert!(offset_of!(Command, nbr_seq) == 88);
const _: () = assert!(offset_of!(Command, nbr_sample_time_ns) == 96);
const _: () = assert!(offset_of!(Command, nbr_publish_time_ns) == 104);
const _: () = assert!(offset_of!(Command, compute_ns) == 112);
const _: () = assert!(offset_of!(Command, flags) == 120);
const _: () = assert!(size_of::<RecorderProgress>() == 48);
const _: () = assert!(offset_of!(RecorderProgress, messages) == 32);
const _: () = assert!(offset_of!(RecorderProgress, lost) == 40);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_stable() {
        // SAFETY: type_name only returns a static string.
        unsafe {
            assert_eq!(<Truth as ZeroCopySend>::type_name(), "swarm::Truth");
            assert_eq!(<Odometry as ZeroCopySend>::type_name(), "swarm::Odometry");
            assert_eq!(<Neighbors as ZeroCopySend>::type_name(), "swarm::Neighbors");
            assert_eq!(<Command as ZeroCopySend>::type_name(), "swarm::Command");
            assert_eq!(<RecorderProgress as ZeroCopySend>::type_name(), "swarm::RecorderProgress");
        }
    }

    #[test]
    fn neighbors_valid_clamps_count() {
        let mut n = Neighbors { count: 3, ..Default::default() };
        assert_eq!(n.valid().len(), 3);
        n.count = 1000;
        assert_eq!(n.valid().len(), NEIGHBOR_CAPACITY);
    }
}
