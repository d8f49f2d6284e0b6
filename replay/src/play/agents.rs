//! `swarm play --agents`: today's `robot_agent` processes against the replayed inputs, started
//! the way the launcher starts them (`swarm_runtime::protocol`: the child arguments, `Ready` on
//! its stdout, then `InputPublishers` — this player's process for both input streams — and
//! `Start` on its stdin; `Stop` at the end), each in its own process group, dying with the
//! player, its stderr in `<out>/logs/robot_agent-<i>.log`.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

use swarm_runtime::protocol::{self, FromChild, InputPids, ToChild};

use super::PlayError;

/// How long an agent may take to report ready.
const READY_TIMEOUT: Duration = Duration::from_secs(60);
/// How long a stopped agent may take to exit before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(5);

/// One agent process.
pub struct AgentProc {
    pub robot: usize,
    child: Child,
    stdin: Option<ChildStdin>,
    ready: std::sync::mpsc::Receiver<bool>,
}

/// Starts robot `robot`'s agent from `bin_dir` on `scenario` in `domain`, in `mode`
/// (`lockstep`, `realtime`), writing into `run_dir`.
pub fn spawn(
    bin_dir: &Path,
    scenario: &Path,
    domain: &str,
    run_dir: &Path,
    robot: usize,
    mode: &str,
) -> Result<AgentProc, PlayError> {
    let bin = bin_dir.join("robot_agent");
    let logs = run_dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| PlayError::File { path: logs.clone(), error: e.to_string() })?;
    let log_path = logs.join(format!("robot_agent-{robot}.log"));
    let log = std::fs::File::create(&log_path)
        .map_err(|e| PlayError::File { path: log_path.clone(), error: e.to_string() })?;
    let mut cmd = Command::new(&bin);
    cmd.arg("--robot")
        .arg(robot.to_string())
        .arg("--scenario")
        .arg(scenario)
        .arg("--domain")
        .arg(domain)
        .arg("--mode")
        .arg(mode)
        .arg("--run-dir")
        .arg(run_dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log));
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            // own process group (a terminal's Ctrl-C reaches the player only), dying with it
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn().map_err(|e| PlayError::Spawn { bin: bin.clone(), error: e.to_string() })?;
    let stdout = child.stdout.take().expect("piped");
    let (tx, ready) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut r = std::io::BufReader::new(stdout);
        let mut said = false;
        // Ready, then the agent's live events (printed by the player), until its stdout closes
        while let Ok(Some(m)) = protocol::read_frame::<_, FromChild>(&mut r) {
            match m {
                FromChild::Ready if !said => {
                    said = true;
                    let _ = tx.send(true);
                }
                FromChild::Event(line) => eprintln!("swarm: robot_agent-{robot}: event  {line}"),
                _ => {}
            }
        }
        let _ = tx.send(false);
    });
    let stdin = child.stdin.take();
    Ok(AgentProc { robot, child, stdin, ready })
}

impl AgentProc {
    /// Waits for its `Ready`; an agent that ends or takes too long first is an error naming
    /// its log.
    pub fn wait_ready(&mut self, run_dir: &Path) -> Result<(), PlayError> {
        let t = Instant::now();
        loop {
            match self.ready.recv_timeout(Duration::from_millis(100)) {
                Ok(true) => return Ok(()),
                Ok(false) | Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
                Err(_) if t.elapsed() > READY_TIMEOUT => break,
                Err(_) => {}
            }
        }
        Err(PlayError::Agent { robot: self.robot, what: "did not report ready".into(), log: self.log(run_dir) })
    }

    /// Sends it this process as the publisher of both its inputs, and the start.
    pub fn start(&mut self, t0_ns: u64) -> Result<(), PlayError> {
        let me = Some(std::process::id());
        let s = self.stdin.as_mut().expect("open until the stop");
        protocol::write_frame(s, &ToChild::InputPublishers(InputPids { odometry: me, neighbors: me }))
            .and_then(|_| protocol::write_frame(s, &ToChild::Start { t0_ns }))
            .map_err(|e| PlayError::Agent { robot: self.robot, what: format!("cannot be started: {e}"), log: None })
    }

    /// How it ended, if it did.
    pub fn ended(&mut self) -> Option<String> {
        use std::os::unix::process::ExitStatusExt;
        let st = self.child.try_wait().ok().flatten()?;
        Some(match (st.code(), st.signal()) {
            (Some(c), _) => format!("exited with status {c}"),
            (_, Some(s)) => format!("was killed by signal {s}"),
            _ => "ended".into(),
        })
    }

    fn log(&self, run_dir: &Path) -> Option<PathBuf> {
        Some(run_dir.join("logs").join(format!("robot_agent-{}.log", self.robot)))
    }

    /// Tells it to stop (it writes its statistics and exits); kills it after the grace time.
    pub fn stop(mut self) -> Option<String> {
        if let Some(mut s) = self.stdin.take() {
            let _ = protocol::write_frame(&mut s, &ToChild::Stop);
        }
        let t = Instant::now();
        while t.elapsed() < STOP_GRACE {
            if let Some(how) = self.ended() {
                return (how != "exited with status 0").then_some(how);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        Some(format!("did not stop within {STOP_GRACE:?} and was killed"))
    }
}
