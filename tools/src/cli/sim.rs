//! `swarm sim`: the reference simulation in one process.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;

use super::{print_faults, print_summary, ScenarioArgs};

#[derive(Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub sc: ScenarioArgs,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write one CSV row per robot per control tick to this file.
    #[arg(long, value_name = "FILE.csv")]
    pub trace: Option<PathBuf>,
}

pub fn run(a: SimArgs) -> anyhow::Result<()> {
    let sc = a.sc.load()?;
    let prep = sc.prepare()?;
    let mut file = match &a.trace {
        Some(p) => Some(BufWriter::new(
            std::fs::File::create(p).map_err(|e| anyhow!("cannot create trace file {}: {e}", p.display()))?,
        )),
        None => None,
    };
    let started = std::time::Instant::now();
    let (summary, _, report) = swarm_sim::run_report(&prep, file.as_mut().map(|f| f as &mut dyn Write), false)
        .map_err(|e| anyhow!("writing the trace failed: {e}"))?;
    if let Some(mut f) = file {
        f.flush().map_err(|e| anyhow!("writing the trace failed: {e}"))?;
    }
    let wall = started.elapsed().as_secs_f64();
    if a.json {
        println!("{}", serde_json::to_string(&summary).expect("summary serialises"));
    } else {
        print_summary(&summary);
        print_faults(&report.counters, &report.events, "");
        println!("  wall time           {wall:.3} s");
    }
    Ok(())
}
