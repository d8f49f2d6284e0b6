//! `swarm compare`: original vs robust over several seeds (the paper's comparison).

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::{ControllerKind, Scenario};

use super::ScenarioArgs;

#[derive(Args)]
pub struct CompareArgs {
    #[command(flatten)]
    pub sc: ScenarioArgs,
    /// Number of seeds (seed, seed+1, …).
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// Print the per-seed results as JSON.
    #[arg(long)]
    pub json: bool,
    /// Draw the first seed's figures into DIR (PNG and SVG): d_t,all of both controllers
    /// (compare_dt_all), both side by side at three instants with safety circles
    /// (compare_snapshots), robot 0's drift and velocity error (compare_drift_velocity).
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

pub fn run(a: CompareArgs) -> anyhow::Result<()> {
    let seeds = a.seeds;
    if seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let base = a.sc.load()?;
    base.prepare()?;
    let (rows, series) = simulate(&base, seeds, a.plot.is_some())?;
    if let (Some(dir), [o, r]) = (&a.plot, &series[..]) {
        let title = format!("{} · seed {} · {} robots", base.name, base.seed, base.robots);
        let files = swarm_analysis::plot::plot_compare(
            (o, &rows[0][0]),
            (r, &rows[0][1]),
            base.timing.physics_dt_s,
            &title,
            dir,
        )?;
        for f in files.into_iter().chain(paper_figures(&base, dir, &title)?) {
            eprintln!("swarm: wrote {}", f.display());
        }
    }
    if a.json {
        let v: Vec<_> = rows.iter().map(|p| serde_json::json!({"original": p[0], "robust": p[1]})).collect();
        println!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
        return Ok(());
    }
    print!("{}", swarm_analysis::report::compare_table(&base.name, &rows));
    Ok(())
}

/// Per seed `[original, robust]`, and the d_t,all series of the first seed's two runs (if asked).
type Runs = (Vec<Vec<Summary>>, Vec<Vec<f64>>);

/// Both controllers for every seed (`[original, robust]` per seed), with a progress bar; with
/// `series`, the d_t,all series of the first seed's two runs.
fn simulate(base: &Scenario, seeds: u64, series: bool) -> anyhow::Result<Runs> {
    let bar = indicatif::ProgressBar::new(seeds * 2);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {elapsed} (eta {eta})")
            .expect("static template"),
    );
    let mut rows = Vec::new();
    let mut all_series = Vec::new();
    for k in 0..seeds {
        let mut pair = Vec::new();
        for kind in [ControllerKind::Original, ControllerKind::Robust] {
            let mut sc = base.clone();
            sc.seed = base.seed + k;
            sc.controller.kind = kind;
            let prep = sc.prepare()?;
            let (s, d) = swarm_sim::run(&prep, None, series && k == 0)?;
            all_series.extend(d);
            pair.push(s);
            bar.inc(1);
        }
        rows.push(pair);
    }
    bar.finish_and_clear();
    Ok((rows, all_series))
}

/// The side-by-side snapshots and the drift/velocity-error figure of the first seed, from the
/// reference simulation's trace of each controller.
fn paper_figures(base: &Scenario, dir: &std::path::Path, title: &str) -> anyhow::Result<Vec<PathBuf>> {
    let mut tracks = Vec::new();
    for kind in [ControllerKind::Original, ControllerKind::Robust] {
        let mut sc = base.clone();
        sc.controller.kind = kind;
        let prep = sc.prepare()?;
        let mut trace = Vec::new();
        swarm_sim::run(&prep, Some(&mut trace), false)?;
        tracks.push(swarm_analysis::paper_figs::Track::from_trace(&String::from_utf8_lossy(&trace)));
    }
    let tube = base.build_tube()?;
    let files =
        swarm_analysis::paper_figs::plot_paper_figures(&tracks[0], &tracks[1], &tube, base.controller.r_s, title, dir)?;
    Ok(files)
}
