//! Split runs across hosts over the Zenoh bridge: what differs on each host, on top of the one
//! lifecycle (`lifecycle.rs`).
//!
//! * World host (`swarm run --remote-agents ROBOTS`, [`super::Layout::WorldHost`]): those
//!   robots' commands become external streams (the same machinery as `--external`: no agent is
//!   started for them and the start waits for their publishers), and one more child,
//!   `swarm bridge --child world-host`, exports their odometry and neighbours and imports their
//!   commands. The bridge takes each command's publisher slot once the other host reports that
//!   robot's agent, so the usual wait for outside publishers is the wait for the remote agents;
//!   it passes the launcher's start time on to the other host, and hands the launcher the other
//!   host's news: an agent died, or the agents host left (the world is told those agents died
//!   at once: the fallback, and a lock-step world stops waiting for them).
//! * Agents host (`swarm agents --robots ROBOTS`, [`run_agents`], [`super::Layout::AgentsHost`]):
//!   those robots' agents and a `swarm bridge --child agents-host` that imports their inputs and
//!   exports their commands; the agents start at the world's start time (converted to this
//!   host's clock) and stop when the world host's run ends, when the bridge dies, or on Ctrl-C.
//!   An agent that dies is reported to the world host through the bridge. A `swarm agents`
//!   started while the world host's run is running (restarted) is refused by its bridge: a
//!   split run cannot be rejoined (docs/CONTRACT.md, "A host lost").

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::model::scenario::{Prepared, Scenario, Source};
use swarm_runtime::protocol::control::PeerNews;
use swarm_runtime::protocol::Control;

use super::child::{how, tell_world, Role};
use super::lifecycle::Layout;
use super::supervisor::Supervisor;
use super::{LaunchError, RunOptions};

/// One host's view of the other half of a split run: the robots whose agents run on the agents
/// host, and the bridge's Zenoh side.
#[derive(Debug, Clone)]
pub struct RemoteAgents {
    /// Robots whose agents run on the agents host.
    pub robots: Vec<usize>,
    /// Zenoh arguments handed to the bridge child (`--listen …`, `--connect …`).
    pub bridge_args: Vec<String>,
    /// How long the bridge waits for its peer (`--peer-timeout`): its `Ready` may take that
    /// much longer than the other children's.
    pub peer_timeout: Duration,
}

impl Default for RemoteAgents {
    /// No robots; the bridge's default peer timeout (30 s).
    fn default() -> Self {
        RemoteAgents { robots: Vec::new(), bridge_args: Vec::new(), peer_timeout: Duration::from_secs(30) }
    }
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

/// The bridge child's split-run arguments: the world host's exports the remote robots' inputs
/// and imports their commands, the agents host's the other way round.
pub(super) fn add_bridge_args(c: &mut Command, opts: &RunOptions, layout: Layout) {
    let Some(r) = layout.split() else { return };
    let inputs = format!("{};{}", service_list("odometry", &r.robots), service_list("neighbors", &r.robots));
    let commands = service_list("command", &r.robots);
    let (role, export, import) = match layout {
        Layout::AgentsHost(_) => ("agents-host", commands, inputs),
        _ => ("world-host", inputs, commands),
    };
    c.arg("--child").arg(role).arg("--export").arg(export).arg("--import").arg(import);
    c.arg("--report").arg(opts.out.join("bridge.json"));
    c.args(&r.bridge_args);
}

impl Supervisor<'_> {
    /// The bridge child ended during the run (killed, or it lost its peer: the other host is
    /// gone). World host: the remote robots' commands stop coming; the world is told their
    /// agents died, so it applies their fallback at once and a lock-step world stops waiting
    /// for them; the run goes on. Agents host: this host's part ends (its agents are stopped).
    pub(super) fn bridge_died(&mut self, idx: usize, st: std::process::ExitStatus) {
        let p = &self.procs[idx];
        let what = format!("{} {}", p.name, how(st));
        if let Layout::AgentsHost(_) = self.layout {
            eprintln!("swarm agents: the {what}; stopping the agents (the world host applies their fallback)");
            self.bridge_failure = Some(format!("the {what}"));
            return;
        }
        eprintln!("swarm: the {what} during the run; the remote robots are put on the fallback (see logs/bridge.log)");
        self.events.push(swarm_runtime::model::faults::FaultEvent {
            t_s: self.since_start(),
            robot: None,
            event: swarm_runtime::model::faults::FaultKind::ProcessFailed,
            detail: what.clone(),
        });
        self.remote_agents_gone(&format!("its host's bridge is gone ({what})"));
    }

    /// What the bridge hands on from the other host.
    pub(super) fn peer_news(&mut self, news: PeerNews) {
        match news {
            PeerNews::AgentDied { robot, how } => {
                let remote = self.layout.split().is_some_and(|r| r.robots.contains(&robot));
                if remote && self.remote_dead.insert(robot) {
                    eprintln!(
                        "swarm: robot_agent-{robot} {how} on the agents host; the world applies the fallback to robot {robot}"
                    );
                    self.faults.agent_deaths += 1;
                    let how = format!("{how} on the agents host");
                    tell_world(&mut self.procs, &Control::AgentDied { robot, how });
                }
            }
            PeerNews::AgentsLeft { how } => {
                eprintln!("swarm: the agents host left the run ({how}); the remote robots are put on the fallback");
                self.remote_agents_gone(&format!("its host left the run ({how})"));
            }
            PeerNews::Ended if matches!(self.layout, Layout::AgentsHost(_)) => {
                self.ended = Some("the world host's run ended".into());
            }
            PeerNews::Started { .. } | PeerNews::Ended => {}
        }
    }

    /// The world is told that every remote robot's agent not reported yet is gone (`how`).
    fn remote_agents_gone(&mut self, how: &str) {
        for &robot in self.layout.split().map_or(&[][..], |r| &r.robots[..]) {
            if self.remote_dead.insert(robot) {
                tell_world(&mut self.procs, &Control::AgentDied { robot, how: how.to_string() });
            }
        }
    }

    /// `swarm agents`: every phase, then what this host's part did.
    fn run_agents(mut self) -> Result<AgentsOutcome, LaunchError> {
        let (result, _, _) = self.run_phases()?;
        self.finish_record(&result);
        result?;
        let why = match (&self.ended, &self.bridge_failure) {
            (_, Some(failure)) => failure.clone(),
            (Some(why), None) => why.clone(),
            (None, None) => "stopped by a signal".into(),
        };
        let bridge_failed = self
            .bridge_failure
            .as_ref()
            .map(|why| format!("{why} during the run; logs/bridge.log ends with:\n{}", log_tail(&self.opts.out)));
        let ended = self
            .procs
            .iter()
            .filter(|p| p.role != Role::Bridge)
            .map(|p| format!("{} {}", p.name, p.status.map_or("ended".into(), how)))
            .collect();
        let report = self.opts.out.join("bridge.json");
        let bridge_report = report.is_file().then_some(report);
        Ok(AgentsOutcome { run_dir: self.opts.out.clone(), ended, why, bridge_report, bridge_failed })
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

/// `swarm agents`: runs `agents.robots`' agents and a bridge until the world host's run ends —
/// the same lifecycle as `swarm run` ([`Layout::AgentsHost`]).
pub fn run_agents(
    prep: &Prepared,
    opts: &RunOptions,
    agents: &RemoteAgents,
    stop: &AtomicBool,
) -> Result<AgentsOutcome, LaunchError> {
    Supervisor::preflight(prep, opts, Layout::AgentsHost(agents), stop)?.run_agents()
}

/// The end of the bridge's log, for messages.
fn log_tail(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("logs").join("bridge.log")).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(4)..].join("\n")
}
