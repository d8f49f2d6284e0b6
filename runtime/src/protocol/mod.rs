//! The child side of the launcher protocol shared by `swarm run` and the process binaries.
//!
//! A child creates its node and every port it needs, then sends [`FromChild::Ready`] on stdout
//! (a frame of the typed control channel, [`control`]; a launched child writes nothing else to
//! stdout). Once every child is ready the launcher tells the world, the sensor and the agents to
//! connect their ports ([`ToChild::Connect`], answered with [`FromChild::Armed`]), then sends
//! [`ToChild::Start`] with the common start time (CLOCK_MONOTONIC), chosen after every answer,
//! on each child's stdin; every loop then starts on it. The end of stdin
//! before the start means the launcher is gone: the child exits. During the run the launcher
//! stops a child with SIGTERM; the child finishes its loop, writes its statistics and exits 0.
//!
//! After the start the launcher may send more [`ToChild`] messages (an agent died or was
//! restarted; the stop); a child reads them with [`ControlInbox`] (feature `ipc`), which also
//! turns the end of stdin (the launcher is gone) into a stop request.
//!
//! * [`args`] — [`ChildArgs`], the command line of a process binary (clap);
//! * [`control`] — the frames: [`ToChild`], [`FromChild`], [`write_frame`], [`read_frame`];
//! * [`realtime`] — SCHED_FIFO with `mlockall` and CPU pinning (`--rt-priority`, `--cpus`).
//!
//! What a process writes about itself at the end (statistics, latency) is [`crate::report`].

pub mod args;
pub mod control;
#[cfg(feature = "ipc")]
mod inbox;
pub mod realtime;

pub use args::{wants_help, ArgsError, ChildArgs, RobotArg};
pub use control::{
    agent_start_armed, agent_start_from, announce_event, announce_ready, read_frame, ready_and_wait_agent_start,
    ready_and_wait_start, ready_and_wait_start_armed, ready_and_wait_world_start, wait_start, world_start_armed,
    world_start_from, write_frame, Arm, Control, FrameError, FromChild, InputPids, StartError, ToChild,
};
#[cfg(feature = "ipc")]
pub use inbox::ControlInbox;
