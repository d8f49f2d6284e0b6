//! [`LaunchError`]: why a launch failed, with every message `swarm run` has always printed.

use std::path::PathBuf;
use std::time::Duration;

use swarm_runtime::ipc::IpcError;
use swarm_runtime::report::latency::LatencyError;

use swarm_runtime::report::FileError;

/// Why a launch ([`super::run`]) failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The IPC layer failed (domain configuration, node, service, listing nodes).
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Preflight: the domain has living nodes of another run.
    #[error("iceoryx2 domain `{domain}` is in use by another run ({why}); wait for it to end or pick another with --domain NAME")]
    DomainInUse { domain: String, why: String },
    /// Preflight: another launcher holds the domain's lock (`launcher::domain_lock`).
    #[error(
        "iceoryx2 domain `{domain}` is in use by another run ({}); wait for it to end or pick another with --domain NAME",
        holder.as_ref().map_or_else(
            || format!("its lock {} is held", lock.display()),
            |h| format!("launcher pid {}, run directory {}", h.pid, h.run_dir.display())
        )
    )]
    DomainLocked { domain: String, lock: PathBuf, holder: Option<super::domain_lock::Holder> },
    /// Preflight: the leftover files of a dead domain could not be removed.
    #[error("cannot remove the stale files of domain `{domain}`: {error}")]
    StaleFiles { domain: String, error: std::io::Error },
    /// Preflight: the run does not fit this host's limits (open files, processes, /dev/shm).
    #[error(transparent)]
    Limits(#[from] super::limits::LimitError),
    /// Preflight: a process binary is missing.
    #[error(
        "cannot find the `{binary}` binary in {}; build the workspace first: cargo build --release --workspace",
        dir.display()
    )]
    MissingBinary { binary: &'static str, dir: PathBuf },
    /// The scenario's `[agent] bin` (`--agent-bin`) is not a file.
    #[error(
        "agent binary {} not found (`--agent-bin` / the scenario's `[agent] bin`): build it first, e.g. `cargo build --release -p swarm-my-controller`, and give its path",
        path.display()
    )]
    MissingAgentBinary { path: PathBuf },
    /// The run directory could not be created.
    #[error("cannot create run directory {}: {error}", path.display())]
    RunDir { path: PathBuf, error: std::io::Error },
    /// Another file or directory of the run could not be created, written or read.
    #[error(transparent)]
    File(#[from] FileError),
    /// A child could not be started (its log file or the process itself).
    #[error("cannot start {name}: {error}")]
    Spawn { name: String, error: std::io::Error },
    /// A child ended before it was connected; `why` says how and shows the end of its log.
    #[error("{name} failed to start{}", why.as_ref().map(|w| format!(": {w}")).unwrap_or_default())]
    FailedToStart { name: String, why: Option<String> },
    /// Children did not connect within the ready timeout.
    #[error("timed out after {timeout:?} waiting for {} to connect", missing.join(", "))]
    ReadyTimeout { timeout: Duration, missing: Vec<String> },
    /// The threads reading the children's stdout are gone.
    #[error("lost the children's output")]
    LostOutput,
    /// The stop flag was raised before the start (`during`: "before the start", …).
    #[error("interrupted {during}")]
    Interrupted { during: &'static str },
    /// Preflight: outside publishers of external streams did not appear in time. `missing`
    /// names each service with the robot and stream it serves.
    #[error(
        "no publisher appeared on {} within {:.0} s: start the outside publisher in domain `{domain}` (prefix `{prefix}`, root `{}`) or make the stream `sim` again (scenario [[streams]], swarm run --external)",
        missing.join(", "),
        timeout.as_secs_f64(),
        root.display()
    )]
    MissingPublishers { missing: Vec<String>, timeout: Duration, domain: String, prefix: String, root: PathBuf },
    /// A child was ready, then ended before the start; `why` says how, with the end of its log.
    #[error("{name} died before the start: {why}")]
    DiedBeforeStart { name: String, why: String },
    /// Sending the common start time to a child failed.
    #[error("cannot send the start time to {name}: {error}")]
    SendStart { name: String, error: std::io::Error },
    /// Telling a ready child to connect its ports failed.
    #[error("cannot tell {name} to connect its ports: {error}")]
    SendConnect { name: String, error: std::io::Error },
    /// The world, the sensor or the recorder died during the run; `description` names it, says
    /// how and shows the end of its log.
    #[error("the run failed: {description}")]
    ProcessFailed { description: String },
    /// The run failed; `note` says where its results so far are.
    #[error("{error}\n{note}")]
    WithResults { error: Box<LaunchError>, note: String },
    /// Merging the latency figures failed.
    #[error(transparent)]
    Latency(#[from] LatencyError),
    /// The world left no `summary.json`.
    #[error("the world wrote no summary ({}): {error}", path.display())]
    NoSummary { path: PathBuf, error: std::io::Error },
    /// `summary.json` (or `run.json`) does not parse.
    #[error("cannot {verb} {}: {error}", path.display())]
    BadJson { verb: &'static str, path: PathBuf, error: serde_json::Error },
}
