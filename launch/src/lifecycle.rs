//! One launcher lifecycle for every kind of launch: `swarm run` (the whole run on this host),
//! `swarm run --remote-agents` (the world host of a split run) and `swarm agents` (its agents
//! host). [`Layout`] says which part of a run this launcher runs; the [`Phase`]s are the same
//! for each and are gone through in order by [`Supervisor::run_phases`]:
//!
//! | phase | what | differs by layout |
//! |---|---|---|
//! | lock | the domain's `flock` | — |
//! | clean-up | stale nodes, leftover files, binaries | — |
//! | spawn | the children ([`Layout::roles`]) | which children |
//! | ready | every child's `Ready` frame | the bridge gets the peer timeout more |
//! | start | the common start time, registrations, `Start` frames | where `t0` comes from ([`Layout`]) |
//! | watch | reaping, restarts, the bridge's news | what ends the run |
//! | stop | `Stop` frames, SIGTERM, SIGKILL after the grace | — |
//! | results | `run.json`, merged statistics, summary | the agents host has no summary |
//!
//! Every child, the bridge of a split run included, is spawned the same way (own process
//! group, `PR_SET_PDEATHSIG`: it dies with the launcher) and talks the typed control frames
//! (`swarm_runtime::protocol::control`).

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use swarm_runtime::ipc;
use swarm_runtime::protocol::control::PeerNews;

use super::child::{Event, Role};
use super::remote::RemoteAgents;
use super::supervisor::Supervisor;
use super::LaunchError;

/// Which part of a run this launcher runs.
#[derive(Debug, Clone, Copy)]
pub(super) enum Layout<'a> {
    /// `swarm run`: world, sensor, every agent (and the recorder) on this host.
    Whole,
    /// `swarm run --remote-agents`: the world host; these robots' agents run on the other host,
    /// a bridge child carries their streams.
    WorldHost(&'a RemoteAgents),
    /// `swarm agents`: these robots' agents and a bridge child; the start time and the end
    /// come from the world host through the bridge.
    AgentsHost(&'a RemoteAgents),
}

/// The phases of a launch, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Lock,
    CleanUp,
    Spawn,
    Ready,
    Start,
    Watch,
    Stop,
    Results,
}

impl Phase {
    /// "before the start", … (for messages about a phase cut short).
    pub fn during(self) -> &'static str {
        match self {
            Phase::Lock | Phase::CleanUp | Phase::Spawn | Phase::Ready => "before the start",
            Phase::Start => "while waiting for the start",
            Phase::Watch => "during the run",
            Phase::Stop | Phase::Results => "after the run",
        }
    }
}

impl<'a> Layout<'a> {
    /// The split run's other half, if any.
    pub(super) fn split(self) -> Option<&'a RemoteAgents> {
        match self {
            Layout::Whole => None,
            Layout::WorldHost(r) | Layout::AgentsHost(r) => Some(r),
        }
    }

    /// The children this launcher runs, in spawn order (`record`: the recorder too; `ros2`:
    /// the ROS 2 bridge too, not on an agents host).
    pub(super) fn roles(self, sc: &swarm_runtime::model::scenario::Scenario, record: bool, ros2: bool) -> Vec<Role> {
        let mut roles = match self {
            Layout::AgentsHost(r) => r.robots.iter().map(|&i| Role::Agent(i)).collect(),
            _ => {
                let mut v = vec![Role::World, Role::Sensor];
                v.extend((0..sc.robots).filter(|&i| !sc.is_external(ipc::RobotTopic::Command, i)).map(Role::Agent));
                v
            }
        };
        roles.extend(self.split().map(|_| Role::Bridge));
        if record && !matches!(self, Layout::AgentsHost(_)) {
            roles.push(Role::Recorder);
        }
        if ros2 && !matches!(self, Layout::AgentsHost(_)) {
            roles.push(Role::Ros2);
        }
        roles
    }

    /// How much longer than the others a child may take to be ready: the bridge announces it
    /// once its peer answered (within the peer timeout).
    pub(super) fn extra_ready_time(self, role: Role) -> Duration {
        match (role, self.split()) {
            (Role::Bridge, Some(r)) => r.peer_timeout,
            _ => Duration::ZERO,
        }
    }
}

impl Supervisor<'_> {
    /// Every phase after preflight (lock, clean-up) up to the results, in order; whatever fails
    /// after the run directory exists still stops and reaps every child and cleans the domain.
    /// Returns the run's result and the stop's and the run's wall time (s).
    pub(super) fn run_phases(&mut self) -> Result<(Result<(), LaunchError>, f64, f64), LaunchError> {
        self.prepare_run_dir()?;
        self.phase = Phase::Spawn;
        let result = self
            .spawn_all()
            .and_then(|()| self.wait_ready())
            // outside publishers of external streams must be there before the start
            .and_then(|()| {
                super::external::wait_for_publishers(&self.opts.domain, self.sc, self.opts.external_timeout, self.stop)
            })
            // every port exists now: the loops' processes connect theirs before the start
            .and_then(|()| self.connect_all())
            .and_then(|()| self.start_time());
        self.started = Instant::now();
        let result = result
            .and_then(|t0| {
                self.t0 = t0;
                self.publish_run_info()
            })
            .and_then(|()| self.start())
            .and_then(|()| self.supervise());
        self.phase = Phase::Stop;
        let stop_s = self.stop_children();
        self.run_info = None;
        let wall = self.started.elapsed().as_secs_f64();
        self.cleanup_domain();
        self.phase = Phase::Results;
        Ok((result, stop_s, wall))
    }

    /// The common start time (CLOCK_MONOTONIC ns of this host), chosen once every child is
    /// connected: a little ahead of now ([`super::supervisor::start_margin`]), so that every
    /// child is waiting on it — or, on an agents host, the world host's, as its bridge hands it
    /// on (converted to this host's clock).
    fn start_time(&mut self) -> Result<u64, LaunchError> {
        self.phase = Phase::Start;
        if !matches!(self.layout, Layout::AgentsHost(_)) {
            let margin = super::supervisor::start_margin(self.procs.len());
            return Ok(ipc::monotonic_ns() + margin.as_nanos() as u64);
        }
        eprintln!("swarm agents: agents ready; waiting for the world host's start");
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return Err(LaunchError::Interrupted { during: "while waiting for the world host's start" });
            }
            // news that came with the `Ready`s first, in order (what follows the start stays
            // for the watch)
            let event = if self.early_news.is_empty() {
                self.rx.recv_timeout(Duration::from_millis(50))
            } else {
                Ok(Event::Peer(self.early_news.remove(0)))
            };
            match event {
                Ok(Event::Peer(PeerNews::Started { t0_ns })) => return Ok(t0_ns),
                Ok(Event::Peer(PeerNews::Ended)) => {
                    let why = "the world host's run ended before it started".to_string();
                    return Err(LaunchError::FailedToStart { name: super::remote::BRIDGE.into(), why: Some(why) });
                }
                Ok(Event::Fault(i, line)) => super::child::print_fault(&self.procs[i].name, &line),
                Ok(Event::Eof(i)) => {
                    let p = &mut self.procs[i];
                    let st = p.child.wait().ok();
                    p.status = st;
                    let why = st.map(|st| super::child::describe(p, st));
                    return Err(LaunchError::DiedBeforeStart {
                        name: p.name.clone(),
                        why: why.unwrap_or_else(|| "it ended".into()),
                    });
                }
                Ok(_) | Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return Err(LaunchError::LostOutput),
            }
        }
    }
}
