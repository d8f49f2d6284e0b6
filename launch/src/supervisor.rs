//! The supervisor of one launch and its phases up to the start: preflight (lock, clean-up,
//! binaries), run directory, spawn, ready, start. The order of the phases and what differs by
//! [`Layout`] are in `lifecycle.rs`; the later phases in `supervise.rs` (watching, restarts)
//! and `results.rs` (stop, cleanup, results).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use swarm_runtime::ipc;
use swarm_runtime::model::faults::{FaultCounters, FaultEvent};
use swarm_runtime::model::scenario::{Prepared, Scenario};
use swarm_runtime::model::Stepping;
use swarm_runtime::protocol::{self, Control, InputPids};
use swarm_runtime::wire::msg::{Header, RunInfo, RUN_MODE_LOCKSTEP, RUN_MODE_REALTIME};

use super::child::{
    agent_binary, children_record, describe, send_start, spawn_child, tell_world, Event, LogFile, Proc, Role,
};
use super::domain_lock::{self, DomainLock};
use super::lifecycle::{Layout, Phase};
use super::{external, LaunchError, RunOptions, RunOutcome, RunRecord};
use swarm_runtime::report::FileError;

/// One launch in progress: the options, the children, what `run.json` says, and the faults the
/// launcher itself saw.
pub(super) struct Supervisor<'a> {
    pub(super) sc: &'a Scenario,
    pub(super) opts: &'a RunOptions,
    /// The launcher's stop flag (Ctrl-C).
    pub(super) stop: &'a AtomicBool,
    pub(super) cfg: Config,
    /// `<run dir>/scenario.toml`, the scenario every child reads.
    pub(super) scenario_path: PathBuf,
    pub(super) record: RunRecord,
    pub(super) procs: Vec<Proc>,
    pub(super) tx: mpsc::Sender<Event>,
    pub(super) rx: mpsc::Receiver<Event>,
    /// Fault events and counters of the launcher (agent deaths, restarts, failed processes).
    pub(super) events: Vec<FaultEvent>,
    pub(super) faults: FaultCounters,
    /// When the children were started (wall time and event times count from here).
    pub(super) started: Instant,
    /// The common start time (CLOCK_MONOTONIC ns).
    pub(super) t0: u64,
    /// Stopped early by the stop flag.
    pub(super) interrupted: bool,
    /// Which part of a run this launcher runs.
    pub(super) layout: Layout<'a>,
    /// The phase the launch is in.
    pub(super) phase: Phase,
    /// Remote robots (world host) whose agents were reported gone to the world.
    pub(super) remote_dead: std::collections::BTreeSet<usize>,
    /// Agents host: why the watch ended (the world host's run ended, …).
    pub(super) ended: Option<String>,
    /// Agents host: how its bridge ended during the run, if it did.
    pub(super) bridge_failure: Option<String>,
    /// The bridge's news that came before the start phase (handled there, in order).
    pub(super) early_news: Vec<swarm_runtime::protocol::control::PeerNews>,
    /// How the recorder died during the run, if it did.
    pub(super) recorder_death: Option<String>,
    /// `swarm/run/info` from the start until the children are stopped.
    pub(super) run_info: Option<RunInfoPort>,
    /// Per robot, whose samples its agent takes (sent to it before its start, a restart's too).
    pub(super) inputs: Vec<InputPids>,
    /// The domain's lock, held to the end of the run (dropped last).
    _lock: DomainLock,
}

/// The launcher's publisher of `swarm/run/info` and its node (dropped after the publisher).
pub(super) struct RunInfoPort {
    pub(super) publisher: ipc::TopicPublisher<RunInfo>,
    _node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
}

impl RunInfoPort {
    /// Publishes `swarm/run/info` of a run of `sc` starting at `t0` (CLOCK_MONOTONIC ns of this
    /// host) in the domain of `cfg`, from a launcher node; served to late subscribers by
    /// [`Self::serve_late`] while the port lives.
    pub(super) fn publish(
        cfg: &iceoryx2::config::Config,
        sc: &swarm_runtime::model::scenario::Scenario,
        t0: u64,
        mode: Stepping,
    ) -> Result<Self, LaunchError> {
        let node = ipc::create_node(cfg, external::LAUNCHER_NODE)?;
        let publisher = ipc::run_info_publisher(&node)?;
        publisher.publish(RunInfo {
            header: Header::default(),
            t0_ns: t0,
            dt_ns: sc.timing.dt_ns(),
            control_period_ns: sc.timing.control_period_ns(),
            total_steps: sc.total_steps(),
            r_d: sc.controller.r_d,
            robots: sc.robots as u32,
            mode: match mode {
                Stepping::Lockstep => RUN_MODE_LOCKSTEP,
                Stepping::Realtime => RUN_MODE_REALTIME,
            },
        })?;
        Ok(RunInfoPort { publisher, _node: node })
    }

    /// A program that subscribed since gets the sample now.
    pub(super) fn serve_late(&self) {
        let _ = self.publisher.serve_late_subscribers();
    }
}

impl<'a> Supervisor<'a> {
    /// Preflight: the domain is free (stale nodes of crashed runs removed, leftover files of a
    /// domain nobody lives in removed) and every binary the run needs is there.
    pub(super) fn preflight(
        prep: &'a Prepared,
        opts: &'a RunOptions,
        layout: Layout<'a>,
        stop: &'a AtomicBool,
    ) -> Result<Self, LaunchError> {
        let sc = &prep.scenario;
        let cfg = ipc::domain_config(&opts.domain)?;
        // before anything is created: one run per domain
        let (lock, dead) = DomainLock::take(&opts.domain, &opts.out)?;
        if let Some(dir) = dead.and_then(|d| domain_lock::mark_abandoned(&d, &opts.domain)) {
            eprintln!(
                "swarm: domain `{}`: the run in {} was abandoned (its launcher died); its run.json now says `{}`",
                opts.domain,
                dir.display(),
                domain_lock::ABANDONED
            );
        }
        let stale = ipc::cleanup_stale(&cfg)?;
        if let Some(why) = external::domain_taken(&cfg)? {
            return Err(LaunchError::DomainInUse { domain: opts.domain.clone(), why });
        }
        check_binaries(opts, sc, layout)?;
        // what the run needs of this host against its limits, before anything is spawned
        let children = layout.roles(sc, opts.record, opts.ros2.is_some()).len();
        let world_here = !matches!(layout, Layout::AgentsHost(_));
        super::limits::preflight(&super::limits::Need { robots: sc.robots, children, world_here })?;
        // Nobody lives in the domain: whatever files it has are left from a run that crashed.
        // (Outside programs of external streams may already be there: then nothing is removed.)
        let cleaned_files = if ipc::domain_is_busy(&cfg)? {
            0
        } else {
            ipc::remove_domain_files(&opts.domain)
                .map_err(|error| LaunchError::StaleFiles { domain: opts.domain.clone(), error })?
        };
        if stale.cleaned > 0 || cleaned_files > 0 {
            eprintln!(
                "swarm: domain `{}`: removed {} stale node(s) and {cleaned_files} leftover file(s) of an earlier run",
                opts.domain, stale.cleaned
            );
        }
        let record = RunRecord {
            status: "starting".into(),
            scenario: sc.name.clone(),
            mode: opts.mode.as_str().into(),
            domain: opts.domain.clone(),
            robots: sc.robots,
            launcher_pid: std::process::id(),
            cleaned_stale_nodes: stale.cleaned,
            cleaned_files,
            ..Default::default()
        };
        let (tx, rx) = mpsc::channel();
        Ok(Supervisor {
            sc,
            opts,
            stop,
            cfg,
            scenario_path: opts.out.join("scenario.toml"),
            record,
            procs: Vec::new(),
            tx,
            rx,
            events: Vec::new(),
            faults: FaultCounters::default(),
            started: Instant::now(),
            t0: 0,
            interrupted: false,
            layout,
            phase: Phase::CleanUp,
            remote_dead: Default::default(),
            ended: None,
            bridge_failure: None,
            early_news: Vec::new(),
            recorder_death: None,
            run_info: None,
            inputs: Vec::new(),
            _lock: lock,
        })
    }

    /// `swarm run` (with or without remote agents): every phase, then the run's results.
    pub(super) fn run(mut self) -> Result<RunOutcome, LaunchError> {
        let (result, stop_s, wall) = self.run_phases()?;
        self.results(result, stop_s, wall)
    }

    /// Writes `run.json`.
    pub(super) fn write_record(&self) {
        self.record.write(&self.opts.out);
    }

    /// Writes the living children into `run.json`.
    pub(super) fn record_children(&mut self) {
        self.record.children = children_record(&self.procs);
        self.write_record();
    }

    /// Seconds since the start.
    pub(super) fn since_start(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// The run directory: `logs/`, `stats/`, `scenario.toml`, no results of an earlier run in
    /// it, and `run.json` saying `starting`.
    pub(super) fn prepare_run_dir(&mut self) -> Result<(), LaunchError> {
        let dir = &self.opts.out;
        std::fs::create_dir_all(dir.join("logs")).map_err(|error| LaunchError::RunDir { path: dir.clone(), error })?;
        std::fs::create_dir_all(dir.join("stats")).map_err(FileError::to("cannot create", &dir.join("stats")))?;
        std::fs::write(&self.scenario_path, self.sc.to_toml())
            .map_err(FileError::to("cannot write", &self.scenario_path))?;
        swarm_runtime::report::latency::clear_run(dir);
        let _ = std::fs::remove_file(dir.join(swarm_record::RECORD_FILE));
        for f in ["summary.json", "summary.partial.json", "events.json", "stats.json", "bridge.json"] {
            let _ = std::fs::remove_file(dir.join(f));
        }
        if let Ok(rd) = std::fs::read_dir(dir.join("stats")) {
            for e in rd.flatten() {
                let _ = std::fs::remove_file(e.path());
            }
        }
        self.record.started_unix_s =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        self.write_record();
        Ok(())
    }

    /// Spawns the layout's children ([`Layout::roles`]: world, sensor, one agent per robot
    /// whose command is not external — an external command means an outside controller — the
    /// bridge of a split run and the recorder); stops at the first that fails.
    pub(super) fn spawn_all(&mut self) -> Result<(), LaunchError> {
        let roles = self.layout.roles(self.sc, self.opts.record, self.opts.ros2.is_some());
        let mut result = Ok(());
        for (idx, role) in roles.into_iter().enumerate() {
            if let Err(e) = self.spawn(idx, role) {
                result = Err(e);
                break;
            }
        }
        self.record_children();
        result
    }

    fn spawn(&mut self, idx: usize, role: Role) -> Result<(), LaunchError> {
        let name = role.name();
        let log = self.opts.out.join("logs").join(format!("{name}.log"));
        let mut cmd = role.command(self.opts, &agent_binary(self.opts, self.sc), &self.scenario_path);
        if role == Role::Bridge {
            super::remote::add_bridge_args(&mut cmd, self.opts, self.layout);
        }
        let (child, stdin) = spawn_child(cmd, &name, &log, LogFile::Fresh, idx, 0, &self.tx)?;
        self.procs.push(Proc {
            name,
            role,
            child,
            stdin,
            status: None,
            log,
            generation: 0,
            restarts: 0,
            pending_since: None,
        });
        Ok(())
    }

    /// Waits until every child is connected (sends its `Ready` frame).
    pub(super) fn wait_ready(&mut self) -> Result<(), LaunchError> {
        self.phase = Phase::Ready;
        let mut ready = vec![false; self.procs.len()];
        let began = Instant::now();
        while !ready.iter().all(|r| *r) {
            if self.stop.load(Ordering::SeqCst) {
                return Err(LaunchError::Interrupted { during: self.phase.during() });
            }
            match self.rx.recv_timeout(Duration::from_millis(50)) {
                Ok(Event::Ready(i, _)) => ready[i] = true,
                Ok(Event::Eof(i)) if !ready[i] => return Err(self.failed_to_start(i)),
                Ok(Event::Eof(..)) | Ok(Event::Armed(..)) => {}
                Ok(Event::Fault(i, line)) => super::child::print_fault(&self.procs[i].name, &line),
                // (an agents host: the world host may start while an agent's `Ready` is on its way)
                Ok(Event::Peer(news)) => self.early_news.push(news),
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let (layout, timeout) = (self.layout, self.opts.ready_timeout);
                    let late = |p: &Proc| began.elapsed() > timeout + layout.extra_ready_time(p.role);
                    if self.procs.iter().zip(&ready).any(|(p, r)| !*r && late(p)) {
                        let missing: Vec<_> =
                            self.procs.iter().zip(&ready).filter(|(_, r)| !**r).map(|(p, _)| p.name.clone()).collect();
                        return Err(LaunchError::ReadyTimeout { timeout: self.opts.ready_timeout, missing });
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => return Err(LaunchError::LostOutput),
            }
        }
        Ok(())
    }

    /// Every child is ready: tells the world, the relative sensor and the agents to connect
    /// their ports to each other's (`Connect`) and waits, bounded by the ready timeout, until each
    /// answered `Armed`. Then nothing is left to set up when the run starts: the first steps cost
    /// what every step costs, however many robots there are (docs/CONTRACT.md, the start rule).
    pub(super) fn connect_all(&mut self) -> Result<(), LaunchError> {
        let mut armed: Vec<bool> = self.procs.iter().map(|p| !connects(p.role)).collect();
        for idx in 0..self.procs.len() {
            // a child that ended while the others got ready or outside publishers were awaited:
            // how it ended (not a broken pipe), and nobody starts
            if let Ok(Some(st)) = self.procs[idx].child.try_wait() {
                return Err(self.died_before_start(idx, st));
            }
        }
        let told: Vec<usize> = (0..self.procs.len()).filter(|&i| connects(self.procs[i].role)).collect();
        for idx in told {
            let p = &mut self.procs[idx];
            let Some(s) = p.stdin.as_mut() else { continue };
            if let Err(error) = protocol::write_frame(s, &Control::Connect) {
                return Err(match exit_status_soon(&mut p.child) {
                    Some(st) => self.died_before_start(idx, st),
                    None => LaunchError::SendConnect { name: p.name.clone(), error },
                });
            }
        }
        let began = Instant::now();
        while !armed.iter().all(|a| *a) {
            if self.stop.load(Ordering::SeqCst) {
                return Err(LaunchError::Interrupted { during: self.phase.during() });
            }
            match self.rx.recv_timeout(Duration::from_millis(50)) {
                Ok(Event::Armed(i)) => armed[i] = true,
                Ok(Event::Eof(i)) => {
                    let p = &mut self.procs[i];
                    let st = p.child.wait().ok();
                    p.status = st;
                    let why = st.map(|st| describe(p, st)).unwrap_or_else(|| "it ended".into());
                    return Err(LaunchError::DiedBeforeStart { name: p.name.clone(), why });
                }
                Ok(Event::Fault(i, line)) => super::child::print_fault(&self.procs[i].name, &line),
                Ok(Event::Peer(news)) => self.early_news.push(news),
                Ok(Event::Ready(..)) => {}
                Err(mpsc::RecvTimeoutError::Timeout) if began.elapsed() > self.opts.ready_timeout => {
                    let missing = self.procs.iter().zip(&armed).filter(|(_, a)| !**a).map(|(p, _)| p.name.clone());
                    return Err(LaunchError::ReadyTimeout {
                        timeout: self.opts.ready_timeout,
                        missing: missing.collect(),
                    });
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => return Err(LaunchError::LostOutput),
            }
        }
        Ok(())
    }

    /// Child `i` closed its stdout before its `Ready` frame: reaps it and says why it failed.
    fn failed_to_start(&mut self, i: usize) -> LaunchError {
        let p = &mut self.procs[i];
        p.status = p.child.wait().ok();
        LaunchError::FailedToStart { name: p.name.clone(), why: p.status.map(|st| describe(p, st)) }
    }

    /// Publishes `swarm/run/info` (start time, step parameters) before the children start, so
    /// that an outside program knows tick 0's instant before it comes.
    pub(super) fn publish_run_info(&mut self) -> Result<(), LaunchError> {
        self.run_info = Some(RunInfoPort::publish(&self.cfg, self.sc, self.t0, self.opts.mode)?);
        Ok(())
    }

    /// Child `idx` ended (`st`) after it was ready but before the start.
    fn died_before_start(&mut self, idx: usize, st: std::process::ExitStatus) -> LaunchError {
        let p = &mut self.procs[idx];
        p.status = Some(st);
        LaunchError::DiedBeforeStart { name: p.name.clone(), why: describe(p, st) }
    }

    /// Sends the world whose commands it takes ([`external::command_owners`]) and every agent
    /// whose inputs it takes ([`external::input_owners`]), then every child the common start
    /// time; `run.json` then says `running`.
    pub(super) fn start(&mut self) -> Result<(), LaunchError> {
        let pid_of = |role: Role| self.procs.iter().find(|p| p.role == role).map(|p| p.child.id());
        if let Layout::AgentsHost(_) = self.layout {
            // no world here; the agents take their inputs from this host's bridge only
            let bridge = pid_of(Role::Bridge);
            self.inputs = vec![InputPids { odometry: bridge, neighbors: bridge }; self.sc.robots];
        } else {
            let pids = external::command_owners(&self.opts.domain, self.sc, |i| pid_of(Role::Agent(i)))?;
            self.inputs =
                external::input_owners(&self.opts.domain, self.sc, pid_of(Role::World), pid_of(Role::Sensor))?;
            tell_world(&mut self.procs, &Control::CommandPublishers { pids });
        }
        // a child that ended while the others got ready or outside publishers were awaited:
        // how it ended (not a broken pipe), and nobody starts
        for idx in 0..self.procs.len() {
            if let Ok(Some(st)) = self.procs[idx].child.try_wait() {
                return Err(self.died_before_start(idx, st));
            }
        }
        let mut result = Ok(());
        for idx in 0..self.procs.len() {
            let p = &mut self.procs[idx];
            let inputs = match p.role {
                Role::Agent(i) => self.inputs.get(i).copied(),
                _ => None,
            };
            if let Some(s) = p.stdin.as_mut() {
                if let Err(e) = send_start(s, inputs, self.t0) {
                    result = Err(match exit_status_soon(&mut p.child) {
                        Some(st) => self.died_before_start(idx, st),
                        None => LaunchError::SendStart { name: p.name.clone(), error: e },
                    });
                    break;
                }
                // keep the pipe open: a child sees EOF only if the launcher dies
            }
        }
        self.record.status = "running".into();
        self.record.t0_ns = Some(self.t0);
        self.write_record();
        if let (Layout::AgentsHost(_), Ok(())) = (self.layout, &result) {
            let n = self.procs.iter().filter(|p| matches!(p.role, Role::Agent(_))).count();
            eprintln!("swarm agents: started {n} agent(s) at the world's start time");
        }
        result
    }
}

/// Is a child of this role told to connect its ports before the start (`Connect`)? The world,
/// the relative sensor and the agents: the processes of the run's loops.
fn connects(role: Role) -> bool {
    matches!(role, Role::World | Role::Sensor | Role::Agent(_))
}

/// How long before the common start the launcher sends it (every child is connected and only
/// reads the frame and goes to sleep until then): 50 ms, and 0.5 ms more per child woken, so
/// that on a loaded machine the last of a hundred agents still sleeps on the start before it.
pub(super) fn start_margin(children: usize) -> Duration {
    Duration::from_millis(50) + Duration::from_micros(500) * children as u32
}

/// The exit status of `child` if it has ended or ends within 1 s (a closed stdin: it is dying).
fn exit_status_soon(child: &mut std::process::Child) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + Duration::from_secs(1);
    loop {
        match child.try_wait() {
            Ok(Some(st)) => return Some(st),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
            _ => return None,
        }
    }
}

/// Every binary the run needs is in the bin directory, and the agent binary (the scenario's
/// `[agent] bin`, if it names one) is a file.
fn check_binaries(opts: &RunOptions, sc: &Scenario, layout: Layout) -> Result<(), LaunchError> {
    let bridge = layout.split().is_some();
    if sc.agent.bin.is_some() {
        let path = agent_binary(opts, sc);
        if !path.is_file() {
            return Err(LaunchError::MissingAgentBinary { path });
        }
    }
    let own_agent = sc.agent.bin.is_none();
    let bins = ["world", "relative_sensor", "robot_agent", "swarm"];
    for b in
        bins.into_iter().filter(|b| opts.record || bridge || *b != "swarm").filter(|b| own_agent || *b != "robot_agent")
    {
        if !opts.bin_dir.join(b).is_file() {
            return Err(LaunchError::MissingBinary { binary: b, dir: opts.bin_dir.clone() });
        }
    }
    Ok(())
}
