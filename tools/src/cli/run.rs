//! `swarm run`: the swarm as separate processes over iceoryx2.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::Args;

use super::{print_faults, print_summary, timestamped_run_dir, ScenarioArgs};
use swarm_launch::RunOptions;
use swarm_runtime::model::Stepping;

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub sc: ScenarioArgs,
    /// realtime: wall clock, commands apply when they arrive; lockstep: the world waits
    /// for every agent each control tick (deterministic, bit-identical to `swarm sim`).
    #[arg(long, value_enum, default_value_t = Stepping::Realtime)]
    pub mode: Stepping,
    /// iceoryx2 domain of the run (outside programs join it by this name).
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN")]
    pub domain: String,
    /// Run directory (default: runs/<scenario>-<controller>-<mode>-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Seconds the start waits for the outside publisher of each external stream.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub external_timeout: f64,
    /// Do not record the run's topics to <run directory>/record.mcap.
    #[arg(long)]
    pub no_record: bool,
    /// Restart a robot's agent when its process dies (the new one resumes control on the
    /// newest inputs); without it the robot stays on the world's fallback.
    #[arg(long)]
    pub restart: bool,
    /// Exit 0 even when the recording lost samples or is incomplete because the recorder died
    /// (by default either is printed and the exit code is 4).
    #[arg(long)]
    pub allow_loss: bool,
    /// With --restart: restarts per robot at most.
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub max_restarts: u32,
    /// Run every robot's agent from this binary: one built around a controller of your own
    /// (template: examples/my_controller/; sets the scenario's `[agent] bin`).
    #[arg(long, value_name = "PATH")]
    pub agent_bin: Option<PathBuf>,
    /// Also write the --expect gate's result as JUnit XML to FILE (one test case per
    /// expectation), for CI.
    #[arg(long, value_name = "FILE", requires = "expect")]
    pub junit: Option<PathBuf>,
    #[command(flatten)]
    pub realtime: RealTimeArgs,
    #[command(flatten)]
    pub remote: super::bridge::RemoteArgs,
    #[command(flatten)]
    pub live: super::live::LiveArgs,
    #[command(flatten)]
    pub ros2: super::ros2::Ros2RunArgs,
}

pub fn run(a: RunArgs) -> anyhow::Result<()> {
    if let Err(m) = swarm_runtime::model::scenario::check_wait_s(a.external_timeout) {
        bail!("--external-timeout {m}");
    }
    let stop = super::stop_flag()?;
    let mut sc = a.sc.load()?;
    set_agent_bin(&mut sc, a.agent_bin.as_deref())?;
    a.ros2.apply(&mut sc)?;
    let remote = a.remote.remote_agents(&sc)?;
    if let Some(r) = &remote {
        a.ros2.check_split(&r.robots, sc.robots)?;
        r.apply(&mut sc);
        a.remote.zenoh.apply_link(&mut sc)?;
    }
    let prep = sc.prepare()?;
    let mode = a.mode;
    let out = a.out.unwrap_or_else(|| {
        timestamped_run_dir(&format!("{}-{}-{}", sc.name, sc.controller.kind.as_str(), mode.as_str()))
    });
    let opts = RunOptions {
        mode,
        domain: a.domain,
        out,
        external_timeout: Duration::from_secs_f64(a.external_timeout),
        record: !a.no_record,
        restarts: if a.restart { a.max_restarts } else { 0 },
        realtime: a.realtime.settings()?,
        ros2: a.ros2.child(sc.timing.physics_dt_s)?,
        ..Default::default()
    };
    if !a.json {
        eprintln!(
            "swarm: running {} ({} robots, {} controller) in {} mode, domain `{}`, run directory {}",
            sc.name,
            sc.robots,
            sc.controller.kind.as_str(),
            mode.as_str(),
            opts.domain,
            opts.out.display()
        );
    }
    let session = a.live.start(&prep, &opts, a.json)?;
    let outcome = match &remote {
        Some(r) => swarm_launch::run_split(&prep, &opts, r, stop),
        None => swarm_launch::run(&prep, &opts, stop),
    };
    let last = session.finish();
    let outcome = outcome?;
    let checked = a.live.check(&outcome)?;
    if let Some(file) = &a.junit {
        let xml = swarm_launch::verdict::junit_xml(&sc.name, &checked);
        std::fs::write(file, xml).with_context(|| format!("--junit: cannot write {}", file.display()))?;
    }
    super::exit::quiet_on_closed_stdout(); // every child is reaped
    if a.json {
        println!("{}", serde_json::to_string(&outcome.summary).expect("summary serialises"));
    } else {
        print_summary(&outcome.summary);
        print_faults(&outcome.faults, &outcome.events, ", see events.json");
        println!("  run directory       {}", outcome.run_dir.display());
        let rec = outcome.run_dir.join(swarm_record::RECORD_FILE);
        if let Ok(m) = std::fs::metadata(&rec) {
            println!("  recording           {} ({:.1} MB)", rec.display(), m.len() as f64 * 1e-6);
        }
        if let Some(why) = &outcome.recording_incomplete {
            println!("  recording           INCOMPLETE: {why}");
        }
        if outcome.interrupted {
            println!("  (stopped early by a signal)");
        }
        for line in &outcome.input_report {
            println!("  inputs              {line}");
        }
        super::live::print_verdict(&prep, &outcome, last.as_ref(), &checked);
    }
    if outcome.interrupted {
        return Err(super::exit::ExitWith::new(super::exit::EXIT_INTERRUPTED, "").into());
    }
    super::live::expectations_hold(&checked)?;
    recording_loss(&outcome, a.allow_loss)
}

/// `--agent-bin PATH`: the scenario's `[agent] bin`, made absolute (the children start elsewhere).
pub fn set_agent_bin(
    sc: &mut swarm_runtime::model::scenario::Scenario,
    bin: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let Some(bin) = bin else { return Ok(()) };
    let abs = std::path::absolute(bin).with_context(|| format!("--agent-bin {}", bin.display()))?;
    let Some(path) = abs.to_str() else { bail!("--agent-bin {}: the path must be UTF-8", bin.display()) };
    sc.agent.bin = Some(path.to_string());
    Ok(())
}

/// A recording that lost samples, or is incomplete (the recorder died): said on stderr, and
/// exit code 4 unless `allowed`.
fn recording_loss(outcome: &swarm_launch::RunOutcome, allowed: bool) -> anyhow::Result<()> {
    let msg = if let Some(why) = &outcome.recording_incomplete {
        format!("the recording is incomplete ({})", why.lines().next().unwrap_or(why))
    } else {
        let loss = swarm_record::loss_in(&outcome.run_dir).filter(|(lost, _)| *lost > 0);
        let Some((lost, got)) = loss else { return Ok(()) };
        let pct = 100.0 * lost as f64 / (lost + got) as f64;
        format!("the recording lost {lost} of {} samples ({pct:.1} %)", lost + got)
    };
    if allowed {
        eprintln!("swarm: warning: {msg} (--allow-loss)");
        return Ok(());
    }
    Err(super::exit::ExitWith::new(super::exit::EXIT_LOSS, format!("error: {msg}; pass --allow-loss to accept it"))
        .into())
}

/// Real-time settings of `swarm run` and `swarm bench` (docs/PERFORMANCE.md, "Real-time
/// settings").
#[derive(Args, Clone, Default)]
pub struct RealTimeArgs {
    /// Run the world and the relative sensor under SCHED_FIFO at priority N (1..=99) with every
    /// page locked (mlockall). Needs root, CAP_SYS_NICE + CAP_IPC_LOCK, or rtprio/memlock limits.
    #[arg(long, value_name = "N", value_parser = swarm_runtime::protocol::realtime::parse_priority)]
    pub rt_priority: Option<u8>,
    /// Pin to CPUs (e.g. 0, 0,1, 2-5): the world on the first, the relative sensor on the second
    /// (the first if one is given), the agents on the rest if three or more are given.
    #[arg(long, value_name = "LIST")]
    pub cpus: Option<swarm_runtime::protocol::realtime::CpuList>,
}

impl RealTimeArgs {
    /// The launcher's settings, the CPUs checked against those this process may use.
    pub fn settings(&self) -> anyhow::Result<swarm_launch::RealTime> {
        let rt = swarm_launch::RealTime { priority: self.rt_priority, cpus: self.cpus.clone() };
        rt.check()?;
        Ok(rt)
    }
}
