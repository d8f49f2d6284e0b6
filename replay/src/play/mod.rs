//! `swarm play RUN_DIR`: a recording's streams published into a live domain as their original
//! publishers did — the same services, layouts, QoS (runtime's port functions) and wake-ups,
//! each sample's `seq`, `source` and sample time as recorded and its publish stamp the
//! replay's clock ([`swarm_runtime::ipc::TopicPublisher::publish_replayed`]). Open loop: the
//! world is not run; the recorded truth, odometry and neighbours are the inputs.
//!
//! * Realtime (default): each message at its instant ([`plan`]) from the replay's start,
//!   `--rate` times as fast (0: without pacing); `--loop` plays it again and again.
//! * `--lockstep`: control tick by control tick, the player takes the world's place as the
//!   clock of the agents: it publishes the tick's recorded inputs (the world's order: odometry,
//!   truth, then the neighbours, the wake-ups at the tick as the world and the sensor give
//!   them), then waits for the tick's command of every live agent — the same barrier an agent
//!   sees in a lock-step run, no other. The commands it receives, and the inputs it published,
//!   go into a recording of the replay (`<out>/record.mcap`), which `swarm diff` compares with
//!   the original.
//! * `--agents`: today's `robot_agent` processes, started by the player ([`agents`]);
//!   `--external command:I`: robot I's controller is an outside program (the player waits for
//!   its publisher).
//!
//! A service that already has a living publisher in the domain is refused before anything is
//! published ([`ports`]).

pub mod agents;
mod controllers;
pub mod keys;
pub mod plan;
pub mod ports;
mod run;

use std::path::PathBuf;

pub use run::{play, PlayOptions, PlayOutcome};

/// Why a replay did not start or ended early.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    #[error(transparent)]
    Source(#[from] crate::ReplayError),
    #[error("{0}")]
    Ipc(swarm_runtime::ipc::IpcError),
    /// The exclusive-publisher rule.
    #[error(
        "refusing to play into domain `{domain}`: {service} already has a live publisher (process {pid}); each service takes one publisher — play into a domain of its own (--domain) or stop that process"
    )]
    Taken { service: String, pid: u32, domain: String },
    /// Options that do not go together or do not fit the recording.
    #[error("{0}")]
    Usage(String),
    #[error("cannot write {}: {error}", path.display())]
    File { path: PathBuf, error: String },
    #[error("cannot start {}: {error}", bin.display())]
    Spawn { bin: PathBuf, error: String },
    #[error("robot_agent-{robot} {what}{}", log.as_ref().map(|l| format!(" (its log: {})", l.display())).unwrap_or_default())]
    Agent { robot: usize, what: String, log: Option<PathBuf> },
    #[error("writing the replay's recording: {0}")]
    Record(#[from] swarm_record::RecordError),
    #[error("the recording's scenario: {0}")]
    Scenario(String),
    /// Stopped by a signal before the first tick (while waiting for an outside controller).
    #[error("stopped by a signal before the replay started")]
    Stopped,
}
