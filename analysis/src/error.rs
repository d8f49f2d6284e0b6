//! The error types of the analysis modules: [`PlotError`], [`ReportError`],
//! [`BenchError`], [`SoakError`].

use std::path::PathBuf;

use swarm_runtime::model::scenario::ScenarioError;
use swarm_runtime::report::latency::LatencyError;

use swarm_launch::LaunchError;
use swarm_runtime::report::FileError;
use swarm_sim::SimError;

/// Drawing a figure failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The plotting backend failed (its error's `Debug` text).
    #[error("drawing failed: {0}")]
    Draw(String),
    /// Writing the drawn file failed (the backend's error's `Debug` text).
    #[error("writing {}: {detail}", path.display())]
    Present { path: PathBuf, detail: String },
    #[error(transparent)]
    File(#[from] FileError),
}

/// A run directory that cannot be read ([`super::report::load`]).
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{}: no such directory", .0.display())]
    NoSuchDirectory(PathBuf),
    #[error("{} is not a directory (expected a run directory written by `swarm run`)", .0.display())]
    NotADirectory(PathBuf),
    #[error(
        "{} is not a run directory: it has no summary.json (a run directory is what `swarm run` writes, e.g. runs/paper-sim-robust-realtime-<time>)",
        .0.display()
    )]
    NotARunDirectory(PathBuf),
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{} is not a run summary: {error}", path.display())]
    NotASummary { path: PathBuf, error: serde_json::Error },
    #[error("{} is not JSON: {error}", path.display())]
    NotJson { path: PathBuf, error: serde_json::Error },
    #[error("{}: bad `processes`: {error}", path.display())]
    BadProcesses { path: PathBuf, error: serde_json::Error },
    #[error(transparent)]
    Latency(#[from] LatencyError),
}

/// `swarm bench` failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("--robots needs at least one swarm size")]
    NoSizes,
    #[error("--duration must be a positive number of seconds, got {0}")]
    BadDuration(f64),
    #[error("--floor-duration must be a positive number of seconds, got {0}")]
    BadFloorDuration(f64),
    /// The bench scenario with this many robots is not valid.
    #[error("bench scenario with {robots} robots: {error}")]
    Scenario { robots: usize, error: ScenarioError },
    #[error(transparent)]
    Prepare(#[from] ScenarioError),
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("realtime run with {robots} robots: {error}")]
    RealtimeRun { robots: usize, error: LaunchError },
    #[error("lockstep run: {0}")]
    LockstepRun(LaunchError),
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error("{}: no latency.json", .0.display())]
    NoLatency(PathBuf),
    #[error("no world statistics")]
    NoWorldStatistics,
    /// Measuring the machine's floor failed.
    #[error("measuring the floor: {0}")]
    Floor(String),
    #[error("--background-load {0}: at most {max} busy processes", max = crate::bench::MAX_BACKGROUND_LOAD)]
    BadBackgroundLoad(usize),
    #[error(transparent)]
    File(#[from] FileError),
}

/// `swarm soak` failed.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    #[error("the run ended before the soak monitor could join it")]
    EndedBeforeMonitor,
    #[error("the launcher thread panicked")]
    LauncherPanicked,
    #[error(transparent)]
    Launch(#[from] LaunchError),
}
