//! `swarm sweep --processes`: each run of a sweep as a lockstep multi-process `swarm run`
//! (world, relative_sensor and one robot_agent per robot, in an iceoryx2 domain of its own), its
//! summary read from the run's `summary.json` by the launcher. Lockstep is bit-identical to the
//! in-process simulation, so the table equals the in-process one (but for `mode`).
//!
//! Run `k` uses domain `<prefix>-<k>` and run directory `<dir>/run-<k>`. Without `keep`, a run's
//! directory is removed once the run succeeded (a failed run's directory stays for its logs).
//! The launcher reaps every child of a run and removes the run's shared memory before the run
//! counts as done.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use swarm_runtime::ipc;
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::Prepared;

use swarm_launch::{LaunchError, RunOptions};
use swarm_runtime::model::Stepping;

/// How the runs of a sweep are launched.
#[derive(Debug, Clone)]
pub struct Lockstep {
    /// Where the process binaries are.
    pub bin_dir: PathBuf,
    /// The runs' directories go under it.
    pub dir: PathBuf,
    /// Run `k` is in iceoryx2 domain `<domain_prefix>-<k>`.
    pub domain_prefix: String,
    /// Record every run to its `record.mcap`.
    pub record: bool,
    /// Keep every run's directory (otherwise only failed runs' directories stay).
    pub keep: bool,
}

/// Why a run of a `--processes` sweep failed.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    #[error("the scenario has external streams ({0}); a sweep has no outside publishers: make them `sim`")]
    External(String),
    #[error(transparent)]
    Domain(#[from] ipc::IpcError),
    #[error("{error} (run directory {})", dir.display())]
    Launch { error: Box<LaunchError>, dir: PathBuf },
    #[error("interrupted")]
    Interrupted,
}

impl Lockstep {
    /// The default domain prefix of this process: `sw<pid>`.
    pub fn default_prefix() -> String {
        format!("sw{}", std::process::id())
    }

    /// Checks what holds for every run before the first: no external streams, and the domain
    /// of the last run (the longest name) is valid.
    pub fn check(&self, jobs: &[(super::sweep::Params, Prepared)]) -> Result<(), LockstepError> {
        if let Some((_, p)) = jobs.iter().find(|(_, p)| !p.scenario.external_streams().is_empty()) {
            let streams: Vec<String> =
                p.scenario.external_streams().iter().map(|(t, i)| format!("{} of robot {i}", t.suffix())).collect();
            return Err(LockstepError::External(streams.join(", ")));
        }
        ipc::validate_domain(&self.domain(jobs.len().saturating_sub(1)))?;
        Ok(())
    }

    fn domain(&self, k: usize) -> String {
        format!("{}-{k}", self.domain_prefix)
    }

    /// The options of run `k`.
    pub fn options(&self, k: usize) -> RunOptions {
        RunOptions {
            mode: Stepping::Lockstep,
            domain: self.domain(k),
            out: self.dir.join(format!("run-{k:04}")),
            bin_dir: self.bin_dir.clone(),
            record: self.record,
            restarts: 0,
            ..Default::default()
        }
    }

    /// Runs run `k` as a lockstep `swarm run` and returns its summary; `stop` (Ctrl-C) stops it.
    pub fn run(&self, k: usize, prep: &Prepared, stop: &AtomicBool) -> Result<Summary, LockstepError> {
        if stop.load(Ordering::SeqCst) {
            return Err(LockstepError::Interrupted);
        }
        let opts = self.options(k);
        let outcome = match swarm_launch::run(prep, &opts, stop) {
            Ok(o) => o,
            Err(error) if interrupted(&error) => return Err(LockstepError::Interrupted),
            Err(error) => return Err(LockstepError::Launch { error: Box::new(error), dir: opts.out }),
        };
        if outcome.interrupted {
            return Err(LockstepError::Interrupted);
        }
        if !self.keep {
            let _ = std::fs::remove_dir_all(&opts.out);
        }
        Ok(outcome.summary)
    }
}

/// The launch was stopped by the stop flag before its start.
fn interrupted(e: &LaunchError) -> bool {
    match e {
        LaunchError::Interrupted { .. } => true,
        LaunchError::WithResults { error, .. } => interrupted(error),
        _ => false,
    }
}
