//! `swarm plot`: a run's figures from its recording.

use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::Args;
use swarm_runtime::model::scenario::Scenario;

use swarm_analysis::plot;
use swarm_record::{Recording, RECORD_FILE};

#[derive(Args)]
pub struct PlotArgs {
    /// The run directory.
    pub run_dir: PathBuf,
    /// Where the figures go (default: RUN_DIR/plots).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Snapshot times in seconds (three, comma-separated; default: 1/6, 1/2, 5/6 of the run).
    #[arg(long, value_delimiter = ',', value_name = "T1,T2,T3")]
    pub snapshots: Option<Vec<f64>>,
}

pub fn run(a: PlotArgs) -> anyhow::Result<()> {
    let run_dir = &a.run_dir;
    let rec_path = run_dir.join(RECORD_FILE);
    if !rec_path.is_file() {
        bail!("{} has no {} (was the run made with --no-record?)", run_dir.display(), RECORD_FILE);
    }
    let bar = indicatif::ProgressBar::new(6);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}  {elapsed}").expect("static template"),
    );
    bar.set_message("reading the recording");
    let rec = Recording::read(&rec_path, |_, _| bar.tick())?;
    bar.inc(1);
    let sc = run_scenario(run_dir, &rec)?;
    let prep = sc.prepare()?;
    if rec.truth.is_empty() {
        bail!("{} holds no truth samples", rec_path.display());
    }
    bar.set_message("computing d_t,all");
    let data = plot::RunData::new(&rec, &prep);
    bar.inc(1);
    let at = match a.snapshots {
        None => None,
        Some(v) if v.len() != 3 || v.iter().any(|t| !t.is_finite()) => {
            bail!("--snapshots takes three times in seconds, like 5,15,25; got {v:?}")
        }
        Some(v) => {
            let idx = |t: f64| data.t.iter().position(|&x| x >= t - 1e-9).unwrap_or(data.t.len() - 1);
            Some([idx(v[0]), idx(v[1]), idx(v[2])])
        }
    };
    let out = a.out.unwrap_or_else(|| run_dir.join("plots"));
    let files = plot::plot_run(&data, &prep.tube, &out, at, |what| {
        bar.set_message(format!("drew {what}"));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}

/// The run's `scenario.toml`, else the scenario attached to the recording.
fn run_scenario(run_dir: &Path, rec: &Recording) -> anyhow::Result<Scenario> {
    let sc_path = run_dir.join("scenario.toml");
    Ok(match Scenario::load(&sc_path.to_string_lossy()) {
        Ok(s) => s,
        Err(e) => match &rec.scenario_toml {
            Some(t) => Scenario::from_toml_str(t, "record.mcap attachment")?,
            None => return Err(e.into()),
        },
    })
}
