//! `swarm export`: a run's recording as CSV.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;

#[derive(Args)]
pub struct ExportArgs {
    /// The run directory.
    pub run_dir: PathBuf,
    /// One CSV per channel (header row of field names).
    #[arg(long)]
    pub csv: bool,
    /// Where the files go (default: RUN_DIR/csv).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(a: ExportArgs) -> anyhow::Result<()> {
    if !a.csv {
        bail!("choose a format: --csv");
    }
    let out = a.out.unwrap_or_else(|| a.run_dir.join("csv"));
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {pos} messages  {elapsed}").expect("static template"),
    );
    let files = swarm_record::export::export_csv(&a.run_dir, &out, |n| bar.set_position(n))?;
    bar.finish_and_clear();
    for (f, rows) in files {
        println!("{}\t{rows} rows", f.display());
    }
    Ok(())
}
