//! The message contract (docs/MODEL.md §6): every payload that travels between swarm processes.
//!
//! All payloads are `#[repr(C)]`, plain old data of `f64`/`u64`/`u32` with explicit padding,
//! carry a stable iceoryx2 type name (`swarm::…`) and start with a [`Header`]. Each is declared
//! once with [`payload!`](super::layout), which also produces its row of the layout table
//! ([`Payload::LAYOUT`]): offsets, sizes, docs, units, frames and clocks, from which the
//! compile-time layout guards, the recording schemas and the generated C/Python/Markdown contract
//! all derive. The doc comments of the structs, fields and constants below *are* the contract's
//! descriptions. Vectors are `[x, y]` in the world frame, SI units; times are integer
//! nanoseconds.

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

use super::layout::payload;
pub use super::layout::Payload;

/// Declares the contract's integer constants and their table [`CONSTANTS`] together.
macro_rules! constants {
    ($( $(#[doc = $doc:tt])* pub const $name:ident : $ty:ty = $value:expr; )*) => {
        $( $(#[doc = $doc])* pub const $name: $ty = $value; )*

        /// The integer constants of the contract: (name, value, description).
        pub const CONSTANTS: &[(&str, u64, &str)] =
            &[$( (stringify!($name), $name as u64, super::layout::doc_text(concat!($($doc),*))) ),*];
    };
}

constants! {
    /// robots a Truth sample can carry (size of its robot table)
    pub const MAX_ROBOTS: usize = 1024;
    /// neighbours a Neighbors sample can carry (nearest first)
    pub const NEIGHBOR_CAPACITY: usize = 32;
    /// RobotTruth.active / Odometry.flags: the robot has not passed the finishing line
    pub const FLAG_ACTIVE: u32 = 1;
    /// Command.flags: fallback, not the controller's output: the neighbour set of this tick was
    /// rejected, missing or silent, so the agent brakes (v_c = 0, a_c = -k_v*v_hat)
    pub const FLAG_FALLBACK_BRAKE: u32 = 4;
    /// Command.flags: fallback: the odometry of this tick was rejected, missing or silent (no
    /// trustworthy v_hat to brake against), so the agent holds zero acceleration (a_c = 0, v_c = 0)
    pub const FLAG_FALLBACK_HOLD: u32 = 8;
    /// Command.flags: the agent has no command for this tick (it is stalled); the world keeps the
    /// held command, whose age grows towards the command timeout. Lock-step agents send it so that
    /// the world need not wait for them
    pub const FLAG_NO_COMMAND: u32 = 16;
    /// Header.source of swarm-wide samples (truth)
    pub const SOURCE_SWARM: u32 = u32::MAX;
    /// Neighbors.truncated of a lock-step placeholder (count = 0): the simulated relative sensor
    /// dropped the sample of header.sample_time_ns (fault injection) or has none yet (an added
    /// delay at the start) and sends this so that the agent knows the tick has passed; never a
    /// neighbour set
    pub const NEIGHBORS_PLACEHOLDER: u32 = u32::MAX;
    /// RunInfo.mode: wall-clock run; tick k (time k*T) is due at CLOCK_MONOTONIC t0_ns + k*T
    pub const RUN_MODE_REALTIME: u32 = 0;
    /// RunInfo.mode: lock-step run; the world is the clock, ticks follow the truth samples
    pub const RUN_MODE_LOCKSTEP: u32 = 1;
}

// Command.flags value 2 is reserved: it was documented as "idle" but never sent (an agent
// whose robot has passed sends nothing). Do not reuse it.

payload! {
    /// At the start of every payload.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    #[wire(type_name = "swarm::Header")]
    pub struct Header {
        /// per-publisher sequence number: 0 for the first sample, +1 per sample
        pub seq: u64,
        /// time of the physical state the sample describes, t = k·dt since the run's start (a
        /// Command: the control tick it is for)
        #[wire(unit = "ns", clock = "simulated")]
        pub sample_time_ns: u64,
        /// when the sample was published (the publishing host's CLOCK_MONOTONIC)
        #[wire(unit = "ns", clock = "CLOCK_MONOTONIC")]
        pub publish_time_ns: u64,
        /// robot index the sample belongs to (per-robot topics: must equal i), SOURCE_SWARM =
        /// 0xFFFFFFFF for truth
        pub source: u32,
        /// padding, 0
        pub _pad: u32,
    }
}

payload! {
    /// One robot's ground truth (an entry of Truth.robots).
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    #[wire(type_name = "swarm::RobotTruth")]
    pub struct RobotTruth {
        /// true position p = [x, y]
        #[wire(unit = "m", frame = "world")]
        pub p: [f64; 2],
        /// true velocity v
        #[wire(unit = "m/s", frame = "world")]
        pub v: [f64; 2],
        /// acceleration held over the step before this state (from t − dt to t: the command in
        /// force when the state was reached; commands arriving at t apply from t on and show in
        /// the next sample); 0 at t = 0 and once the robot has passed
        #[wire(unit = "m/s²", frame = "world")]
        pub a: [f64; 2],
        /// odometry drift p̂ − p
        #[wire(unit = "m", frame = "world")]
        pub drift: [f64; 2],
        /// FLAG_ACTIVE (1) while the robot has not passed the finishing line, else 0
        pub active: u32,
        /// padding, 0
        pub _pad: u32,
    }
}

payload! {
    /// swarm/world/truth: every robot's true state at one physics step.
    #[derive(Debug, Clone, Copy, PartialEq)]
    #[wire(type_name = "swarm::Truth")]
    pub struct Truth {
        /// source = SOURCE_SWARM
        pub header: Header,
        /// valid entries in robots (= the scenario's robot count)
        pub count: u32,
        /// padding, 0
        pub _pad: u32,
        /// robot table, index = robot index; entries at and past count are zero
        #[wire(ros_list = true)]
        pub robots: [RobotTruth; MAX_ROBOTS],
    }
}

impl Default for Truth {
    fn default() -> Self {
        Self { header: Header::default(), count: 0, _pad: 0, robots: [RobotTruth::default(); MAX_ROBOTS] }
    }
}

payload! {
    /// swarm/robot/{i}/odometry: robot i's own, drifting, estimate of its state.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    #[wire(type_name = "swarm::Odometry")]
    pub struct Odometry {
        /// source = i
        pub header: Header,
        /// estimated position p̂
        #[wire(unit = "m", frame = "world")]
        pub p_hat: [f64; 2],
        /// estimated velocity v̂
        #[wire(unit = "m/s", frame = "world")]
        pub v_hat: [f64; 2],
        /// FLAG_ACTIVE (1) while the robot has not passed the finishing line (the agent idles
        /// otherwise)
        pub flags: u32,
        /// padding, 0
        pub _pad: u32,
    }
}

payload! {
    /// One neighbour j of robot i: exact relative state, no identity of j (an entry of
    /// Neighbors.rel).
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    #[wire(type_name = "swarm::NeighborRel")]
    pub struct NeighborRel {
        /// p̃_ij = p_i − p_j
        #[wire(unit = "m", frame = "world")]
        pub p: [f64; 2],
        /// ṽ_ij = v_i − v_j
        #[wire(unit = "m/s", frame = "world")]
        pub v: [f64; 2],
    }
}

payload! {
    /// swarm/robot/{i}/neighbors: every other active robot within r_d of robot i, nearest first.
    #[derive(Debug, Clone, Copy, PartialEq)]
    #[wire(type_name = "swarm::Neighbors")]
    pub struct Neighbors {
        /// source = i
        pub header: Header,
        /// valid entries in rel, ≤ NEIGHBOR_CAPACITY
        pub count: u32,
        /// neighbours within r_d left out because the capacity was reached (NEIGHBORS_PLACEHOLDER
        /// in a lock-step placeholder)
        pub truncated: u32,
        /// neighbour table, nearest first; entries at and past count are zero
        pub rel: [NeighborRel; NEIGHBOR_CAPACITY],
    }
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

payload! {
    /// swarm/robot/{i}/command: robot i's control output for one control tick. Its
    /// header.sample_time_ns is the control tick t = k·T the command is for (ns of simulated
    /// time), in realtime and in lock-step alike; the times of the inputs it was computed from are
    /// odom_sample_time_ns and nbr_sample_time_ns.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    #[wire(type_name = "swarm::Command")]
    pub struct Command {
        /// source = i; sample_time_ns = the control tick t the command is for
        pub header: Header,
        /// acceleration command a_c (applied by the world, zero-order hold)
        #[wire(unit = "m/s²", frame = "world")]
        pub a_c: [f64; 2],
        /// velocity command v_c
        #[wire(unit = "m/s", frame = "world")]
        pub v_c: [f64; 2],
        /// header.seq of the odometry sample used
        pub odom_seq: u64,
        /// sample time of the odometry sample used
        #[wire(unit = "ns", clock = "simulated")]
        pub odom_sample_time_ns: u64,
        /// publish time of the odometry sample used
        #[wire(unit = "ns", clock = "CLOCK_MONOTONIC")]
        pub odom_publish_time_ns: u64,
        /// header.seq of the neighbours sample used
        pub nbr_seq: u64,
        /// sample time of the neighbours sample used
        #[wire(unit = "ns", clock = "simulated")]
        pub nbr_sample_time_ns: u64,
        /// publish time of the neighbours sample used
        #[wire(unit = "ns", clock = "CLOCK_MONOTONIC")]
        pub nbr_publish_time_ns: u64,
        /// wall time the controller step took (a duration)
        #[wire(unit = "ns", clock = "CLOCK_MONOTONIC")]
        pub compute_ns: u64,
        /// FLAG_FALLBACK_BRAKE (4), FLAG_FALLBACK_HOLD (8), FLAG_NO_COMMAND (16), else 0 (value 2 is
        /// reserved)
        pub flags: u32,
        /// padding, 0
        pub _pad: u32,
    }
}

payload! {
    /// swarm/recorder/progress: how far the recorder has recorded. In lock-step the world waits on
    /// it so that no subscriber queue of the recorder can overflow.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    #[wire(type_name = "swarm::RecorderProgress")]
    pub struct RecorderProgress {
        /// sample_time_ns = newest truth sample time before the recorder's last pass: all
        /// published before it is recorded
        pub header: Header,
        /// messages written to the recording so far
        pub messages: u64,
        /// messages found missing so far (gaps in a publisher's sequence numbers)
        pub lost: u64,
    }
}

payload! {
    /// swarm/run/info: the run's start time and step parameters, published once by `swarm run`
    /// before the start (a late subscriber gets it too): how an outside program learns the
    /// current tick, k = (now - t0_ns) / control_period_ns in realtime.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    #[wire(type_name = "swarm::RunInfo")]
    pub struct RunInfo {
        /// source = SOURCE_SWARM, sample_time_ns = 0
        pub header: Header,
        /// the common start: simulated time t = 0 is this CLOCK_MONOTONIC instant of the
        /// launcher's host (realtime: simulated time t is due at t0_ns + t)
        #[wire(unit = "ns", clock = "CLOCK_MONOTONIC")]
        pub t0_ns: u64,
        /// physics step dt
        #[wire(unit = "ns", clock = "simulated")]
        pub dt_ns: u64,
        /// control period T: the control ticks are t = k*T
        #[wire(unit = "ns", clock = "simulated")]
        pub control_period_ns: u64,
        /// physics steps of the run: the last state is at (total_steps - 1)*dt
        pub total_steps: u64,
        /// detection radius r_d of the neighbour rule
        #[wire(unit = "m")]
        pub r_d: f64,
        /// robots of the run (0 <= i < robots)
        pub robots: u32,
        /// RUN_MODE_REALTIME (0) or RUN_MODE_LOCKSTEP (1)
        pub mode: u32,
    }
}

/// A top-level payload of the message contract (one a service carries): starts with a
/// [`Header`]. Implemented for [`Truth`], [`Odometry`], [`Neighbors`], [`Command`] and
/// [`RecorderProgress`]; with the `ipc` feature it is also iceoryx2's `ZeroCopySend` (the bound
/// of the ports, `crate::ipc::Message` is this trait).
#[cfg(feature = "ipc")]
pub trait Message: std::fmt::Debug + Copy + Default + Payload + ZeroCopySend + 'static {
    /// The header.
    fn header(&self) -> &Header;
    /// The header, writable.
    fn header_mut(&mut self) -> &mut Header;
    /// Bytes at the start of the payload that carry its content (at most its size); by the
    /// contract every byte past them is zero (a [`Truth`]'s robot entries at and past `count`),
    /// so writers and copies move only these.
    fn used_len(&self) -> usize {
        core::mem::size_of::<Self>()
    }
}

/// A top-level payload of the message contract (one a service carries): starts with a
/// [`Header`]. Implemented for [`Truth`], [`Odometry`], [`Neighbors`], [`Command`] and
/// [`RecorderProgress`]; with the `ipc` feature it is also iceoryx2's `ZeroCopySend`.
#[cfg(not(feature = "ipc"))]
pub trait Message: std::fmt::Debug + Copy + Default + Payload + 'static {
    /// The header.
    fn header(&self) -> &Header;
    /// The header, writable.
    fn header_mut(&mut self) -> &mut Header;
    /// Bytes at the start of the payload that carry its content (at most its size); by the
    /// contract every byte past them is zero (a [`Truth`]'s robot entries at and past `count`),
    /// so writers and copies move only these.
    fn used_len(&self) -> usize {
        core::mem::size_of::<Self>()
    }
}

macro_rules! impl_message {
    ($($t:ty),*) => {$(
        impl Message for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        }
    )*};
}
impl_message!(Odometry, Neighbors, Command, RecorderProgress, RunInfo);

impl Truth {
    /// Bytes of a `Truth` whose first `count` robot entries are used: the header, `count`,
    /// the padding and `count.min(MAX_ROBOTS)` entries (40 + 72·count).
    pub const fn used_len_for(count: usize) -> usize {
        core::mem::offset_of!(Truth, robots)
            + (if count < MAX_ROBOTS { count } else { MAX_ROBOTS }) * core::mem::size_of::<RobotTruth>()
    }
}

impl Message for Truth {
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn used_len(&self) -> usize {
        Truth::used_len_for(self.count as usize)
    }
}

/// Every payload of the contract, inner structs first.
pub const PAYLOADS: [&super::layout::Layout; 9] = [
    Header::LAYOUT,
    RobotTruth::LAYOUT,
    Truth::LAYOUT,
    Odometry::LAYOUT,
    NeighborRel::LAYOUT,
    Neighbors::LAYOUT,
    Command::LAYOUT,
    RecorderProgress::LAYOUT,
    RunInfo::LAYOUT,
];

// ---- layout guards: the contract's sizes and offsets, fixed at compile time ----
// (the macro already checks that the fields tile every struct; these pin the numbers)
const _: () = assert!(Header::LAYOUT.size == 32);
const _: () = assert!(RobotTruth::LAYOUT.size == 72);
const _: () = assert!(Truth::LAYOUT.size == 40 + 72 * MAX_ROBOTS);
const _: () = assert!(Odometry::LAYOUT.size == 72);
const _: () = assert!(NeighborRel::LAYOUT.size == 32);
const _: () = assert!(Neighbors::LAYOUT.size == 40 + 32 * NEIGHBOR_CAPACITY);
const _: () = assert!(Command::LAYOUT.size == 128);
const _: () = assert!(RecorderProgress::LAYOUT.size == 48);
const _: () = assert!(RunInfo::LAYOUT.size == 80);
const _: () = assert!(core::mem::offset_of!(RunInfo, r_d) == 64 && core::mem::offset_of!(RunInfo, mode) == 76);

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(feature = "ipc")]
    #[test]
    fn type_names_are_the_tables() {
        use iceoryx2::prelude::ZeroCopySend;
        fn tn<T: ZeroCopySend>() -> &'static str {
            // SAFETY: type_name only returns a static string.
            unsafe { <T as ZeroCopySend>::type_name() }
        }
        assert_eq!(tn::<Header>(), Header::LAYOUT.type_name);
        assert_eq!(tn::<RobotTruth>(), RobotTruth::LAYOUT.type_name);
        assert_eq!(tn::<Truth>(), "swarm::Truth");
        assert_eq!(tn::<Odometry>(), Odometry::LAYOUT.type_name);
        assert_eq!(tn::<NeighborRel>(), NeighborRel::LAYOUT.type_name);
        assert_eq!(tn::<Neighbors>(), Neighbors::LAYOUT.type_name);
        assert_eq!(tn::<Command>(), Command::LAYOUT.type_name);
        assert_eq!(tn::<RecorderProgress>(), RecorderProgress::LAYOUT.type_name);
        assert_eq!(tn::<RunInfo>(), "swarm::RunInfo");
    }

    #[test]
    fn table_names_follow_the_rust_names() {
        for p in PAYLOADS {
            assert_eq!(p.type_name, format!("swarm::{}", p.name));
            assert_eq!(p.ros_name, format!("swarm/{}", p.name));
            assert!(!p.doc.is_empty() && p.fields.iter().all(|f| !f.doc.is_empty()), "{}", p.name);
        }
        assert_eq!(Command::LAYOUT.field("flags").unwrap().offset, 120);
        assert_eq!(Truth::LAYOUT.field("robots").unwrap().offset, 40);
        assert!(CONSTANTS.iter().any(|c| c.0 == "FLAG_NO_COMMAND" && c.1 == 16));
        assert!(!CONSTANTS.iter().any(|c| c.1 == 2 && c.0.starts_with("FLAG")), "value 2 is reserved");
    }

    #[test]
    fn neighbors_valid_clamps_count() {
        let mut n = Neighbors { count: 3, ..Default::default() };
        assert_eq!(n.valid().len(), 3);
        n.count = 1000;
        assert_eq!(n.valid().len(), NEIGHBOR_CAPACITY);
        assert!(Neighbors::placeholder(20).is_placeholder());
    }

    #[test]
    fn a_truth_uses_its_header_and_count_entries() {
        assert_eq!(Truth::default().used_len(), 40);
        assert_eq!(Truth { count: 10, ..Default::default() }.used_len(), 40 + 72 * 10);
        let full = Truth { count: MAX_ROBOTS as u32, ..Default::default() };
        assert_eq!(full.used_len(), core::mem::size_of::<Truth>());
        // a count past the table (bad input) never reaches past it
        assert_eq!(Truth { count: u32::MAX, ..Default::default() }.used_len(), core::mem::size_of::<Truth>());
        assert_eq!(Odometry::default().used_len(), core::mem::size_of::<Odometry>());
        assert_eq!(Neighbors::default().used_len(), core::mem::size_of::<Neighbors>());
    }
}
