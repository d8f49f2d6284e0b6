//! Supervising a started run (the watch phase): reaping children that end, telling the world
//! about dead and restarted agents (its own, and a split run's remote ones as the bridge hands
//! their news on), restarting agents.

use std::io::Write;
use std::process::ExitStatus;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use swarm_runtime::ipc;
use swarm_runtime::model::faults::{FaultEvent, FaultKind};
use swarm_runtime::protocol::Control;

use super::child::{describe, how, print_fault, send_start, spawn_child, tell_world, Event, LogFile, Role};
use super::lifecycle::{Layout, Phase};
use super::supervisor::Supervisor;
use super::LaunchError;

impl Supervisor<'_> {
    /// Watches until the world ends (an agents host: until the world host's run ends, its
    /// bridge dies or every agent ended), the world or the sensor fails, or we are told to stop.
    pub(super) fn supervise(&mut self) -> Result<(), LaunchError> {
        self.phase = Phase::Watch;
        // the other host's news that came before the watch
        for news in std::mem::take(&mut self.early_news) {
            self.peer_news(news);
        }
        loop {
            if self.stop.load(Ordering::SeqCst) {
                self.interrupted = true;
                return Ok(());
            }
            self.handle_event();
            if let Some(r) = &self.run_info {
                r.serve_late();
            }
            if self.reap()? || self.ended.is_some() {
                return Ok(());
            }
        }
    }

    /// Waits up to 20 ms for a child's event: a restarted agent that connected gets the
    /// original start time (its pacer skips the ticks it missed); fault events are printed;
    /// the bridge's news of the other host is acted on ([`Self::peer_news`]).
    fn handle_event(&mut self) {
        let (idx, generation) = match self.rx.recv_timeout(Duration::from_millis(20)) {
            Ok(Event::Ready(idx, generation)) => (idx, generation),
            Ok(Event::Fault(idx, line)) => return print_fault(&self.procs[idx].name, &line),
            Ok(Event::Peer(news)) => return self.peer_news(news),
            _ => return,
        };
        let p = &mut self.procs[idx];
        if p.generation == generation && p.pending_since.is_some() && p.status.is_none() {
            p.pending_since = None;
            // registered with the world before it starts: its commands are the robot's again;
            // and it takes its inputs from the run's registered publishers, as the first did
            let mut inputs = None;
            if let Role::Agent(i) = p.role {
                let pid = p.child.id();
                inputs = self.inputs.get(i).copied();
                tell_world(&mut self.procs, &Control::AgentRestarted { robot: i, pid });
            }
            if let Some(s) = self.procs[idx].stdin.as_mut() {
                let _ = send_start(s, inputs, self.t0);
            }
        }
    }

    /// Reaps the children that ended (a restarted agent that does not connect in time is
    /// killed first). `Ok(true)` when the world finished; an error when the world or the sensor
    /// failed.
    fn reap(&mut self) -> Result<bool, LaunchError> {
        let mut world_done = false;
        let mut changed = false;
        let mut result = Ok(());
        for idx in 0..self.procs.len() {
            let p = &mut self.procs[idx];
            if p.status.is_some() {
                continue;
            }
            if p.pending_since.is_some_and(|t| t.elapsed() > self.opts.ready_timeout) {
                // SAFETY: kill(2) on our own child.
                unsafe { libc::kill(p.child.id() as i32, libc::SIGKILL) };
            }
            let Ok(Some(st)) = p.child.try_wait() else { continue };
            p.status = Some(st);
            changed = true;
            let role = p.role;
            match role {
                Role::World if st.success() => world_done = true,
                Role::World | Role::Sensor => {
                    result = Err(self.process_failed(idx, st));
                    break;
                }
                Role::Agent(i) => self.agent_died(idx, i, st),
                Role::Recorder => self.recorder_died(idx, st),
                Role::Bridge => self.bridge_died(idx, st),
                // it leaves by itself with success only once the world has left (its end rule)
                Role::Ros2 if st.success() => {}
                Role::Ros2 => self.ros2_died(idx, st),
            }
        }
        if changed {
            self.record_children();
        }
        if let Layout::AgentsHost(_) = self.layout {
            // no world here: the bridge's death, or every agent gone, ends this host's part
            let agents_gone = self.procs.iter().all(|p| p.status.is_some() || p.role == Role::Bridge);
            if agents_gone && self.ended.is_none() && self.bridge_failure.is_none() {
                self.ended = Some("every agent ended".into());
            }
            world_done = self.bridge_failure.is_some() || self.ended.is_some();
        }
        result.map(|()| world_done)
    }

    /// The recorder (child `idx`) ended with `st` during the run: the run goes on unrecorded.
    /// Its dead node is removed at once (a lockstep world waiting for its progress sees no
    /// living publisher and goes on); the file is finished at the end.
    fn recorder_died(&mut self, idx: usize, st: ExitStatus) {
        let mut what = how(st);
        if super::results::disk_full(&self.opts.out) {
            what.push_str(&format!(" (the disk holding {} is full: no space left on device)", self.opts.out.display()));
        }
        let t_s = self.since_start();
        eprintln!("swarm: the recorder {what} {t_s:.1} s after the start; the run goes on unrecorded");
        let _ = ipc::cleanup_stale(&self.cfg);
        let detail = format!("{} {what}; the run went on unrecorded", self.procs[idx].name);
        self.events.push(FaultEvent { t_s, robot: None, event: FaultKind::ProcessFailed, detail });
        self.recorder_death = Some(format!("the recorder {what} {t_s:.1} s after the start"));
    }

    /// The ROS 2 bridge (child `idx`) ended with `st` during the run: the run goes on without
    /// it (nothing of the run depends on it).
    fn ros2_died(&mut self, idx: usize, st: ExitStatus) {
        let what = how(st);
        let t_s = self.since_start();
        eprintln!("swarm: the ROS 2 bridge {what} {t_s:.1} s after the start; the run goes on without it");
        let _ = ipc::cleanup_stale(&self.cfg);
        let detail = format!("{} {what}; the run went on without ROS 2", self.procs[idx].name);
        self.events.push(FaultEvent { t_s, robot: None, event: FaultKind::ProcessFailed, detail });
    }

    /// World or sensor `idx` ended with `st`: the launcher's event and the run's error.
    fn process_failed(&mut self, idx: usize, st: ExitStatus) -> LaunchError {
        let p = &self.procs[idx];
        let msg = describe(p, st);
        let event = FaultEvent {
            t_s: self.since_start(),
            robot: None,
            event: FaultKind::ProcessFailed,
            detail: format!("{} {}", p.name, how(st)),
        };
        self.events.push(event);
        LaunchError::ProcessFailed { description: msg }
    }

    /// Robot `i`'s agent (child `idx`) ended with `st`: the world applies the fallback; the
    /// agent is restarted while it has restarts left.
    fn agent_died(&mut self, idx: usize, i: usize, st: ExitStatus) {
        let what = how(st);
        self.faults.agent_deaths += 1;
        let died = Control::AgentDied { robot: i, how: what.clone() };
        if let Layout::AgentsHost(_) = self.layout {
            // the world is on the other host: the bridge tells it at once
            eprintln!(
                "swarm agents: robot_agent-{i} {what} during the run; the world host applies the fallback to robot {i}"
            );
            super::child::tell_bridge(&mut self.procs, &died);
            return;
        }
        eprintln!("swarm: robot_agent-{i} {what} during the run; the world applies the fallback to robot {i}");
        tell_world(&mut self.procs, &died);
        if self.procs[idx].restarts < self.opts.restarts {
            self.restart_agent(idx, i, &what);
        }
    }

    /// Spawns a new agent in place of child `idx`; it gets the `Start` frame once it is ready.
    fn restart_agent(&mut self, idx: usize, i: usize, what: &str) {
        // the dead agent's publisher must go before a new one can take its place
        let _ = ipc::cleanup_stale(&self.cfg);
        let p = &mut self.procs[idx];
        if let Ok(mut f) = std::fs::OpenOptions::new().append(true).open(&p.log) {
            let _ = writeln!(f, "--- swarm: robot_agent-{i} {what}; restarting it ---");
        }
        let generation = p.generation + 1;
        let cmd = p.role.command(self.opts, &super::child::agent_binary(self.opts, self.sc), &self.scenario_path);
        match spawn_child(cmd, &p.name, &p.log, LogFile::Continued, idx, generation, &self.tx) {
            Ok((child, stdin)) => {
                p.child = child;
                p.stdin = stdin;
                p.status = None;
                p.generation = generation;
                p.restarts += 1;
                p.pending_since = Some(Instant::now());
                self.faults.agent_restarts += 1;
                eprintln!("swarm: restarted robot_agent-{i} ({} of {})", p.restarts, self.opts.restarts);
            }
            Err(e) => {
                let e = e.to_string();
                let event =
                    FaultEvent { t_s: self.since_start(), robot: Some(i), event: FaultKind::RestartFailed, detail: e };
                self.events.push(event);
            }
        }
    }
}
