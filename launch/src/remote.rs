//! Split runs across hosts over the Zenoh bridge.
//!
//! * World host (`swarm run --remote-agents ROBOTS`): those robots' commands become external
//!   streams (the same machinery as `--external`: no agent is started for them and the start
//!   waits for their publishers), and one more child, `swarm bridge --child`, exports their
//!   odometry and neighbours and imports their commands. The bridge takes each command's
//!   publisher slot once the other host reports that robot's agent, so the usual wait for
//!   outside publishers is the wait for the remote agents; it passes the launcher's start time
//!   on to the other host.
//! * Agents host (`swarm agents --robots ROBOTS`, [`run_agents`]): those robots' agents and a
//!   `swarm bridge --follow-run` that imports their inputs and exports their commands; the
//!   agents start at the world's start time (converted to this host's clock) and stop when the
//!   world host's run ends, when the bridge dies, or on Ctrl-C.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use swarm_runtime::ipc::{self, RobotTopic};
use swarm_runtime::scenario::{Prepared, Scenario, Source};

use super::child::{how, send_start, spawn_child, Event, Proc, Role};
use super::{LaunchError, RunOptions};

/// How long `swarm agents` waits at the end for outside programs of its domain to leave before
/// it leaves their files to them.
const AGENTS_LEAVE: Duration = Duration::from_secs(3);

/// The remote part of a split run, world host side.
#[derive(Debug, Clone, Default)]
pub struct RemoteAgents {
    /// Robots whose agents run on the other host.
    pub robots: Vec<usize>,
    /// Zenoh arguments handed to the bridge child (`--listen …`, `--connect …`).
    pub bridge_args: Vec<String>,
}

impl RemoteAgents {
    /// Marks the remote robots' commands external in `sc`.
    pub fn apply(&self, sc: &mut Scenario) {
        for &i in &self.robots {
            sc.set_source(RobotTopic::Command, i, Source::External);
        }
    }
}

/// `STREAM:0,1,…` for `robots`.
fn service_list(stream: &str, robots: &[usize]) -> String {
    let list: Vec<String> = robots.iter().map(|r| r.to_string()).collect();
    format!("{stream}:{}", list.join(","))
}

/// The world host's bridge child's arguments: `swarm bridge --child` exporting the remote
/// robots' inputs and importing their commands.
pub(super) fn add_bridge_args(c: &mut Command, opts: &RunOptions, r: &RemoteAgents) {
    c.arg("--child");
    c.arg("--export").arg(format!("{};{}", service_list("odometry", &r.robots), service_list("neighbors", &r.robots)));
    c.arg("--import").arg(service_list("command", &r.robots));
    c.arg("--report").arg(opts.out.join("bridge.json"));
    c.args(&r.bridge_args);
}

impl super::supervisor::Supervisor<'_> {
    /// The bridge child ended during the run (killed, or it lost its peer: the other host is
    /// gone): the remote robots' commands stop coming. The world is told their agents died, so
    /// it applies their fallback at once and a lock-step world stops waiting for them; the run
    /// goes on.
    pub(super) fn bridge_died(&mut self, idx: usize, st: std::process::ExitStatus) {
        let p = &self.procs[idx];
        let what = format!("{} {}", p.name, how(st));
        eprintln!("swarm: the {what} during the run; the remote robots are put on the fallback (see logs/bridge.log)");
        self.events.push(swarm_runtime::faults::FaultEvent {
            t_s: self.since_start(),
            robot: None,
            event: swarm_runtime::faults::FaultKind::ProcessFailed,
            detail: what.clone(),
        });
        for &robot in self.remote.map_or(&[][..], |r| &r.robots[..]) {
            let how = format!("its host's bridge is gone ({what})");
            super::child::tell_world(&mut self.procs, &swarm_runtime::launch::Control::AgentDied { robot, how });
        }
    }
}

/// Name of the bridge child.
pub const BRIDGE: &str = "bridge";

/// What `swarm agents` saw.
#[derive(Debug, Clone)]
pub struct AgentsOutcome {
    pub run_dir: PathBuf,
    /// How each agent ended (`robot_agent-3 exited with status 0`).
    pub ended: Vec<String>,
    /// Why the agents were stopped.
    pub why: String,
    /// The bridge's report, if it wrote one.
    pub bridge_report: Option<PathBuf>,
    /// The bridge ended during the run (killed, or it lost the world host): the agents were
    /// stopped; `swarm agents` fails with this.
    pub bridge_failed: Option<String>,
}

/// `swarm agents`: runs `robots`' agents and a bridge (`bridge_args`: its Zenoh arguments) until
/// the world host's run ends.
pub fn run_agents(
    prep: &Prepared,
    opts: &RunOptions,
    robots: &[usize],
    bridge_args: &[String],
    stop: &AtomicBool,
) -> Result<AgentsOutcome, LaunchError> {
    let cfg = ipc::domain_config(&opts.domain)?;
    // one run per domain on this host, as for `swarm run` (a dead holder's lock is taken over)
    let (_lock, _dead) = super::domain_lock::DomainLock::take(&opts.domain, &opts.out)?;
    ipc::cleanup_stale(&cfg)?;
    // only a run's own processes make the domain taken: a monitor (`swarm hz`, `swarm echo`)
    // started before may stay beside the agents
    if let Some(why) = super::external::domain_taken(&cfg)? {
        return Err(LaunchError::DomainInUse { domain: opts.domain.clone(), why });
    }
    let scenario_path = prepare_dir(&opts.out, &prep.scenario)?;
    let (mut bridge, lines) = spawn_bridge(opts, (robots, &scenario_path), bridge_args)?;
    let (tx, rx) = mpsc::channel();
    let mut procs = Vec::new();
    let why = spawn_agents(opts, robots, &scenario_path, &tx, &mut procs)
        .and_then(|()| wait_agents_ready(&mut procs, &rx, opts.ready_timeout, stop))
        .and_then(|()| wait_start(&mut bridge, &lines, &opts.out, stop))
        .and_then(|t0| {
            // outside programs of this host learn the start as on the world host (its clock)
            let lockstep = opts.mode == super::Mode::Lockstep;
            Ok((t0, super::supervisor::RunInfoPort::publish(&cfg, &prep.scenario, t0, lockstep)?))
        })
        .map(|(t0, run_info)| {
            // the agents take their inputs from this host's bridge only
            let bridge_pid = Some(bridge.id());
            let inputs = swarm_runtime::launch::InputPids { odometry: bridge_pid, neighbors: bridge_pid };
            for p in &mut procs {
                if let Some(s) = p.stdin.as_mut() {
                    let _ = send_start(s, Some(inputs), t0);
                }
            }
            eprintln!("swarm agents: started {} agent(s) at the world's start time", procs.len());
            watch(&mut procs, &mut bridge, &lines, &run_info, stop)
        });
    super::stop::stop_all(&mut procs, opts.stop_grace);
    stop_bridge(&mut bridge, opts.stop_grace);
    if let Err(e) = super::external::remove_domain_files_when_empty(&opts.domain, AGENTS_LEAVE) {
        eprintln!("swarm agents: warning: could not remove every file of domain `{}`: {e}", opts.domain);
    }
    let (why, bridge_failed) = match why? {
        Watched::Ended(why) => (why, None),
        Watched::BridgeDied(why) => {
            let tail = log_tail(&opts.out);
            (why.clone(), Some(format!("{why} during the run; logs/bridge.log ends with:\n{tail}")))
        }
    };
    let ended = procs.iter().map(|p| format!("{} {}", p.name, p.status.map_or("ended".into(), how))).collect();
    let report = opts.out.join("bridge.json");
    let bridge_report = report.is_file().then_some(report);
    Ok(AgentsOutcome { run_dir: opts.out.clone(), ended, why, bridge_report, bridge_failed })
}

/// Spawns the agents into `procs`; stops at the first that fails.
fn spawn_agents(
    opts: &RunOptions,
    robots: &[usize],
    scenario_path: &Path,
    tx: &mpsc::Sender<Event>,
    procs: &mut Vec<Proc>,
) -> Result<(), LaunchError> {
    for (idx, &i) in robots.iter().enumerate() {
        let role = Role::Agent(i);
        let log = opts.out.join("logs").join(format!("{}.log", role.name()));
        let (child, stdin) = spawn_child(role.command(opts, scenario_path), &role.name(), &log, false, idx, 0, tx)?;
        let (generation, restarts, status, pending_since) = (0, 0, None, None);
        procs.push(Proc { name: role.name(), role, child, stdin, status, log, generation, restarts, pending_since });
    }
    Ok(())
}

fn prepare_dir(dir: &Path, sc: &Scenario) -> Result<PathBuf, LaunchError> {
    use swarm_runtime::node::FileError;
    std::fs::create_dir_all(dir.join("logs"))
        .map_err(|error| LaunchError::RunDir { path: dir.to_path_buf(), error })?;
    std::fs::create_dir_all(dir.join("stats")).map_err(FileError::to("cannot create", &dir.join("stats")))?;
    let path = dir.join("scenario.toml");
    std::fs::write(&path, sc.to_toml()).map_err(FileError::to("cannot write", &path))?;
    let _ = std::fs::remove_file(dir.join("bridge.json"));
    Ok(path)
}

/// The agents host's bridge, its stdout lines on a channel, its stderr in `logs/bridge.log`.
fn spawn_bridge(
    opts: &RunOptions,
    (robots, scenario_path): (&[usize], &Path),
    args: &[String],
) -> Result<(Child, mpsc::Receiver<String>), LaunchError> {
    let log_path = opts.out.join("logs").join("bridge.log");
    let log =
        std::fs::File::create(&log_path).map_err(|error| LaunchError::RunDir { path: log_path.clone(), error })?;
    let mut c = Command::new(opts.bin_dir.join("swarm"));
    c.arg("bridge").arg("--follow-run").arg("--domain").arg(&opts.domain);
    // the run's [link] table, and whether the receivers model its loss (lock-step)
    c.arg("--scenario").arg(scenario_path).arg("--mode").arg(opts.mode.as_str());
    c.arg("--import").arg(format!("{};{}", service_list("odometry", robots), service_list("neighbors", robots)));
    c.arg("--export").arg(service_list("command", robots));
    c.arg("--report").arg(opts.out.join("bridge.json"));
    c.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(log);
    let mut child = c.spawn().map_err(|e| LaunchError::FailedToStart {
        name: BRIDGE.into(),
        why: Some(format!("cannot start swarm bridge: {e}")),
    })?;
    let out = child.stdout.take().expect("piped stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    Ok((child, rx))
}

fn wait_agents_ready(
    procs: &mut [Proc],
    rx: &mpsc::Receiver<Event>,
    timeout: Duration,
    stop: &AtomicBool,
) -> Result<(), LaunchError> {
    let mut ready = vec![false; procs.len()];
    let deadline = Instant::now() + timeout;
    while !ready.iter().all(|r| *r) {
        if stop.load(Ordering::SeqCst) {
            return Err(LaunchError::Interrupted { during: "before the start" });
        }
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(Event::Ready(i, _)) => ready[i] = true,
            Ok(Event::Eof(i)) if !ready[i] => {
                let p = &mut procs[i];
                p.status = p.child.wait().ok();
                let why = p.status.map(|st| super::child::describe(p, st));
                return Err(LaunchError::FailedToStart { name: p.name.clone(), why });
            }
            Ok(Event::Eof(..)) => {}
            Ok(Event::Fault(i, line)) => super::child::print_fault(&procs[i].name, &line),
            Err(_) if Instant::now() > deadline => {
                let missing = procs.iter().zip(&ready).filter(|(_, r)| !**r).map(|(p, _)| p.name.clone()).collect();
                return Err(LaunchError::ReadyTimeout { timeout, missing });
            }
            Err(_) => {}
        }
    }
    Ok(())
}

/// The end of a log, for messages.
fn log_tail(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("logs").join("bridge.log")).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(4)..].join("\n")
}

/// Waits for the bridge's `start <t0>` line.
fn wait_start(
    bridge: &mut Child,
    lines: &mpsc::Receiver<String>,
    dir: &Path,
    stop: &AtomicBool,
) -> Result<u64, LaunchError> {
    eprintln!("swarm agents: agents ready; waiting for the world host's start");
    loop {
        if stop.load(Ordering::SeqCst) {
            return Err(LaunchError::Interrupted { during: "while waiting for the world host's start" });
        }
        match lines.recv_timeout(Duration::from_millis(50)) {
            Ok(l) => {
                if let Some(t0) = l.strip_prefix("start ").and_then(|t| t.trim().parse().ok()) {
                    return Ok(t0);
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let st = bridge.wait().ok();
                let why = format!(
                    "the bridge {} before the run started; logs/bridge.log ends with:\n{}",
                    st.map_or("ended".into(), how),
                    log_tail(dir)
                );
                return Err(LaunchError::FailedToStart { name: BRIDGE.into(), why: Some(why) });
            }
        }
    }
}

/// How the agents host's run ended.
enum Watched {
    /// The world host's run ended, every agent ended, or Ctrl-C.
    Ended(String),
    /// The bridge ended during the run (killed, or it lost the world host).
    BridgeDied(String),
}

/// Until the world host's run ends (the bridge says `stop`), the bridge dies, every agent
/// ended, or Ctrl-C.
fn watch(
    procs: &mut [Proc],
    bridge: &mut Child,
    lines: &mpsc::Receiver<String>,
    run_info: &super::supervisor::RunInfoPort,
    stop: &AtomicBool,
) -> Watched {
    loop {
        run_info.serve_late();
        if stop.load(Ordering::SeqCst) {
            return Watched::Ended("stopped by a signal".into());
        }
        match lines.recv_timeout(Duration::from_millis(20)) {
            Ok(l) if l.trim() == "stop" => return Watched::Ended("the world host's run ended".into()),
            Ok(_) | Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let st = bridge.wait().ok();
                let why = format!("the bridge {}", st.map_or("ended".into(), how));
                eprintln!("swarm agents: {why}; stopping the agents (the world host applies their fallback)");
                return Watched::BridgeDied(why);
            }
        }
        for p in procs.iter_mut().filter(|p| p.status.is_none()) {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
                eprintln!("swarm agents: {} {} during the run", p.name, how(st));
            }
        }
        if procs.iter().all(|p| p.status.is_some()) {
            return Watched::Ended("every agent ended".into());
        }
    }
}

fn stop_bridge(bridge: &mut Child, grace: Duration) {
    if let Ok(Some(_)) = bridge.try_wait() {
        return;
    }
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(bridge.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = bridge.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = bridge.kill();
    let _ = bridge.wait();
}
