//! `swarm report`: a run directory's metrics, latency table and per-process statistics.

use std::path::PathBuf;

use clap::Args;

use crate::analysis::report;

#[derive(Args)]
pub struct ReportArgs {
    /// A run directory written by `swarm run`.
    pub run_dir: PathBuf,
}

pub fn run(a: ReportArgs) -> anyhow::Result<()> {
    let run = report::load(&a.run_dir)?;
    super::print_summary(&run.summary);
    print!("{}", report::render(&run));
    Ok(())
}
