//! `swarm agents`: the agents host of a split run. Starts the chosen robots' agents and a
//! Zenoh bridge to the world host (`swarm run --remote-agents` there), starts the agents at the
//! world's start time and stops them when the world host's run ends.

use std::path::PathBuf;

use clap::Args;
use swarm_bridge::keys;
use swarm_runtime::model::scenario::{Assignment, ControllerKind};

use super::bridge::ZenohArgs;
use super::{timestamped_run_dir, ScenarioArgs};
use swarm_launch::RunOptions;
use swarm_runtime::model::Stepping;

#[derive(Args)]
pub struct AgentsArgs {
    /// Built-in scenario name or a TOML file: the same as the world host's.
    #[arg(default_value = "paper-sim", value_parser = super::ScenarioName, hide_possible_values = true)]
    pub scenario: String,
    /// The robots whose agents run here, e.g. `0-4` or `0,2,5`.
    #[arg(long, value_name = "ROBOTS")]
    pub robots: String,
    /// Number of robots of the scenario (as `swarm run --robots` on the world host).
    #[arg(long, value_name = "N")]
    pub count: Option<usize>,
    /// Controller (as on the world host).
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Seed (as on the world host).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated duration, s (as on the world host).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Odometry noise off (as on the world host).
    #[arg(long)]
    pub no_noise: bool,
    /// Scenario fields by dotted path (as on the world host), e.g. `--set controller.k4=0.5`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Assignment>,
    /// The world host's mode.
    #[arg(long, value_enum, default_value_t = Stepping::Realtime)]
    pub mode: Stepping,
    /// This host's iceoryx2 domain; the key expressions carry it, so it is the world host's too.
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN)]
    pub domain: String,
    /// Directory for the agents' logs, statistics and the bridge's report.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the agents from this binary, one built around a controller of your own (as
    /// `swarm run --agent-bin`).
    #[arg(long, value_name = "PATH")]
    pub agent_bin: Option<PathBuf>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Refused here: the ROS 2 bridge runs beside the world (docs/ROS2.md, "Split runs").
    #[arg(long, hide = true)]
    pub ros2: bool,
    /// Refused here, as --ros2.
    #[arg(long = "ros2-external", hide = true, value_name = "STREAM:ROBOTS")]
    pub ros2_external: Vec<String>,
}

pub fn run(a: AgentsArgs) -> anyhow::Result<()> {
    if a.ros2 || !a.ros2_external.is_empty() {
        anyhow::bail!("{}", super::ros2::NOT_ON_AGENTS_HOST);
    }
    a.zenoh.validate()?;
    let stop = super::stop_flag()?;
    let sa = ScenarioArgs {
        scenario: a.scenario.clone(),
        controller: a.controller,
        seed: a.seed,
        robots: a.count,
        duration: a.duration,
        no_noise: a.no_noise,
        external: Vec::new(),
        set: a.set.clone(),
    };
    let mut sc = sa.load()?;
    super::run::set_agent_bin(&mut sc, a.agent_bin.as_deref())?;
    a.zenoh.apply_link(&mut sc)?;
    let robots = keys::parse_robots(&a.robots, sc.robots).map_err(|e| anyhow::anyhow!("--robots: {e}"))?;
    let prep = sc.prepare()?;
    let out = a.out.unwrap_or_else(|| timestamped_run_dir(&format!("{}-agents", sc.name)));
    let opts = RunOptions { mode: a.mode, domain: a.domain, out, record: false, ..Default::default() };
    eprintln!(
        "swarm agents: {} robot(s) of {} ({} mode, domain `{}`), directory {}",
        robots.len(),
        sc.name,
        a.mode.as_str(),
        opts.domain,
        opts.out.display()
    );
    let o = swarm_launch::remote::run_agents(&prep, &opts, &a.zenoh.split_part(robots), stop)?;
    super::exit::quiet_on_closed_stdout(); // every child is reaped
    println!("swarm agents: {}", o.why);
    for e in &o.ended {
        println!("  {e}");
    }
    if let Some(r) = &o.bridge_report {
        println!("  bridge report       {}", r.display());
    }
    println!("  directory           {}", o.run_dir.display());
    if let Some(why) = o.bridge_failed {
        anyhow::bail!("{why}\nthe agents were stopped; the world host puts their robots on the fallback");
    }
    Ok(())
}
