//! The `swarm` sub-commands, one file each: its arguments, parsed ([`command`]: the whole
//! command line), and the call into the library that does the work.
//!
//! Every sub-command returns `anyhow::Result<()>`; `main` prints an error as
//! `swarm: error: <message>` and exits 1.

pub mod agents;
pub mod architecture;
pub mod bench;
pub mod bridge;
pub mod bw;
pub mod certs;
pub mod command;
pub mod compare;
pub mod completions;
pub mod contract;
pub mod diff;
pub mod echo;
pub mod exit;
pub mod export;
pub mod hz;
pub mod list;
pub mod live;
pub mod play;
pub mod plot;
pub mod record;
pub mod report;
pub mod ros2;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod soak;
pub mod sweep;
pub mod view;

use std::path::PathBuf;

use clap::Args;
use swarm_runtime::model::faults::{FaultCounters, FaultEvent};
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::{Assignment, ControllerKind, ExternalOverride, Overrides, Scenario};

/// Scenario selection and overrides shared by every sub-command that runs a swarm.
#[derive(Args, Clone)]
pub struct ScenarioArgs {
    /// Built-in scenario name (paper-sim, robotarium) or a TOML file.
    #[arg(default_value = "paper-sim", value_parser = ScenarioName, hide_possible_values = true)]
    pub scenario: String,
    /// Controller: original (u1+u2+u3) or robust (u1..u5).
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Seed of the noise streams.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of robots.
    #[arg(long)]
    pub robots: Option<usize>,
    /// Simulated duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Turn odometry noise off.
    #[arg(long)]
    pub no_noise: bool,
    /// Take a stream from an outside publisher instead of the simulation (repeatable):
    /// STREAM:ROBOTS with STREAM = odometry | neighbors | command and ROBOTS = 0 | 0,2 | 1-3 | all,
    /// e.g. `--external neighbors:0`. Same as `[[streams]]` in the scenario. `swarm sim` has no
    /// outside publishers and ignores it.
    #[arg(long, value_name = "STREAM:ROBOTS")]
    pub external: Vec<ExternalOverride>,
    /// Set any scenario field by its dotted path (repeatable), applied after the other flags:
    /// `--set controller.k4=0.5 --set robots=10 --set controller.feedforward=filtered`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Assignment>,
}

/// A scenario argument: any text (a built-in name or a file, [`Scenario::load`] tells them
/// apart), with the built-in names as the values shell completion offers (bash falls back to
/// file names when none matches).
#[derive(Clone)]
pub struct ScenarioName;

impl clap::builder::TypedValueParser for ScenarioName {
    type Value = String;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<String, clap::Error> {
        clap::builder::StringValueParser::new().parse_ref(cmd, arg, value)
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        let names = swarm_runtime::model::scenario::BUILTIN_NAMES.iter();
        Some(Box::new(names.map(|n| clap::builder::PossibleValue::new(*n))))
    }
}

impl ScenarioArgs {
    /// The scenario with the overrides applied.
    pub fn load(&self) -> anyhow::Result<Scenario> {
        let mut sc = Scenario::load(&self.scenario)?;
        sc.apply(&Overrides {
            controller: self.controller,
            seed: self.seed,
            robots: self.robots,
            duration_s: self.duration,
            no_noise: self.no_noise,
            external: self.external.clone(),
        });
        sc.apply_sets(&self.set)?;
        Ok(sc)
    }
}

/// `runs/<name>-<unix time>`: the default run directory.
pub fn timestamped_run_dir(name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    PathBuf::from("runs").join(format!("{name}-{secs}"))
}

/// The launcher's stop flag (Ctrl-C, SIGTERM).
pub fn stop_flag() -> anyhow::Result<&'static std::sync::atomic::AtomicBool> {
    Ok(swarm_runtime::ipc::install_stop_handler()?)
}

fn fmt_opt(v: Option<f64>, unit: &str) -> String {
    v.map(|x| format!("{x:.3} {unit}")).unwrap_or_else(|| "—".into())
}

/// The summary of a run as `swarm sim`, `swarm run` and `swarm report` print it.
pub fn print_summary(s: &Summary) {
    println!("{} · {} controller · seed {} · {} robots · {} mode", s.scenario, s.controller, s.seed, s.robots, s.mode);
    println!("  simulated           {:.3} s", s.duration_s);
    println!("  passed              {}/{}  (all passed at {})", s.passed, s.robots, fmt_opt(s.all_passed_at_s, "s"));
    print_progress(s);
    println!("  collisions          {}", s.collisions);
    println!("  min separation      {}", fmt_opt(s.min_separation_m, "m"));
    println!("  ∫|d_t,all| dt       {:.4} m·s", s.dt_all_integral);
    println!("  min d_t,all         {:.4} m", s.dt_all_min);
    println!("  boundary violation  {:.2} % of robot-steps", 100.0 * s.boundary_violation_fraction);
    println!("  trajectory digest   {}", s.trajectory_digest);
}

/// The progress lines of the summary: the swarm's median and each robot's progress.
fn print_progress(s: &Summary) {
    let closed = s.progress.first().is_some_and(|p| p.laps.is_some());
    let unit = if closed { "laps" } else { "of the way" };
    println!(
        "  median progress     {:.2} m ({:.2} {unit}), mean speed along the tube {:.3} m/s",
        s.median_progress_m, s.median_progress_fraction, s.mean_speed_along_tube_mps
    );
    let per: Vec<String> = s
        .progress
        .iter()
        .map(|p| match p.passed_at_s {
            Some(t) => format!("{:.1} m@{t:.1}s", p.progress_m),
            None => format!("{:.1} m", p.progress_m),
        })
        .collect();
    if !per.is_empty() {
        println!("  per robot           {}", per.join(", "));
    }
}

/// Prints the non-zero fault counters and the fault events (at most 40 of them).
pub fn print_faults(faults: &FaultCounters, events: &[FaultEvent], file: &str) {
    if !faults.is_zero() {
        let parts: Vec<String> =
            faults.entries().iter().filter(|(_, v)| *v > 0).map(|(k, v)| format!("{k} {v}")).collect();
        println!("  faults              {}", parts.join(", "));
    }
    if !events.is_empty() {
        println!("  events ({}{file}):", events.len());
        for e in events.iter().take(40) {
            println!("    {e}");
        }
        if events.len() > 40 {
            println!("    … {} more", events.len() - 40);
        }
    }
}
