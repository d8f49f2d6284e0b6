//! The model of a run, pure and without any I/O: the scenario (every parameter, validated), the
//! curve virtual tube, the run metrics and the fault logic (watchdog, injection, events). Builds
//! without iceoryx2.

pub mod counters;
pub mod faults;
pub mod link;
pub mod metrics;
pub mod progress;
pub mod scenario;
pub mod tube;

/// How a run is clocked (docs/MODEL.md §5), one type for every task: the world is the clock
/// (lock-step, and `swarm sim`, which runs the tasks as a lock-step run does), or every loop
/// follows the wall clock (realtime).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Stepping {
    /// Wall-clock time: each command acts from the instant it became visible.
    Realtime,
    /// The world is the clock: each control tick waits for the awaited agents' commands, a
    /// command acts from its tick's step.
    Lockstep,
}

impl Stepping {
    /// `Lockstep` if `lockstep`, else `Realtime` (the launcher protocol's `--mode`).
    pub fn from_lockstep(lockstep: bool) -> Self {
        if lockstep {
            Stepping::Lockstep
        } else {
            Stepping::Realtime
        }
    }

    /// Is the world the clock?
    pub fn is_lockstep(self) -> bool {
        self == Stepping::Lockstep
    }

    /// The run mode's name in summaries and on the command line (`lockstep`, `realtime`).
    pub fn as_str(self) -> &'static str {
        match self {
            Stepping::Lockstep => "lockstep",
            Stepping::Realtime => "realtime",
        }
    }
}
