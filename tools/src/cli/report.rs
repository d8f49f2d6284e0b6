//! `swarm report`: a run directory's metrics, latency table and per-process statistics.

use std::path::PathBuf;

use clap::Args;

use swarm_analysis::report;

#[derive(Args)]
pub struct ReportArgs {
    /// A run directory written by `swarm run`.
    pub run_dir: PathBuf,
    /// Print the run as one JSON object (summary, latency, processes, wall_s).
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ReportArgs) -> anyhow::Result<()> {
    let run = report::load(&a.run_dir)?;
    if a.json {
        let v = serde_json::json!({
            "dir": run.dir, "summary": run.summary, "latency": run.latency,
            "processes": run.processes, "wall_s": run.wall_s,
        });
        println!("{v}");
        return Ok(());
    }
    super::print_summary(&run.summary);
    print!("{}", report::render(&run));
    Ok(())
}
