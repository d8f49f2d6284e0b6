//! `swarm plot`: a run's figures from its recording; `--compare RUN_A RUN_B`: two runs overlaid.

use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::Args;
use swarm_replay::Source;
use swarm_runtime::model::scenario::{Prepared, Scenario};

use super::exit::{ExitWith, EXIT_UNUSABLE};

use swarm_analysis::plot;
use swarm_record::{Recording, RECORD_FILE};

#[derive(Args)]
pub struct PlotArgs {
    /// The run directory.
    #[arg(required_unless_present = "compare")]
    pub run_dir: Option<PathBuf>,
    /// Overlay two runs (run directories or record.mcap files): both trajectories, d_t,all,
    /// and the command difference per control tick.
    #[arg(long, num_args = 2, value_names = ["RUN_A", "RUN_B"], conflicts_with_all = ["run_dir", "snapshots"])]
    pub compare: Option<Vec<PathBuf>>,
    /// Where the figures go (default: RUN_DIR/plots; --compare: RUN_B/plots-compare, or beside
    /// RUN_B's record.mcap).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Snapshot times in seconds (three, comma-separated; default: 1/6, 1/2, 5/6 of the run).
    #[arg(long, value_delimiter = ',', value_name = "T1,T2,T3")]
    pub snapshots: Option<Vec<f64>>,
}

pub fn run(a: PlotArgs) -> anyhow::Result<()> {
    if let Some(c) = &a.compare {
        return compare(&c[0], &c[1], a.out.as_deref());
    }
    let run_dir = a.run_dir.as_ref().expect("clap: required unless --compare");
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

/// `--compare A B`: each recording opened as `swarm diff` opens it (a cut, damaged or repaired
/// one is refused with exit 2), its scenario the run directory's or the attached one.
fn compare(a: &Path, b: &Path, out: Option<&Path>) -> anyhow::Result<()> {
    let unusable = |m: String| ExitWith::new(EXIT_UNUSABLE, format!("error: {m}"));
    let load = |p: &Path| -> anyhow::Result<(Source, plot::RunData, Prepared)> {
        let src = Source::open(p).map_err(|e| unusable(e.to_string()))?;
        let dir = src.run_dir.clone().unwrap_or_else(|| src.path.parent().unwrap_or(Path::new(".")).to_path_buf());
        let sc = run_scenario(&dir, &src.rec).map_err(|e| unusable(format!("{}: its scenario: {e}", p.display())))?;
        let prep = sc.prepare().map_err(|e| unusable(format!("{}: its scenario: {e}", p.display())))?;
        if src.rec.truth.is_empty() {
            return Err(unusable(format!("{} holds no truth samples (nothing to draw)", src.path.display())).into());
        }
        let data = plot::RunData::new(&src.rec, &prep);
        Ok((src, data, prep))
    };
    let (sa, da, prep) = load(a)?;
    let (sb, db, _) = load(b)?;
    let name = |p: &Path| p.display().to_string();
    let out = out.map(Path::to_path_buf).unwrap_or_else(|| match &sb.run_dir {
        Some(d) => d.join("plots-compare"),
        None => sb.path.with_extension("plots-compare"),
    });
    let (files, d) = plot::plot_overlay((&da, &sa.rec), (&db, &sb.rec), &prep.tube, [name(a), name(b)], &out)?;
    for f in files {
        println!("{}", f.display());
    }
    match d.max {
        Some((v, i, t)) => println!("largest command difference: {v:.9} m/s² (robot {i}, t = {t:.3} s)"),
        None => println!("largest command difference: none (no control tick has a command in both)"),
    }
    println!("commands without a tick of the other run: A {}, B {}", d.only_a, d.only_b);
    Ok(())
}
