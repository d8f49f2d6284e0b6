//! [`HilError`]: why the harness failed.

use std::time::Duration;

use swarm_launch::LaunchError;
use swarm_runtime::ipc;
use swarm_runtime::model::scenario::ScenarioError;

/// Why the harness failed. The messages name the domain, the tick or the service concerned.
#[derive(Debug, thiserror::Error)]
pub enum HilError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Ipc(#[from] ipc::IpcError),
    /// The launcher failed (when the run is torn down).
    #[error(transparent)]
    Launch(#[from] LaunchError),
    #[error("domain `{domain}` is in use; pick another with HilBuilder::domain")]
    DomainInUse { domain: String },
    #[error("the run in domain `{domain}` was not connected within {timeout:?}")]
    NotConnected { domain: String, timeout: Duration },
    #[error("the run in domain `{domain}` did not start within {timeout:?}")]
    NotStarted { domain: String, timeout: Duration },
    /// The run ended while the harness waited (`what`: for what), with the launcher's error.
    #[error("{what}: {error}")]
    RunFailed { what: String, error: Box<LaunchError> },
    /// The run ended normally while the harness waited.
    #[error("{what} (the run ended normally)")]
    RunEnded { what: String },
    #[error("{}the launcher thread panicked", what.as_ref().map(|w| format!("{w}: ")).unwrap_or_default())]
    LauncherPanicked { what: Option<String> },
    /// There is no run (any more) to ask.
    #[error("{0}")]
    NoRun(String),
    #[error("lock-step truth jumped from tick {want} ns to {at} ns")]
    TickJumped { want: u64, at: u64 },
    #[error("no truth of tick t = {want} ns within {timeout:?}")]
    NoTick { want: u64, timeout: Duration },
    /// Publishing on a stream the harness does not replace.
    #[error("robot {robot}'s {what} is not replaced: use HilBuilder::replace(RobotTopic::{what}, {robot})")]
    NotReplaced { robot: usize, what: &'static str },
    #[error("no sample of t = {t_ns} ns on {service} within {timeout:?}")]
    NoSample { t_ns: u64, service: String, timeout: Duration },
}
