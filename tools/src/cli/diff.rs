//! `swarm diff RUN_A RUN_B`: what differs between two recordings — run directories, MCAP files
//! or rosbag2 directories, read as `swarm play` reads them — (exit 0 equal, 1 different, 2
//! unusable input).

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use swarm_replay::diff::{self, Tolerance, Tolerances};
use swarm_replay::Source;

use super::exit::{ExitWith, EXIT_DIFFERENT, EXIT_UNUSABLE};

#[derive(Args)]
pub struct DiffArgs {
    /// The first run directory or record.mcap, or a rosbag2 directory of the swarm's ROS 2
    /// topics (with --scenario).
    pub a: PathBuf,
    /// The second run directory or record.mcap, or a rosbag2 directory (with --scenario).
    pub b: PathBuf,
    /// The scenario of the rosbag2 directories' run (FILE or built-in NAME; a bag carries none).
    #[arg(long, value_name = "FILE|NAME")]
    pub scenario: Option<String>,
    /// A floating-point field's tolerance (repeatable): FIELD=VALUE with FIELD a column
    /// (`a_c_x`), a vector (`a_c`), either after its payload (`command.a_c`, `truth.robots.p`,
    /// `neighbors.rel.v`), or `*` for every floating-point field.
    #[arg(long, value_name = "FIELD=VALUE")]
    pub tolerance: Vec<Tolerance>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: DiffArgs) -> anyhow::Result<()> {
    let unusable = |e: &dyn std::fmt::Display| ExitWith::new(EXIT_UNUSABLE, format!("error: {e}"));
    let sc = super::play::bag_scenario(a.scenario.as_deref(), &[&a.a, &a.b]).map_err(|e| unusable(&e))?;
    let open = |p: &PathBuf| Source::open_with(p, sc.as_ref()).map_err(|e| unusable(&e));
    let (x, y) = (open(&a.a)?, open(&a.b)?);
    let report = diff::diff(&x, &y, &Tolerances(a.tolerance));
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        diff::print_text(&report, &mut out)?;
    }
    out.flush()?;
    if !report.equal {
        return Err(ExitWith::new(EXIT_DIFFERENT, String::new()).into());
    }
    Ok(())
}
