//! `swarm export`: a run's recording as CSV, or as a rosbag2 directory (`--rosbag2`).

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
    /// Write a rosbag2 directory OUT_DIR (MCAP storage) of the ROS 2 topics of docs/ROS2.md,
    /// for `ros2 bag play`: `swarm export --rosbag2 RUN_DIR OUT_DIR` (OUT_DIR must not exist).
    #[arg(long, conflicts_with_all = ["csv", "out"], requires = "out_dir")]
    pub rosbag2: bool,
    /// With --rosbag2: the bag directory to create.
    #[arg(value_name = "OUT_DIR", requires = "rosbag2")]
    pub out_dir: Option<PathBuf>,
    /// With --rosbag2: rate (Hz) of the state topics.
    #[arg(long = "ros2-rate", value_name = "HZ", default_value_t = swarm_ros2::map::DEFAULT_RATE_HZ, requires = "rosbag2")]
    pub ros2_rate: f64,
}

pub fn run(a: ExportArgs) -> anyhow::Result<()> {
    if let (true, Some(dir)) = (a.rosbag2, &a.out_dir) {
        let done = swarm_ros2::rosbag2::export(&a.run_dir, dir, a.ros2_rate)?;
        for (topic, n) in &done.topics {
            println!("{topic}\t{n} messages");
        }
        println!("rosbag2 {} ({})", dir.display(), done.file.display());
        return Ok(());
    }
    if !a.csv {
        bail!("choose a format: --csv or --rosbag2 OUT_DIR");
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
