//! `swarm run`: launches world, relative_sensor and one robot_agent per robot as separate
//! processes in one iceoryx2 domain, starts them on a common start time, watches them, stops
//! and reaps every child, and leaves no shared memory of the domain behind.
//!
//! Faults: an agent that dies is reported to the world (which stops waiting for it and, after
//! the command timeout, applies the fallback) and, with [`RunOptions::restarts`], replaced by a
//! new agent; a world or sensor that dies stops the run with an error naming it. Whatever
//! happens, the run directory says so in `run.json` (status, children, stop time) and keeps the
//! results so far (`summary.json`, or the world's `summary.partial.json` snapshot), `stats.json`
//! and `events.json`.

use std::io::{BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use swarm_runtime::faults::{sort_events, FaultCounters, FaultEvent};
use swarm_runtime::ipc;
use swarm_runtime::launch::{self, Control, FromChild, ProcessStats};
use swarm_runtime::metrics::Summary;
use swarm_runtime::scenario::Prepared;

use crate::external;

/// How the world is clocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Wall-clock time; commands apply when they arrive.
    Realtime,
    /// The world is the clock: each control tick waits for every active agent's command.
    Lockstep,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

/// Options of one launch.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub mode: Mode,
    /// iceoryx2 domain of the run.
    pub domain: String,
    /// Run directory (created).
    pub out: PathBuf,
    /// Where the process binaries are.
    pub bin_dir: PathBuf,
    /// How long children may take to connect.
    pub ready_timeout: Duration,
    /// How long children get to stop after SIGTERM before SIGKILL.
    pub stop_grace: Duration,
    /// How long the start waits for each outside publisher of the scenario's external streams.
    pub external_timeout: Duration,
    /// Record every topic to `record.mcap` (`swarm record` as one more child, stopped last).
    pub record: bool,
    /// How many times a robot's agent is restarted after it died (0: never; the world keeps the
    /// robot on the fallback).
    pub restarts: u32,
}

/// Process name of the recorder child.
pub const RECORDER: &str = "recorder";

/// What a launch produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub summary: Summary,
    pub run_dir: PathBuf,
    /// `true` when the run was stopped early by a signal.
    pub interrupted: bool,
    /// Input problems the agents reported (rejected samples, silent streams, fallback ticks),
    /// one line per robot; empty when every input was fine.
    pub input_report: Vec<String>,
    /// Fault events of the run (also in `events.json`), sorted by time.
    pub events: Vec<FaultEvent>,
    /// Fault counters summed over the processes and the launcher (also in `stats.json`).
    pub faults: FaultCounters,
}

/// `run.json`: what the run is doing or how it ended, written whenever that changes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// `starting`, `running`, `finished`, `interrupted` or `failed: <reason>`.
    pub status: String,
    /// The full error of a failed run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    pub scenario: String,
    pub mode: String,
    pub domain: String,
    pub robots: usize,
    /// Process id of the launcher.
    pub launcher_pid: u32,
    pub started_unix_s: u64,
    /// Common start time of the children (CLOCK_MONOTONIC ns), once started.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t0_ns: Option<u64>,
    /// The children now (name, pid).
    pub children: Vec<ChildRecord>,
    /// Stale nodes and leftover files of the domain removed before the start.
    pub cleaned_stale_nodes: usize,
    pub cleaned_files: usize,
    /// Seconds from the stop request to the last child reaped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_s: Option<f64>,
    /// Wall time from the start (s), at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    /// The summary file: `summary.json`, or `summary.partial.json` (results until the world
    /// died), or none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub summary: Option<String>,
    /// Number of fault events (see `events.json`).
    pub events: usize,
}

/// One child in [`RunRecord::children`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChildRecord {
    pub name: String,
    pub pid: u32,
}

impl RunRecord {
    /// Reads `<dir>/run.json`.
    pub fn read(dir: &Path) -> Result<Self, String> {
        let p = dir.join("run.json");
        let text = std::fs::read_to_string(&p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("cannot parse {}: {e}", p.display()))
    }

    fn write(&self, dir: &Path) {
        let text = serde_json::to_string_pretty(self).expect("run record serialises");
        if let Err(e) = launch::write_atomic(&dir.join("run.json"), text.as_bytes()) {
            eprintln!("swarm: warning: cannot write {}: {e}", dir.join("run.json").display());
        }
    }
}

/// The directory of the running executable (where `swarm` finds its sibling binaries).
pub fn default_bin_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    World,
    Sensor,
    Agent(usize),
    Recorder,
}

struct Proc {
    name: String,
    role: Role,
    child: Child,
    stdin: Option<ChildStdin>,
    status: Option<ExitStatus>,
    log: PathBuf,
    /// Incarnation (0, then +1 per restart): stdout events of older ones are ignored.
    generation: u32,
    restarts: u32,
    /// A restarted agent waiting for its `ready` before it gets the start line.
    pending_since: Option<Instant>,
}

enum Event {
    Ready(usize, u32),
    Eof(usize),
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

/// "exited with status 3", "was killed by signal 9".
fn how(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".into(),
    }
}

fn describe(p: &Proc, status: ExitStatus) -> String {
    let how = how(status);
    let t = tail(&p.log, 6);
    if t.is_empty() {
        format!("{} {how}", p.name)
    } else {
        format!("{} {how}; its log ({}) ends with:\n{t}", p.name, p.log.display())
    }
}

/// Spawns one child in its own process group, dying with the launcher, its stdout (control
/// frames) watched for `Ready` on a thread.
fn spawn_child(
    mut cmd: Command,
    name: &str,
    log: &Path,
    append: bool,
    idx: usize,
    generation: u32,
    tx: &mpsc::Sender<Event>,
) -> Result<(Child, Option<ChildStdin>), String> {
    let log_file = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .append(append)
        .truncate(!append)
        .open(log)
        .map_err(|e| format!("cannot create {}: {e}", log.display()))?;
    cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::from(log_file));
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            // Own process group: a terminal's Ctrl-C reaches the launcher only, which then
            // stops the children in order. Die with the launcher if it is killed — and if it
            // died already between fork and here, do not run orphaned.
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn().map_err(|e| format!("cannot start {name}: {e}"))?;
    let stdout = child.stdout.take().expect("piped");
    let tx = tx.clone();
    let who = name.to_string();
    std::thread::spawn(move || {
        let mut r = BufReader::new(stdout);
        loop {
            match launch::read_frame::<_, FromChild>(&mut r) {
                Ok(Some(FromChild::Ready)) => {
                    let _ = tx.send(Event::Ready(idx, generation));
                }
                Ok(None) => break,
                Err(e) => {
                    // its stdout carries no control frames: ignore the rest of it
                    eprintln!("swarm: {who}: {e}");
                    let _ = std::io::copy(&mut r, &mut std::io::sink());
                    break;
                }
            }
        }
        let _ = tx.send(Event::Eof(idx));
    });
    let stdin = child.stdin.take();
    Ok((child, stdin))
}

/// Tells the world (its stdin) about an agent; a world that is gone does not mind.
fn tell_world(procs: &mut [Proc], c: &Control) {
    if let Some(w) = procs.iter_mut().find(|p| p.role == Role::World) {
        if let Some(s) = w.stdin.as_mut() {
            let _ = launch::write_frame(s, c);
        }
    }
}

fn children_record(procs: &[Proc]) -> Vec<ChildRecord> {
    procs
        .iter()
        .filter(|p| p.status.is_none())
        .map(|p| ChildRecord { name: p.name.clone(), pid: p.child.id() })
        .collect()
}

/// Where the results so far are, for an error message.
fn results_note(dir: &Path) -> (Option<String>, String) {
    for f in ["summary.json", "summary.partial.json"] {
        let p = dir.join(f);
        if let Ok(text) = std::fs::read_to_string(&p) {
            if let Ok(s) = serde_json::from_str::<Summary>(&text) {
                return (
                    Some(f.to_string()),
                    format!("results so far (t = {:.3} s) are in {}", s.duration_s, p.display()),
                );
            }
        }
    }
    (None, format!("the world left no summary; statistics and logs are in {}", dir.display()))
}

/// Launches the run and blocks until it ends. `stop` is the launcher's stop flag (Ctrl-C).
pub fn run(prep: &Prepared, opts: &RunOptions, stop: &AtomicBool) -> Result<RunOutcome, String> {
    let sc = &prep.scenario;
    let cfg = ipc::domain_config(&opts.domain).map_err(|e| e.to_string())?;
    let stale = ipc::cleanup_stale(&cfg).map_err(|e| e.to_string())?;
    if let Some(why) = external::domain_taken(&cfg, sc)? {
        return Err(format!(
            "iceoryx2 domain `{}` is in use by another run ({why}); wait for it to end or pick another with --domain NAME",
            opts.domain
        ));
    }
    let bins = ["world", "relative_sensor", "robot_agent", "swarm"];
    for b in bins.into_iter().filter(|b| opts.record || *b != "swarm") {
        if !opts.bin_dir.join(b).is_file() {
            return Err(format!(
                "cannot find the `{b}` binary in {}; build the workspace first: cargo build --release --workspace",
                opts.bin_dir.display()
            ));
        }
    }
    // Nobody lives in the domain: whatever files it has are left from a run that crashed.
    // (Outside programs of external streams may already be there: then nothing is removed.)
    let cleaned_files = if ipc::domain_is_busy(&cfg).map_err(|e| e.to_string())? {
        0
    } else {
        ipc::remove_domain_files(&opts.domain)
            .map_err(|e| format!("cannot remove the stale files of domain `{}`: {e}", opts.domain))?
    };
    if stale.cleaned > 0 || cleaned_files > 0 {
        eprintln!(
            "swarm: domain `{}`: removed {} stale node(s) and {cleaned_files} leftover file(s) of an earlier run",
            opts.domain, stale.cleaned
        );
    }
    let dir = &opts.out;
    std::fs::create_dir_all(dir.join("logs"))
        .map_err(|e| format!("cannot create run directory {}: {e}", dir.display()))?;
    std::fs::create_dir_all(dir.join("stats"))
        .map_err(|e| format!("cannot create {}: {e}", dir.join("stats").display()))?;
    let scenario_path = dir.join("scenario.toml");
    std::fs::write(&scenario_path, sc.to_toml())
        .map_err(|e| format!("cannot write {}: {e}", scenario_path.display()))?;
    swarm_runtime::latency::clear_run(dir);
    let _ = std::fs::remove_file(dir.join(crate::record::RECORD_FILE));
    for f in ["summary.json", "summary.partial.json", "events.json", "stats.json"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    if let Ok(rd) = std::fs::read_dir(dir.join("stats")) {
        for e in rd.flatten() {
            let _ = std::fs::remove_file(e.path());
        }
    }
    let mut run_rec = RunRecord {
        status: "starting".into(),
        scenario: sc.name.clone(),
        mode: opts.mode.as_str().into(),
        domain: opts.domain.clone(),
        robots: sc.robots,
        launcher_pid: std::process::id(),
        started_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
        cleaned_stale_nodes: stale.cleaned,
        cleaned_files,
        ..Default::default()
    };
    run_rec.write(dir);

    let command_for = |role: Role| {
        let mut cmd = match role {
            Role::World => Command::new(opts.bin_dir.join("world")),
            Role::Sensor => Command::new(opts.bin_dir.join("relative_sensor")),
            Role::Agent(i) => {
                let mut a = Command::new(opts.bin_dir.join("robot_agent"));
                a.arg("--robot").arg(i.to_string());
                a
            }
            Role::Recorder => {
                let mut r = Command::new(opts.bin_dir.join("swarm"));
                r.arg("record");
                r
            }
        };
        cmd.arg("--scenario")
            .arg(&scenario_path)
            .arg("--domain")
            .arg(&opts.domain)
            .arg("--mode")
            .arg(opts.mode.as_str())
            .arg("--run-dir")
            .arg(dir);
        cmd
    };
    let name_of = |role: Role| match role {
        Role::World => "world".to_string(),
        Role::Sensor => "relative_sensor".to_string(),
        Role::Agent(i) => format!("robot_agent-{i}"),
        Role::Recorder => RECORDER.to_string(),
    };
    let mut roles = vec![Role::World, Role::Sensor];
    // an external command means an outside controller: no robot_agent for that robot
    roles.extend((0..sc.robots).filter(|&i| !sc.is_external(ipc::RobotTopic::Command, i)).map(Role::Agent));
    if opts.record {
        roles.push(Role::Recorder);
    }

    let (tx, rx) = mpsc::channel();
    let mut procs: Vec<Proc> = Vec::new();
    let mut result: Result<(), String> = Ok(());
    let mut launcher_events: Vec<FaultEvent> = Vec::new();
    let mut launcher_faults = FaultCounters::default();
    for (idx, role) in roles.iter().copied().enumerate() {
        let name = name_of(role);
        let log = dir.join("logs").join(format!("{name}.log"));
        match spawn_child(command_for(role), &name, &log, false, idx, 0, &tx) {
            Ok((child, stdin)) => procs.push(Proc {
                name,
                role,
                child,
                stdin,
                status: None,
                log,
                generation: 0,
                restarts: 0,
                pending_since: None,
            }),
            Err(e) => {
                result = Err(e);
                break;
            }
        }
    }
    run_rec.children = children_record(&procs);
    run_rec.write(dir);

    // Wait until every child is connected.
    if result.is_ok() {
        let mut ready = vec![false; procs.len()];
        let deadline = Instant::now() + opts.ready_timeout;
        while result.is_ok() && !ready.iter().all(|r| *r) {
            if stop.load(Ordering::SeqCst) {
                result = Err("interrupted before the start".into());
                break;
            }
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(Event::Ready(i, _)) => ready[i] = true,
                Ok(Event::Eof(i)) if !ready[i] => {
                    let status = procs[i].child.wait().ok();
                    procs[i].status = status;
                    result = Err(match status {
                        Some(st) => format!("{} failed to start: {}", procs[i].name, describe(&procs[i], st)),
                        None => format!("{} failed to start", procs[i].name),
                    });
                }
                Ok(Event::Eof(..)) => {}
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if Instant::now() > deadline {
                        let missing: Vec<_> =
                            procs.iter().zip(&ready).filter(|(_, r)| !**r).map(|(p, _)| p.name.clone()).collect();
                        result = Err(format!(
                            "timed out after {:?} waiting for {} to connect",
                            opts.ready_timeout,
                            missing.join(", ")
                        ));
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => result = Err("lost the children's output".into()),
            }
        }
    }

    // Outside publishers of external streams must be there before the start.
    if result.is_ok() {
        result = external::wait_for_publishers(&opts.domain, sc, opts.external_timeout, stop);
    }

    // Common start time, a little ahead so every child is waiting on it.
    let started = Instant::now();
    let t0 = ipc::monotonic_ns() + 50_000_000;
    if result.is_ok() {
        for p in &mut procs {
            if let Some(s) = p.stdin.as_mut() {
                if let Err(e) = launch::write_frame(s, &Control::Start { t0_ns: t0 }) {
                    result = Err(format!("cannot send the start time to {}: {e}", p.name));
                    break;
                }
                // keep the pipe open: a child sees EOF only if the launcher dies
            }
        }
        run_rec.status = "running".into();
        run_rec.t0_ns = Some(t0);
        run_rec.write(dir);
    }
    let since_start = || started.elapsed().as_secs_f64();

    // Watch until the world ends, the world or the sensor fails, or we are told to stop.
    let mut interrupted = false;
    while result.is_ok() {
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        // a restarted agent that connected gets the original start time (its pacer skips the
        // ticks it missed)
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(Event::Ready(idx, generation)) => {
                let p = &mut procs[idx];
                if p.generation == generation && p.pending_since.is_some() && p.status.is_none() {
                    p.pending_since = None;
                    if let Role::Agent(i) = p.role {
                        tell_world(&mut procs, &Control::AgentRestarted { robot: i });
                    }
                    if let Some(s) = procs[idx].stdin.as_mut() {
                        let _ = launch::write_frame(s, &Control::Start { t0_ns: t0 });
                    }
                }
            }
            Ok(Event::Eof(..)) | Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {}
        }
        let mut world_done = false;
        let mut changed = false;
        for idx in 0..procs.len() {
            if procs[idx].status.is_some() {
                continue;
            }
            // a restarted agent that does not connect in time is given up
            if procs[idx].pending_since.is_some_and(|t| t.elapsed() > opts.ready_timeout) {
                // SAFETY: kill(2) on our own child.
                unsafe { libc::kill(procs[idx].child.id() as i32, libc::SIGKILL) };
            }
            let Ok(Some(st)) = procs[idx].child.try_wait() else { continue };
            procs[idx].status = Some(st);
            changed = true;
            match procs[idx].role {
                Role::World if st.success() => world_done = true,
                Role::World | Role::Sensor | Role::Recorder => {
                    let msg = describe(&procs[idx], st);
                    launcher_events.push(FaultEvent {
                        t_s: since_start(),
                        robot: None,
                        event: "process_failed".into(),
                        detail: format!("{} {}", procs[idx].name, how(st)),
                    });
                    result = Err(format!("the run failed: {msg}"));
                    break;
                }
                Role::Agent(i) => {
                    let what = how(st);
                    eprintln!(
                        "swarm: robot_agent-{i} {what} during the run; the world applies the fallback to robot {i}"
                    );
                    launcher_faults.agent_deaths += 1;
                    tell_world(&mut procs, &Control::AgentDied { robot: i, how: what.clone() });
                    if procs[idx].restarts >= opts.restarts {
                        continue;
                    }
                    // the dead agent's publisher must go before a new one can take its place
                    let _ = ipc::cleanup_stale(&cfg);
                    let p = &mut procs[idx];
                    if let Ok(mut f) = std::fs::OpenOptions::new().append(true).open(&p.log) {
                        let _ = writeln!(f, "--- swarm: robot_agent-{i} {what}; restarting it ---");
                    }
                    let generation = p.generation + 1;
                    match spawn_child(command_for(p.role), &p.name, &p.log, true, idx, generation, &tx) {
                        Ok((child, stdin)) => {
                            p.child = child;
                            p.stdin = stdin;
                            p.status = None;
                            p.generation = generation;
                            p.restarts += 1;
                            p.pending_since = Some(Instant::now());
                            launcher_faults.agent_restarts += 1;
                            eprintln!("swarm: restarted robot_agent-{i} ({} of {})", p.restarts, opts.restarts);
                        }
                        Err(e) => launcher_events.push(FaultEvent {
                            t_s: since_start(),
                            robot: Some(i),
                            event: "restart_failed".into(),
                            detail: e,
                        }),
                    }
                }
            }
        }
        if changed {
            run_rec.children = children_record(&procs);
            run_rec.write(dir);
        }
        if world_done {
            break;
        }
    }

    // Stop: every child at once (SIGTERM; the world writes its summary), SIGKILL after the grace.
    // A child still waiting for its start line sees the end of stdin instead.
    let stop_began = Instant::now();

    stop_all(&mut procs, opts.stop_grace);
    let stop_s = stop_began.elapsed().as_secs_f64();
    let wall = started.elapsed().as_secs_f64();
    // outside programs leave once the world is gone; never remove files under a living node
    // (a monitor or an echo tool also leaves after the world)
    let leave = if sc.external_streams().is_empty() {
        Duration::from_secs(3)
    } else {
        opts.stop_grace.max(Duration::from_secs(5))
    };
    let staying = external::wait_until_domain_empty(&opts.domain, leave);
    let removed = if staying.is_empty() {
        ipc::remove_domain_files(&opts.domain)
    } else {
        let who: Vec<String> = staying.iter().map(|n| format!("{} (pid {})", n.name, n.pid)).collect();
        Err(std::io::Error::other(format!(
            "outside node(s) {} still in the domain; their files were left",
            who.join(", ")
        )))
    };
    if let Err(e) = removed {
        eprintln!("swarm: warning: could not remove every file of domain `{}`: {e}", opts.domain);
    }

    // Collect the statistics and events the children wrote.
    let mut all_stats = Vec::new();
    let mut names: Vec<String> = procs.iter().map(|p| p.name.clone()).collect();
    names.dedup();
    for name in &names {
        let f = dir.join("stats").join(format!("{name}.json"));
        if let Ok(text) = std::fs::read_to_string(&f) {
            if let Ok(s) = serde_json::from_str::<ProcessStats>(&text) {
                all_stats.push(s);
            }
        }
    }
    let mut faults = launcher_faults;
    let mut events = launcher_events;
    for s in &all_stats {
        faults.add(&s.faults);
        events.extend(s.events.iter().cloned());
    }
    sort_events(&mut events);
    let _ = launch::write_atomic(
        &dir.join("stats.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "wall_s": wall, "faults": faults, "processes": all_stats }))
            .expect("json")
            .as_bytes(),
    );
    // Merge the processes' latency histograms into latency.json.
    let latency = swarm_runtime::latency::write_report(dir, sc.robots);
    let _ = launch::write_atomic(
        &dir.join("events.json"),
        serde_json::to_string_pretty(&events).expect("events serialise").as_bytes(),
    );
    let (summary_file, note) = results_note(dir);
    run_rec.children = children_record(&procs);
    run_rec.stop_s = Some(stop_s);
    run_rec.wall_s = Some(wall);
    run_rec.summary = summary_file;
    run_rec.events = events.len();
    match &result {
        Err(e) => {
            run_rec.status = format!("failed: {}", e.lines().next().unwrap_or(e));
            run_rec.error = Some(e.clone());
        }
        Ok(()) if interrupted => run_rec.status = "interrupted".into(),
        Ok(()) => run_rec.status = "finished".into(),
    }
    run_rec.write(dir);
    result.map_err(|e| format!("{e}\n{note}"))?;
    latency?;
    let input_report = external::input_report(&all_stats);
    let summary_path = dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path)
        .map_err(|e| format!("the world wrote no summary ({}): {e}", summary_path.display()))?;
    let summary: Summary =
        serde_json::from_str(&text).map_err(|e| format!("cannot read {}: {e}", summary_path.display()))?;
    Ok(RunOutcome { summary, run_dir: dir.clone(), interrupted, input_report, events, faults })
}

/// Stops every child, the recorder last: it then has every sample the others published.
fn stop_all(procs: &mut [Proc], grace: Duration) {
    stop_some(procs, grace, |p| p.name != RECORDER);
    stop_some(procs, grace, |p| p.name == RECORDER);
}

fn stop_some(procs: &mut [Proc], grace: Duration, which: impl Fn(&Proc) -> bool) {
    let signal = |p: &Proc, sig: i32| {
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe { libc::kill(p.child.id() as i32, sig) };
    };
    // a child still waiting for its start line sees end of input and exits at once; a running
    // one reads `stop` first, so it knows the launcher is not gone
    for p in procs.iter_mut().filter(|p| which(p)) {
        if let Some(mut s) = p.stdin.take() {
            let _ = launch::write_frame(&mut s, &Control::Stop);
        }
    }
    // world first, so it can finish its summary while the others still run
    let order: Vec<usize> = (0..procs.len()).collect();
    for &i in &order {
        if procs[i].status.is_none() && which(&procs[i]) {
            signal(&procs[i], libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + grace;
    loop {
        let mut alive = false;
        for p in procs.iter_mut().filter(|p| which(p)) {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(st)) => p.status = Some(st),
                    Ok(None) => alive = true,
                    Err(_) => {}
                }
            }
        }
        if !alive {
            break;
        }
        if Instant::now() > deadline {
            for p in procs.iter_mut().filter(|p| which(p)) {
                if p.status.is_none() {
                    eprintln!("swarm: {} did not stop within {:?}; killing it", p.name, grace);
                    signal(p, libc::SIGKILL);
                    p.status = p.child.wait().ok();
                }
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    for p in procs.iter_mut().filter(|p| which(p)) {
        p.stdin = None;
        if p.status.is_none() {
            p.status = p.child.wait().ok();
        }
    }
}
