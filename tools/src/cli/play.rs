//! `swarm play RUN_DIR`: a recording's streams published into a live domain (realtime or
//! lock-step, optionally against today's agents).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::bail;
use clap::Args;
use swarm_replay::play::{self, keys::Keys, plan::Kind, PlayOptions};
use swarm_replay::Source;
use swarm_runtime::model::scenario::{ExternalOverride, RobotSet, RobotTopic, Scenario};

use super::exit::{ExitWith, EXIT_INTERRUPTED, EXIT_UNUSABLE};

#[derive(Args)]
pub struct PlayArgs {
    /// The run directory (or its record.mcap), or a rosbag2 directory of the swarm's ROS 2
    /// topics (with --scenario).
    pub run_dir: PathBuf,
    /// The scenario of a rosbag2 directory's run (FILE or built-in NAME; a bag carries none).
    #[arg(long, value_name = "FILE|NAME")]
    pub scenario: Option<String>,
    /// iceoryx2 domain to play into (it must have no publisher of the played services).
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN")]
    pub domain: String,
    /// Realtime speed: 1 = as recorded, 2 = twice as fast, 0 = without pacing.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Tick by tick: publish each control tick's recorded inputs, then wait for the live
    /// controllers' commands of that tick (deterministic); records the replay to --out.
    #[arg(long)]
    pub lockstep: bool,
    /// Topics to play (comma-separated): truth, odometry, neighbors, command (default: all;
    /// with --lockstep all but command).
    #[arg(long, value_delimiter = ',')]
    pub topics: Option<Vec<Kind>>,
    /// Robots whose streams are played: 0 | 0,2 | 1-3 | all.
    #[arg(long)]
    pub robots: Option<String>,
    /// Start at this simulated time (s).
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// End at this simulated time (s; default: the end of the recording).
    #[arg(long)]
    pub end: Option<f64>,
    /// Play again from the start when the end is reached (realtime; until Ctrl-C).
    #[arg(long = "loop")]
    pub looped: bool,
    /// Start paused (a terminal's space resumes, s steps one control tick).
    #[arg(long)]
    pub pause: bool,
    /// Start today's robot_agent for every played robot against the replayed inputs (lock-step,
    /// or realtime at --rate 1); `swarm diff RUN_DIR OUT` then compares their commands with the
    /// recorded ones.
    #[arg(long)]
    pub agents: bool,
    /// Robot I's controller is an outside program (command:I, repeatable): the player waits for
    /// its publisher and records its commands instead of starting an agent.
    #[arg(long, value_name = "command:ROBOTS")]
    pub external: Vec<ExternalOverride>,
    /// The replay's run directory (--lockstep, --agents, --external; default:
    /// runs/<run>-play-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Longest wait for a tick's command (s, --lockstep); a command missing then is reported.
    #[arg(long, default_value_t = 10.0)]
    pub tick_timeout: f64,
}

/// The scenario `--scenario` names for the rosbag2 directories among `inputs` (a bag carries
/// none; [`Source::open_with`] refuses a bag without it); refused when no input is a bag (a
/// recording carries its own).
pub(super) fn bag_scenario(scenario: Option<&str>, inputs: &[&Path]) -> anyhow::Result<Option<Scenario>> {
    let Some(s) = scenario else { return Ok(None) };
    if !inputs.iter().any(|p| swarm_replay::rosbag2::is_bag(p)) {
        let names: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
        bail!(
            "--scenario is for a rosbag2 directory: {} {} a recording, which carries its own",
            names.join(" and "),
            if names.len() == 1 { "is" } else { "are each" }
        );
    }
    Ok(Some(Scenario::load(s).and_then(|sc| sc.prepare().map(|_| sc))?))
}

fn robot_set(s: &str) -> anyhow::Result<Option<BTreeSet<usize>>> {
    let o: ExternalOverride = format!("command:{s}")
        .parse()
        .map_err(|_| anyhow::anyhow!("--robots {s:?}: expected all, an index, a list (0,2) or a range (1-3)"))?;
    Ok(match o.robots {
        RobotSet::All => None,
        RobotSet::List(v) => Some(v.into_iter().collect()),
    })
}

pub fn run(a: PlayArgs) -> anyhow::Result<()> {
    if !(a.tick_timeout.is_finite() && a.tick_timeout > 0.0 && a.tick_timeout < 86_400.0) {
        bail!("--tick-timeout {}: give seconds, more than 0 and less than a day", a.tick_timeout);
    }
    let mut external = Vec::new();
    for e in &a.external {
        if e.stream != RobotTopic::Command {
            bail!("--external takes command:ROBOTS (the replay plays the inputs; only a controller can be outside)");
        }
        match &e.robots {
            RobotSet::All => {
                bail!("--external command:all: name the robots (without agents there is nothing to regress)")
            }
            RobotSet::List(v) => external.extend(v.iter().copied()),
        }
    }
    let controlled = a.agents || !external.is_empty();
    if a.pause && controlled && !a.lockstep {
        bail!("--pause with --agents/--external in realtime: the controllers keep their own clock (use --lockstep to pause and step)");
    }
    let sc = bag_scenario(a.scenario.as_deref(), &[&a.run_dir])?;
    let src =
        Source::open_with(&a.run_dir, sc.as_ref()).map_err(|e| ExitWith::new(EXIT_UNUSABLE, format!("error: {e}")))?;
    let stop = super::stop_flag()?;
    let keys = match Keys::on_terminal(a.pause).filter(|_| a.lockstep || !controlled) {
        Some(k) => Some(k),
        None if a.pause => bail!("--pause needs a terminal (its keys resume and step the replay)"),
        None => None,
    };
    let name = a.run_dir.file_name().map_or("run".into(), |n| n.to_string_lossy().into_owned());
    let out = (a.lockstep || controlled)
        .then(|| a.out.clone().unwrap_or_else(|| super::timestamped_run_dir(&format!("{name}-play"))));
    let o = PlayOptions {
        domain: a.domain.clone(),
        rate: a.rate,
        lockstep: a.lockstep,
        kinds: a.topics.map(|t| t.into_iter().collect()),
        robots: a.robots.as_deref().map(robot_set).transpose()?.flatten(),
        start_s: a.start,
        end_s: a.end,
        looped: a.looped,
        agents: a.agents,
        external,
        bin_dir: swarm_launch::default_bin_dir(),
        out,
        tick_timeout: Duration::from_secs_f64(a.tick_timeout),
    };
    eprintln!("swarm play: {} ({}) into domain `{}`", src.path.display(), src.describe(), a.domain);
    let r = match play::play(&src, &o, stop, keys.as_ref()) {
        Err(play::PlayError::Stopped) => {
            return Err(ExitWith::new(EXIT_INTERRUPTED, "stopped by a signal before the replay started").into())
        }
        r => r?,
    };
    drop(keys);
    let speed = if r.wall_s > 0.0 { r.simulated_s / r.wall_s } else { 0.0 };
    println!(
        "played {} messages: {:.3} s of the recording in {:.3} s ({speed:.1}× real time)",
        r.published, r.simulated_s, r.wall_s
    );
    if o.lockstep {
        println!("  control ticks       {}", r.ticks);
    }
    if o.lockstep || controlled {
        println!("  commands received   {}", r.commands);
    }
    if let Some(p) = &r.recording {
        println!(
            "  replay recording    {}  (compare: swarm diff {} {})",
            p.display(),
            a.run_dir.display(),
            p.parent().unwrap_or(p).display()
        );
    }
    for e in &r.agent_ends {
        eprintln!("swarm play: {e}");
    }
    if stop.load(std::sync::atomic::Ordering::SeqCst) {
        // Ctrl-C / SIGINT / SIGTERM: what was played (and the replay's recording) is written
        let written =
            r.recording.as_ref().map_or(String::new(), |p| format!("; its recording so far: {}", p.display()));
        return Err(ExitWith::new(
            EXIT_INTERRUPTED,
            format!("stopped by a signal at t = {:.3} s of the recording{written}", r.last_s),
        )
        .into());
    }
    if !r.missing.is_empty() {
        bail!(
            "{} command(s) never came (first: robot {} at t = {:.3} s)",
            r.missing.len(),
            r.missing[0].0,
            r.missing[0].1 as f64 * 1e-9
        );
    }
    Ok(())
}
