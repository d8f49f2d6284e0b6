//! `swarm run`: launches world, relative_sensor and one robot_agent per robot as separate
//! processes in one iceoryx2 domain, starts them on a common start time, watches them, stops
//! and reaps every child, and leaves no shared memory of the domain behind.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use swarm_runtime::ipc;
use swarm_runtime::launch::ProcessStats;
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
}

/// The directory of the running executable (where `swarm` finds its sibling binaries).
pub fn default_bin_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

struct Proc {
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
    status: Option<ExitStatus>,
    log: PathBuf,
}

enum Event {
    Ready(usize),
    Eof(usize),
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

fn describe(p: &Proc, status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    let how = match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".into(),
    };
    let t = tail(&p.log, 6);
    if t.is_empty() {
        format!("{} {how}", p.name)
    } else {
        format!("{} {how}; its log ({}) ends with:\n{t}", p.name, p.log.display())
    }
}

/// Launches the run and blocks until it ends. `stop` is the launcher's stop flag (Ctrl-C).
pub fn run(prep: &Prepared, opts: &RunOptions, stop: &AtomicBool) -> Result<RunOutcome, String> {
    let sc = &prep.scenario;
    let cfg = ipc::domain_config(&opts.domain).map_err(|e| e.to_string())?;
    ipc::cleanup_stale(&cfg).map_err(|e| e.to_string())?;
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
    let dir = &opts.out;
    std::fs::create_dir_all(dir.join("logs"))
        .map_err(|e| format!("cannot create run directory {}: {e}", dir.display()))?;
    std::fs::create_dir_all(dir.join("stats"))
        .map_err(|e| format!("cannot create {}: {e}", dir.join("stats").display()))?;
    let scenario_path = dir.join("scenario.toml");
    std::fs::write(&scenario_path, sc.to_toml())
        .map_err(|e| format!("cannot write {}: {e}", scenario_path.display()))?;
    let _ = std::fs::remove_file(dir.join("summary.json"));
    swarm_runtime::latency::clear_run(dir);
    let _ = std::fs::remove_file(dir.join(crate::record::RECORD_FILE));

    let common = |cmd: &mut Command| {
        cmd.arg("--scenario")
            .arg(&scenario_path)
            .arg("--domain")
            .arg(&opts.domain)
            .arg("--mode")
            .arg(opts.mode.as_str());
        cmd.arg("--run-dir").arg(dir);
    };
    let mut specs: Vec<(String, Command)> = Vec::new();
    let mut w = Command::new(opts.bin_dir.join("world"));
    common(&mut w);
    specs.push(("world".into(), w));
    let mut s = Command::new(opts.bin_dir.join("relative_sensor"));
    common(&mut s);
    specs.push(("relative_sensor".into(), s));
    for i in (0..sc.robots).filter(|&i| !sc.is_external(ipc::RobotTopic::Command, i)) {
        let mut a = Command::new(opts.bin_dir.join("robot_agent"));
        a.arg("--robot").arg(i.to_string());
        common(&mut a);
        specs.push((format!("robot_agent-{i}"), a));
    }
    if opts.record {
        let mut r = Command::new(opts.bin_dir.join("swarm"));
        r.arg("record");
        common(&mut r);
        specs.push((RECORDER.into(), r));
    }

    let (tx, rx) = mpsc::channel();
    let mut procs: Vec<Proc> = Vec::new();
    let mut result: Result<(), String> = Ok(());
    for (idx, (name, mut cmd)) in specs.into_iter().enumerate() {
        let log = dir.join("logs").join(format!("{name}.log"));
        let log_file = match std::fs::File::create(&log) {
            Ok(f) => f,
            Err(e) => {
                result = Err(format!("cannot create {}: {e}", log.display()));
                break;
            }
        };
        cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::from(log_file));
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                // Own process group: a terminal's Ctrl-C reaches the launcher only, which then
                // stops the children in order. Die with the launcher if it is killed.
                libc::setpgid(0, 0);
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        match cmd.spawn() {
            Ok(mut child) => {
                let stdout = child.stdout.take().expect("piped");
                let tx = tx.clone();
                std::thread::spawn(move || {
                    let mut r = BufReader::new(stdout);
                    let mut line = String::new();
                    loop {
                        line.clear();
                        match r.read_line(&mut line) {
                            Ok(0) | Err(_) => {
                                let _ = tx.send(Event::Eof(idx));
                                return;
                            }
                            Ok(_) if line.trim() == "ready" => {
                                let _ = tx.send(Event::Ready(idx));
                            }
                            Ok(_) => {}
                        }
                    }
                });
                let stdin = child.stdin.take();
                procs.push(Proc { name, child, stdin, status: None, log });
            }
            Err(e) => {
                result = Err(format!("cannot start {name}: {e}"));
                break;
            }
        }
    }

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
                Ok(Event::Ready(i)) => ready[i] = true,
                Ok(Event::Eof(i)) if !ready[i] => {
                    let status = procs[i].child.wait().ok();
                    procs[i].status = status;
                    result = Err(match status {
                        Some(st) => format!("{} failed to start: {}", procs[i].name, describe(&procs[i], st)),
                        None => format!("{} failed to start", procs[i].name),
                    });
                }
                Ok(Event::Eof(_)) => {}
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
    if result.is_ok() {
        let t0 = ipc::monotonic_ns() + 50_000_000;
        for p in &mut procs {
            if let Some(mut s) = p.stdin.take() {
                if let Err(e) = writeln!(s, "start {t0}").and_then(|_| s.flush()) {
                    result = Err(format!("cannot send the start time to {}: {e}", p.name));
                    break;
                }
                // keep the pipe open: a child sees EOF only if the launcher dies
                p.stdin = Some(s);
            }
        }
    }

    // Watch until the world ends, a child fails, or we are told to stop.
    let mut interrupted = false;
    while result.is_ok() {
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let mut world_done = false;
        for (i, p) in procs.iter_mut().enumerate() {
            if p.status.is_some() {
                continue;
            }
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
                if i == 0 && st.success() {
                    world_done = true;
                } else {
                    result = Err(format!("the run failed: {}", describe(p, st)));
                    break;
                }
            }
        }
        if world_done {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }

    // Stop: the world first (it writes the summary), then everyone else.
    stop_all(&mut procs, opts.stop_grace);
    let wall = started.elapsed().as_secs_f64();
    // outside programs leave once the world is gone; never remove files under a living node
    let staying = if sc.external_streams().is_empty() {
        Vec::new()
    } else {
        external::wait_until_domain_empty(&opts.domain, opts.stop_grace.max(Duration::from_secs(5)))
    };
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

    // Collect the statistics the children wrote.
    let mut all_stats = Vec::new();
    for p in &procs {
        let f = dir.join("stats").join(format!("{}.json", p.name));
        if let Ok(text) = std::fs::read_to_string(&f) {
            if let Ok(s) = serde_json::from_str::<ProcessStats>(&text) {
                all_stats.push(s);
            }
        }
    }
    let _ = std::fs::write(
        dir.join("stats.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "wall_s": wall, "processes": all_stats })).expect("json"),
    );
    // Merge the processes' latency histograms into latency.json.
    let latency = swarm_runtime::latency::write_report(dir, sc.robots);
    result?;
    latency?;
    let input_report = external::input_report(&all_stats);
    let summary_path = dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path)
        .map_err(|e| format!("the world wrote no summary ({}): {e}", summary_path.display()))?;
    let summary: Summary =
        serde_json::from_str(&text).map_err(|e| format!("cannot read {}: {e}", summary_path.display()))?;
    Ok(RunOutcome { summary, run_dir: dir.clone(), interrupted, input_report })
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
    // a child still waiting for its start line sees end of input and exits at once
    for p in procs.iter_mut().filter(|p| which(p)) {
        p.stdin = None;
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
