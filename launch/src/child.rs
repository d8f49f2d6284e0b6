//! One child of a run: its role and command line, spawning it (own process group, dying with
//! the launcher, stdout watched for a `Ready` frame), and the typed control frames the launcher
//! writes to its stdin (`Start`, `Stop`, the world's agent notices; `swarm_runtime::protocol::control`).

use std::io::BufReader;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::Instant;

use swarm_runtime::protocol;
use swarm_runtime::protocol::control::PeerNews;
use swarm_runtime::protocol::{Control, FromChild, InputPids};

use super::{ChildRecord, LaunchError, RunOptions, RECORDER, ROS2};
use swarm_runtime::report::FileError;

/// What a child is in the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Role {
    World,
    Sensor,
    Agent(usize),
    Recorder,
    /// The bridge of a split run (`remote`).
    Bridge,
    /// The ROS 2 bridge (`swarm run --ros2`: `swarm ros2`).
    Ros2,
}

impl Role {
    /// Its process name (log and statistics file names).
    pub(super) fn name(self) -> String {
        match self {
            Role::World => "world".to_string(),
            Role::Sensor => "relative_sensor".to_string(),
            Role::Agent(i) => format!("robot_agent-{i}"),
            Role::Recorder => RECORDER.to_string(),
            Role::Bridge => super::remote::BRIDGE.to_string(),
            Role::Ros2 => ROS2.to_string(),
        }
    }

    /// Its command line: the binary and the child arguments every child takes. An agent runs
    /// `agent_bin` (the scenario's `[agent] bin`, [`agent_binary`]).
    pub(super) fn command(self, opts: &RunOptions, agent_bin: &Path, scenario_path: &Path) -> Command {
        let mut cmd = match self {
            Role::World => Command::new(opts.bin_dir.join("world")),
            Role::Sensor => Command::new(opts.bin_dir.join("relative_sensor")),
            Role::Agent(i) => {
                let mut a = Command::new(agent_bin);
                a.arg("--robot").arg(i.to_string());
                a
            }
            Role::Recorder => {
                let mut r = Command::new(opts.bin_dir.join("swarm"));
                r.arg("record");
                r
            }
            // its split-run arguments are added by `remote::add_bridge_args`
            Role::Bridge => {
                let mut b = Command::new(opts.bin_dir.join("swarm"));
                b.arg("bridge");
                b
            }
            Role::Ros2 => {
                let mut b = Command::new(opts.bin_dir.join("swarm"));
                b.arg("ros2");
                if let Some(r) = &opts.ros2 {
                    b.arg("--ros2-rate").arg(r.rate_hz.to_string());
                    b.arg("--ros-domain-id").arg(r.ros_domain_id.to_string());
                    for i in &r.dds_interfaces {
                        b.arg("--dds-interface").arg(i);
                    }
                    for e in &r.externals {
                        b.arg("--ros2-external").arg(e);
                    }
                }
                b
            }
        };
        cmd.arg("--scenario")
            .arg(scenario_path)
            .arg("--domain")
            .arg(&opts.domain)
            .arg("--mode")
            .arg(opts.mode.as_str())
            .arg("--run-dir")
            .arg(&opts.out)
            .args(opts.realtime.child_flags(self));
        cmd
    }
}

/// The binary of every robot's agent: the scenario's `[agent] bin` (`swarm run --agent-bin`),
/// else the built-in `robot_agent` of the bin directory.
pub(super) fn agent_binary(opts: &RunOptions, sc: &swarm_runtime::model::scenario::Scenario) -> PathBuf {
    sc.agent.bin.as_ref().map_or_else(|| opts.bin_dir.join("robot_agent"), PathBuf::from)
}

/// A spawned child.
pub(super) struct Proc {
    pub(super) name: String,
    pub(super) role: Role,
    pub(super) child: Child,
    pub(super) stdin: Option<ChildStdin>,
    pub(super) status: Option<ExitStatus>,
    pub(super) log: PathBuf,
    /// Incarnation (0, then +1 per restart): stdout events of older ones are ignored.
    pub(super) generation: u32,
    pub(super) restarts: u32,
    /// A restarted agent waiting for its `Ready` frame before it gets `Start`.
    pub(super) pending_since: Option<Instant>,
}

/// What a child's stdout reader reports (child index, generation).
pub(super) enum Event {
    Ready(usize, u32),
    /// The child connected its ports when told to (`Connect`).
    Armed(usize),
    /// A fault event the child reports as it happens (its line), to print live.
    Fault(usize, String),
    /// A split run's bridge hands on the other host's news.
    Peer(PeerNews),
    Eof(usize),
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

/// "exited with status 3", "was killed by signal 9".
pub(super) fn how(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".into(),
    }
}

/// How a child ended, with the end of its log.
pub(super) fn describe(p: &Proc, status: ExitStatus) -> String {
    let how = how(status);
    let t = tail(&p.log, 6);
    if t.is_empty() {
        format!("{} {how}", p.name)
    } else {
        format!("{} {how}; its log ({}) ends with:\n{t}", p.name, p.log.display())
    }
}

/// The living children (name, pid) for `run.json`.
pub(super) fn children_record(procs: &[Proc]) -> Vec<ChildRecord> {
    procs
        .iter()
        .filter(|p| p.status.is_none())
        .map(|p| ChildRecord { name: p.name.clone(), pid: p.child.id() })
        .collect()
}

/// What a child's log file gets: a fresh file, or the old one continued (a restarted agent).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LogFile {
    Fresh,
    Continued,
}

/// Spawns one child in its own process group, dying with the launcher, its stdout (control
/// frames) watched for `Ready` on a thread.
pub(super) fn spawn_child(
    mut cmd: Command,
    name: &str,
    log: &Path,
    log_file: LogFile,
    idx: usize,
    generation: u32,
    tx: &mpsc::Sender<Event>,
) -> Result<(Child, Option<ChildStdin>), LaunchError> {
    let append = log_file == LogFile::Continued;
    let log_file = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .append(append)
        .truncate(!append)
        .open(log)
        .map_err(FileError::to("cannot create", log))?;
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
    let mut child = cmd.spawn().map_err(|error| LaunchError::Spawn { name: name.to_string(), error })?;
    let stdout = child.stdout.take().expect("piped");
    let tx = tx.clone();
    let who = name.to_string();
    std::thread::spawn(move || {
        let mut r = BufReader::new(stdout);
        loop {
            match protocol::read_frame::<_, FromChild>(&mut r) {
                Ok(Some(FromChild::Ready)) => {
                    let _ = tx.send(Event::Ready(idx, generation));
                }
                Ok(Some(FromChild::Armed)) => {
                    let _ = tx.send(Event::Armed(idx));
                }
                Ok(Some(FromChild::Event(line))) => {
                    let _ = tx.send(Event::Fault(idx, line));
                }
                Ok(Some(FromChild::Peer(news))) => {
                    let _ = tx.send(Event::Peer(news));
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

/// Prints a fault event child `name` reported as it happened (stderr, like the launcher's own
/// notices; the event reaches `events.json` through the child's statistics).
pub(super) fn print_fault(name: &str, line: &str) {
    eprintln!("swarm: {name}: event  {line}");
}

/// Tells the world (its stdin) about an agent; a world that is gone does not mind.
pub(super) fn tell_world(procs: &mut [Proc], c: &Control) {
    tell(procs, Role::World, c)
}

/// Tells a split run's bridge (its stdin), which tells the other host; a bridge that is gone
/// does not mind.
pub(super) fn tell_bridge(procs: &mut [Proc], c: &Control) {
    tell(procs, Role::Bridge, c)
}

fn tell(procs: &mut [Proc], role: Role, c: &Control) {
    if let Some(w) = procs.iter_mut().find(|p| p.role == role && p.status.is_none()) {
        if let Some(s) = w.stdin.as_mut() {
            let _ = protocol::write_frame(s, c);
        }
    }
}

/// Sends a child the common start time, an agent its input publishers (`inputs`) first (the
/// pipe stays open: a child sees EOF only if the launcher dies).
pub(super) fn send_start(s: &mut ChildStdin, inputs: Option<InputPids>, t0: u64) -> std::io::Result<()> {
    if let Some(p) = inputs {
        protocol::write_frame(s, &Control::InputPublishers(p))?;
    }
    protocol::write_frame(s, &Control::Start { t0_ns: t0 })
}

/// Tells a running child that the launcher stops it (then closes its stdin), so that it knows
/// the launcher is not gone.
pub(super) fn send_stop(mut s: ChildStdin) {
    let _ = protocol::write_frame(&mut s, &Control::Stop);
}
