//! `swarm sweep`: a parameter study with the in-process simulation on all cores, or with each
//! run as a lockstep multi-process `swarm run` (`--processes`).

use std::path::PathBuf;

use anyhow::{anyhow, bail, Context};
use clap::Args;

use super::exit::{ExitWith, EXIT_INTERRUPTED};
use super::ScenarioArgs;
use swarm_analysis::plot::render;
use swarm_analysis::sweep::{describe, execute, grid, in_process, to_csv, to_json, Axis, Executed, Row, Sweep};
use swarm_analysis::sweep_lockstep::{Lockstep, LockstepError};
use swarm_analysis::sweep_plot::SweepFigure;

#[derive(Args)]
pub struct SweepArgs {
    /// The base scenario and fixed overrides. Each `--set KEY=V1,V2,…` or `--set
    /// KEY=START:STOP:STEP` is an axis of the sweep (a single value just sets the field).
    #[command(flatten)]
    pub sc: ScenarioArgs,
    /// Seeds per combination: the scenario's seed, seed + 1, …
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Worker threads, i.e. runs at a time (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run each combination as a lockstep multi-process `swarm run` (world, relative_sensor,
    /// one robot_agent per robot; an iceoryx2 domain per run) instead of in-process. Lockstep
    /// equals `swarm sim`, so the table is the same but for `mode`.
    #[arg(long)]
    pub processes: bool,
    /// With --processes: keep each run's directory as DIR/run-NNNN (default: a temporary
    /// directory, removed; a failed run's directory is kept).
    #[arg(long, value_name = "DIR", requires = "processes")]
    pub out: Option<PathBuf>,
    /// With --processes: record each run to its record.mcap (keeps the run directories, by
    /// default under runs/sweep-<scenario>-<unix time>).
    #[arg(long, requires = "processes")]
    pub record: bool,
    /// With --processes: run k uses iceoryx2 domain PREFIX-k (default: sw<pid>).
    #[arg(long, value_name = "PREFIX", requires = "processes")]
    pub domain: Option<String>,
    /// Write the table (one row per run) as JSON to this file.
    #[arg(long, value_name = "FILE.json")]
    pub json: Option<PathBuf>,
    /// Write the table as CSV to this file.
    #[arg(long, value_name = "FILE.csv")]
    pub csv: Option<PathBuf>,
    /// Draw METRIC (a summary field, e.g. collisions, passed, median_progress_fraction) over two
    /// axes (heat map) or one (line), mean over seeds and the other axes, to BASE.png/.svg.
    #[arg(long, value_name = "METRIC")]
    pub plot: Option<String>,
    /// Base path of the figure (default: sweep-METRIC).
    #[arg(long, value_name = "BASE")]
    pub plot_out: Option<PathBuf>,
    /// The two parameters of the figure (default: the first two axes with more than one value):
    /// --plot-axes x,y
    #[arg(long, value_name = "X[,Y]")]
    pub plot_axes: Option<String>,
}

/// Splits the `--set` flags into axes (the base scenario gets none of them).
fn sweep_of(a: &SweepArgs) -> anyhow::Result<Sweep> {
    let mut args = a.sc.clone();
    let sets = std::mem::take(&mut args.set);
    let base = args.load()?;
    let axes: Vec<Axis> = sets.iter().map(|s| Axis::parse(&s.to_string())).collect::<Result<_, _>>()?;
    let sweep = Sweep { base, axes, seeds: a.seeds };
    if let Err(e) = sweep.check() {
        bail!("{e}");
    }
    Ok(sweep)
}

fn bar(total: usize) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {elapsed} elapsed, ETA {eta}")
            .expect("static template"),
    );
    bar
}

pub fn run(a: SweepArgs) -> anyhow::Result<()> {
    let sweep = sweep_of(&a)?;
    let threads = match a.threads {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let started = std::time::Instant::now();
    let jobs = sweep.prepare(threads)?;
    let total = jobs.len();
    let pb = bar(total);
    let done = |finished: usize, _| pb.set_position(finished as u64);
    let (rows, failure) = if a.processes {
        let ls = lockstep(&a, &sweep)?;
        // its temporary directory goes only if empty: a failed run's directory stays
        let tidy = |ls: &Lockstep| {
            if !ls.keep {
                let _ = std::fs::remove_dir(&ls.dir);
            }
        };
        let checked = ls.check(&jobs).map_err(anyhow::Error::from).and_then(|()| super::stop_flag());
        let stop = checked.inspect_err(|_| tidy(&ls))?;
        let out = execute(&jobs, threads, &|k, p| ls.run(k, p, stop), &done);
        tidy(&ls);
        super::exit::quiet_on_closed_stdout(); // every child is reaped
        finished(out, &jobs)
    } else {
        finished(execute(&jobs, threads, &in_process, &done), &jobs)
    };
    pb.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    write_table(&a, &rows)?;
    print_table(&rows);
    if let Some(m) = a.plot.as_ref().filter(|_| failure.is_none()) {
        plot(&a, &sweep, &rows, m)?;
    }
    let how = if a.processes { "lockstep process runs" } else { "runs" };
    eprintln!("{} of {total} {how} on {threads} threads in {wall:.2} s", rows.len());
    failure.map_or(Ok(()), Err)
}

/// How the runs of `--processes` are launched: the run directories and domains.
fn lockstep(a: &SweepArgs, sweep: &Sweep) -> anyhow::Result<Lockstep> {
    let keep = a.out.is_some() || a.record;
    let dir = match &a.out {
        Some(d) => d.clone(),
        None if a.record => super::timestamped_run_dir(&format!("sweep-{}", sweep.base.name)),
        None => std::env::temp_dir().join(format!("swarm-sweep-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(Lockstep {
        bin_dir: swarm_launch::default_bin_dir(),
        dir,
        domain_prefix: a.domain.clone().unwrap_or_else(Lockstep::default_prefix),
        record: a.record,
        keep,
    })
}

/// The finished rows in table order, and the error of the sweep if a run failed or it was
/// interrupted (the finished rows are still written).
fn finished<E: Into<SweepFailure>>(
    out: Executed<E>,
    jobs: &[(swarm_analysis::sweep::Params, swarm_runtime::model::scenario::Prepared)],
) -> (Vec<Row>, Option<anyhow::Error>) {
    let total = out.rows.len();
    let rows: Vec<Row> = out.rows.into_iter().flatten().collect();
    let failure = out.errors.into_iter().next().map(|(k, e)| {
        let at = describe(&jobs[k].0, jobs[k].1.scenario.seed);
        match e.into() {
            SweepFailure::Interrupted => ExitWith::new(
                EXIT_INTERRUPTED,
                format!("interrupted after {} of {total} runs (the table has the finished ones)", rows.len()),
            )
            .into(),
            SweepFailure::Failed(e) => {
                anyhow!("run {k} ({at}) failed: {e}; the table has the {} finished runs", rows.len())
            }
        }
    });
    (rows, failure)
}

/// Why a sweep ended early.
enum SweepFailure {
    Interrupted,
    Failed(String),
}

impl From<std::convert::Infallible> for SweepFailure {
    fn from(e: std::convert::Infallible) -> Self {
        match e {}
    }
}

impl From<LockstepError> for SweepFailure {
    fn from(e: LockstepError) -> Self {
        match e {
            LockstepError::Interrupted => SweepFailure::Interrupted,
            e => SweepFailure::Failed(e.to_string()),
        }
    }
}

/// `--json` and `--csv`.
fn write_table(a: &SweepArgs, rows: &[Row]) -> anyhow::Result<()> {
    if let Some(p) = &a.json {
        let text = serde_json::to_string_pretty(&to_json(rows)).expect("json");
        std::fs::write(p, text).with_context(|| format!("cannot write {}", p.display()))?;
    }
    if let Some(p) = &a.csv {
        std::fs::write(p, to_csv(rows)).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

/// One line per combination: the parameters, then mean collisions, passed, median progress and
/// ∫|d_t,all| over the seeds.
fn print_table(rows: &[Row]) {
    print!("{}", swarm_analysis::sweep::summary_table(rows));
}

fn plot(a: &SweepArgs, sweep: &Sweep, rows: &[Row], metric: &str) -> anyhow::Result<()> {
    if rows.first().and_then(|r| swarm_analysis::sweep::metric(r, metric)).is_none() {
        bail!("--plot {metric}: not a numeric summary field (e.g. collisions, passed, median_progress_fraction)");
    }
    let keys: Vec<String> = match &a.plot_axes {
        Some(s) => s.split(',').map(|k| k.trim().to_string()).collect(),
        None => sweep.axes.iter().filter(|x| x.values.len() > 1).take(2).map(|x| x.key.clone()).collect(),
    };
    for k in &keys {
        if !sweep.axes.iter().any(|x| &x.key == k) {
            bail!("--plot-axes: `{k}` is not a swept key");
        }
    }
    let x = keys.first().ok_or_else(|| anyhow!("--plot needs at least one swept --set"))?;
    let y = keys.get(1).cloned();
    let fig = SweepFigure {
        title: format!("{} · {metric} (mean over {} seeds)", sweep.base.name, sweep.seeds),
        metric: metric.to_string(),
        x_key: x.clone(),
        y_key: y.clone(),
        cells: grid(rows, metric, x, y.as_deref()),
    };
    let base = a.plot_out.clone().unwrap_or_else(|| PathBuf::from(format!("sweep-{metric}")));
    for p in render(&fig, &base)? {
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}
