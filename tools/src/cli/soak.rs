//! `swarm soak`: a long realtime run reported window by window.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::bail;
use clap::Args;
use swarm_runtime::model::scenario::ControllerKind;

use super::{timestamped_run_dir, ScenarioArgs};
use swarm_analysis::soak::{self, SoakReport, SoakWindow};
use swarm_launch::{RunOptions, RunOutcome};
use swarm_runtime::model::Stepping;

#[derive(Args)]
pub struct SoakArgs {
    /// Built-in scenario name or a TOML file (a closed tube keeps every robot running).
    #[arg(default_value = "robotarium", value_parser = super::ScenarioName, hide_possible_values = true)]
    pub scenario: String,
    /// Controller: original or robust.
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Seed of the noise streams.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of robots.
    #[arg(long)]
    pub robots: Option<usize>,
    /// Length of the soak (s).
    #[arg(long, default_value_t = 600.0)]
    pub duration: f64,
    /// Turn odometry noise off.
    #[arg(long)]
    pub no_noise: bool,
    /// Length of one reporting window (s).
    #[arg(long, default_value_t = 10.0)]
    pub every: f64,
    /// iceoryx2 domain of the run.
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN")]
    pub domain: String,
    /// Run directory (default: runs/soak-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also record the soak's topics to record.mcap (large: the truth alone is ≈ 9 MB/s).
    #[arg(long)]
    pub record: bool,
    #[command(flatten)]
    pub live: super::live::LiveArgs,
}

impl SoakArgs {
    fn scenario_args(&self) -> ScenarioArgs {
        ScenarioArgs {
            scenario: self.scenario.clone(),
            controller: self.controller,
            seed: self.seed,
            robots: self.robots,
            duration: Some(self.duration),
            no_noise: self.no_noise,
            external: Vec::new(),
            set: Vec::new(),
        }
    }
}

pub fn run(a: SoakArgs) -> anyhow::Result<()> {
    let every = a.every;
    if let Err(m) = swarm_runtime::model::scenario::check_wait_s(every) {
        bail!("--every {m}");
    }
    let stop = super::stop_flag()?;
    let sc = a.scenario_args().load()?;
    let prep = sc.prepare()?;
    let out = a.out.unwrap_or_else(|| timestamped_run_dir("soak"));
    let opts = RunOptions { mode: Stepping::Realtime, domain: a.domain, out, record: a.record, ..Default::default() };
    let json = a.json;
    if !json {
        eprintln!(
            "swarm: soak of {} ({} robots) for {} s in realtime, domain `{}`, run directory {}",
            sc.name,
            sc.robots,
            sc.duration_s,
            opts.domain,
            opts.out.display()
        );
        print_window_header();
    }
    let session = a.live.start(&prep, &opts, json)?;
    let result = soak::soak(&prep, &opts, stop, Duration::from_secs_f64(every), |w| {
        if !json {
            // above the live status line (indicatif), which is redrawn under the row
            session.print_above(&window_row(w));
        }
    });
    session.finish();
    let (report, outcome) = result?;
    let checked = a.live.check(&outcome)?;
    super::exit::quiet_on_closed_stdout(); // every child is reaped
    if json {
        println!("{}", serde_json::to_string(&report).expect("report serialises"));
    } else {
        print_verdict(&report, &outcome);
        super::live::print_checked(&checked);
    }
    use super::exit::{ExitWith, EXIT_INTERRUPTED, EXIT_VERDICT};
    if outcome.interrupted {
        return Err(ExitWith::new(EXIT_INTERRUPTED, "").into());
    }
    super::live::expectations_hold(&checked)?;
    if report.verdict != "ok" {
        return Err(ExitWith::new(EXIT_VERDICT, format!("soak verdict: {}", report.verdict)).into());
    }
    Ok(())
}

fn print_window_header() {
    println!(
        "{:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>6} {:>10} {:>10}  (latency, lag in µs)",
        "t (s)", "cmds", "lat p50", "lat p99", "lag p50", "lag max", "cpu %", "misses", "rss MiB", "anon MiB"
    );
}

fn window_row(w: &SoakWindow) -> String {
    let rss: u64 = w.memory.values().map(|m| m.rss_kib).sum();
    let anon: u64 = w.memory.values().map(|m| m.anon_kib).sum();
    format!(
        "{:>8.1} {:>4}/{:<4} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>7.1} {:>6} {:>10.1} {:>10.1}",
        w.t_s,
        w.commands,
        w.expected,
        w.latency_p50_us,
        w.latency_p99_us,
        w.lag_p50_us,
        w.lag_max_us,
        w.cpu_percent,
        w.world_misses,
        rss as f64 / 1024.0,
        anon as f64 / 1024.0
    )
}

fn print_verdict(report: &SoakReport, outcome: &RunOutcome) {
    println!("memory growth (RssAnon, first → last window):");
    for (name, g) in &report.anon_growth_kib {
        println!("  {name:<18} {g:+} KiB");
    }
    println!(
        "latency drift {:+.2} µs/min, lag drift {:+.2} µs/min, commands delivered {:.2} %",
        report.latency_slope_us_per_min,
        report.lag_slope_us_per_min,
        100.0 * report.delivery
    );
    println!("verdict: {}", report.verdict);
    println!("run directory {} (soak.json, soak.csv)", outcome.run_dir.display());
    if outcome.interrupted {
        println!("(stopped early by a signal)");
    }
}
