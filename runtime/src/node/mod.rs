//! The launcher ↔ child protocol shared by `swarm run` and the process binaries.
//!
//! A child creates its node and every port it needs, then prints the line `ready` on stdout.
//! Once every child is ready the launcher writes `start <t0_ns>` (CLOCK_MONOTONIC) to each
//! child's stdin; every loop then starts on that common start time. End of stdin before the
//! start line means the launcher is gone: the child exits. During the run the launcher stops a
//! child with SIGTERM; the child finishes its loop, writes its statistics and exits 0.
//!
//! After the start line the launcher may write [`Control`] lines (an agent died or was
//! restarted); a child reads them with [`ControlInbox`], which also turns the end of stdin
//! (the launcher is gone) into a stop request.

use std::io::{BufRead, Write};

use serde::{Deserialize, Serialize};

pub mod latency;

use crate::faults::{FaultCounters, FaultEvent};

/// Tells the launcher this process is connected and waiting for the start time.
pub fn announce_ready() -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()
}

/// Blocks until the launcher sends the start time (CLOCK_MONOTONIC ns).
pub fn wait_start() -> Result<u64, String> {
    let mut line = String::new();
    let n = std::io::stdin().lock().read_line(&mut line).map_err(|e| format!("reading the start line: {e}"))?;
    if n == 0 {
        return Err("the launcher closed stdin before the start (launcher gone?)".into());
    }
    if Control::parse(&line) == Ok(Control::Stop) {
        return Err("the launcher stopped the run before the start".into());
    }
    parse_start(&line)
}

/// Parses `start <t0_ns>`.
pub fn parse_start(line: &str) -> Result<u64, String> {
    let mut it = line.split_whitespace();
    match (it.next(), it.next().map(str::parse::<u64>), it.next()) {
        (Some("start"), Some(Ok(t0)), None) => Ok(t0),
        _ => Err(format!("expected `start <t0_ns>` from the launcher, got {:?}", line.trim_end())),
    }
}

/// CPU time this process used so far: (user, system) seconds.
pub fn cpu_times() -> (f64, f64) {
    // SAFETY: getrusage only writes into the struct we pass.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (tv(ru.ru_utime), tv(ru.ru_stime))
}

/// CPU seconds (user + system) this process used since `start` (a [`cpu_times`] reading).
pub fn cpu_since(start: (f64, f64)) -> f64 {
    let (u, s) = cpu_times();
    (u - start.0) + (s - start.1)
}

/// Peak resident set size of this process (KiB).
pub fn max_rss_kib() -> u64 {
    // SAFETY: as above.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    ru.ru_maxrss as u64
}

/// Loop timing statistics of one process, written to `stats/<name>.json` in the run directory.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessStats {
    /// `world`, `relative_sensor` or `robot_agent-<i>`.
    pub name: String,
    /// Loop iterations run (physics steps, sensed samples, control ticks).
    pub loops: u64,
    /// Wake-ups later than one period after their scheduled time.
    pub deadline_misses: u64,
    /// Loop iterations that started after their scheduled time by more than 10 % of the period.
    pub late: u64,
    /// Mean and maximum wake-up jitter (actual − scheduled wake) in µs.
    pub jitter_mean_us: f64,
    pub jitter_max_us: f64,
    /// Messages published and received.
    pub published: u64,
    pub received: u64,
    /// CPU time used (s) and wall time of the loop (s).
    pub cpu_user_s: f64,
    pub cpu_sys_s: f64,
    pub wall_s: f64,
    /// Peak resident memory (KiB).
    pub max_rss_kib: u64,
    /// Free-form counters specific to the process.
    #[serde(default)]
    pub extra: std::collections::BTreeMap<String, f64>,
    /// Fault counters of this process (omitted when all are 0).
    #[serde(default, skip_serializing_if = "FaultCounters::is_zero")]
    pub faults: FaultCounters,
    /// Fault events this process saw (omitted when none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<FaultEvent>,
}

impl ProcessStats {
    /// Fills in CPU and memory figures now.
    pub fn finish(&mut self, wall_s: f64) {
        let (u, s) = cpu_times();
        self.cpu_user_s = u;
        self.cpu_sys_s = s;
        self.wall_s = wall_s;
        self.max_rss_kib = max_rss_kib();
    }

    /// Writes the statistics as JSON to `path` (directories created), atomically.
    pub fn write(&self, path: &std::path::Path) -> std::io::Result<()> {
        write_atomic(path, self.to_json().as_bytes())
    }

    /// The statistics as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("stats serialise")
    }
}

/// Writes `bytes` to `path` atomically (a temporary file in the same directory, then rename):
/// a reader never sees a half-written file, even if the writer is killed. Creates the parent.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(d) = path.parent() {
        if !d.as_os_str().is_empty() {
            std::fs::create_dir_all(d)?;
        }
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".tmp{}", std::process::id()));
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Writes files on a background thread, so a realtime loop can save snapshots without blocking
/// on the file system. Each write is atomic ([`write_atomic`]); of several writes to one path
/// queued meanwhile only the newest is written. The caller serialises into a buffer kept per
/// path, and the buffers only change hands between the threads, so in the steady state nothing
/// is allocated on one thread and freed on the other (which makes glibc's per-thread caches
/// grow the resident memory of a long run).
pub struct FileWriter {
    shared: std::sync::Arc<(std::sync::Mutex<WriterSlots>, std::sync::Condvar)>,
    thread: Option<std::thread::JoinHandle<()>>,
}

#[derive(Default)]
struct WriterSlots {
    slots: Vec<(std::path::PathBuf, Vec<u8>, bool)>,
    closed: bool,
}

impl FileWriter {
    /// Starts the writer thread.
    pub fn spawn() -> Self {
        let shared = std::sync::Arc::new((std::sync::Mutex::new(WriterSlots::default()), std::sync::Condvar::new()));
        let theirs = shared.clone();
        let thread = std::thread::Builder::new()
            .name("file-writer".into())
            .spawn(move || {
                let (lock, cv) = &*theirs;
                let mut local: Vec<u8> = Vec::new();
                let mut path = std::path::PathBuf::new();
                loop {
                    {
                        let Ok(mut g) = lock.lock() else { return };
                        loop {
                            if let Some(slot) = g.slots.iter_mut().find(|s| s.2) {
                                std::mem::swap(&mut slot.1, &mut local);
                                slot.2 = false;
                                path.clone_from(&slot.0);
                                break;
                            }
                            if g.closed {
                                return;
                            }
                            g = match cv.wait(g) {
                                Ok(g) => g,
                                Err(_) => return,
                            };
                        }
                    }
                    if let Err(e) = write_atomic(&path, &local) {
                        eprintln!("warning: cannot write {}: {e}", path.display());
                    }
                }
            })
            .ok();
        Self { shared, thread }
    }

    /// Queues `value` as pretty JSON for `path` (serialised now, written in the background).
    pub fn write_json<T: Serialize>(&self, path: &std::path::Path, value: &T) {
        let (lock, cv) = &*self.shared;
        let Ok(mut g) = lock.lock() else { return };
        let k = match g.slots.iter().position(|s| s.0 == path) {
            Some(k) => k,
            None => {
                g.slots.push((path.to_path_buf(), Vec::new(), false));
                g.slots.len() - 1
            }
        };
        let slot = &mut g.slots[k];
        slot.1.clear();
        if serde_json::to_writer_pretty(&mut slot.1, value).is_ok() {
            slot.2 = true;
            cv.notify_one();
        }
    }

    /// Waits until everything queued is written.
    pub fn finish(mut self) {
        {
            let (lock, cv) = &*self.shared;
            if let Ok(mut g) = lock.lock() {
                g.closed = true;
            }
            cv.notify_one();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A message from the launcher to a running child, one line on the child's stdin.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Control {
    /// `agent-died <robot> <how>`: robot's agent process ended (how: e.g. "killed by signal 9").
    AgentDied { robot: usize, how: String },
    /// `agent-restarted <robot>`: a new agent process for the robot is running.
    AgentRestarted { robot: usize },
    /// `stop`: the launcher ends the run (it closes stdin next). Without it, the end of stdin
    /// means the launcher died.
    Stop,
}

impl Control {
    /// The line (without newline).
    pub fn to_line(&self) -> String {
        match self {
            Control::AgentDied { robot, how } => format!("agent-died {robot} {}", how.replace('\n', " ")),
            Control::AgentRestarted { robot } => format!("agent-restarted {robot}"),
            Control::Stop => "stop".into(),
        }
    }

    /// Parses a line written by [`Control::to_line`].
    pub fn parse(line: &str) -> Result<Self, String> {
        let line = line.trim_end();
        let mut it = line.splitn(3, ' ');
        let word = it.next().unwrap_or("");
        let robot = it.next().and_then(|r| r.parse::<usize>().ok());
        match (word, robot) {
            ("agent-died", Some(robot)) => Ok(Control::AgentDied { robot, how: it.next().unwrap_or("").to_string() }),
            ("agent-restarted", Some(robot)) if it.next().is_none() => Ok(Control::AgentRestarted { robot }),
            ("stop", None) if line == "stop" => Ok(Control::Stop),
            _ => Err(format!("unknown control line from the launcher: {line:?}")),
        }
    }
}

/// The child's end of the launcher's control lines: a thread reads stdin after the start line.
/// End of stdin (the launcher stops the run, or it is gone) requests a stop
/// ([`crate::ipc::request_stop`]).
pub struct ControlInbox {
    rx: std::sync::mpsc::Receiver<Control>,
    gone: std::sync::Arc<std::sync::atomic::AtomicBool>,
    announced: std::sync::Arc<std::sync::atomic::AtomicBool>,
    parent: libc::pid_t,
}

impl ControlInbox {
    /// Starts reading stdin. Call after [`ready_and_wait_start`], and only when launched (not
    /// standalone).
    pub fn spawn() -> Self {
        let (tx, rx) = std::sync::mpsc::channel();
        let gone = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = gone.clone();
        let announced = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop_line = announced.clone();
        let _ = std::thread::Builder::new().name("control".into()).spawn(move || {
            let stdin = std::io::stdin();
            let mut line = String::new();
            loop {
                line.clear();
                match stdin.lock().read_line(&mut line) {
                    Ok(0) | Err(_) => {
                        // the end of stdin without a `stop` line: the launcher died
                        flag.store(true, std::sync::atomic::Ordering::SeqCst);
                        crate::ipc::request_stop();
                        return;
                    }
                    Ok(_) if Control::parse(&line) == Ok(Control::Stop) => {
                        stop_line.store(true, std::sync::atomic::Ordering::SeqCst);
                        crate::ipc::request_stop();
                        return;
                    }
                    Ok(_) => match Control::parse(&line) {
                        Ok(c) => {
                            if tx.send(c).is_err() {
                                return;
                            }
                        }
                        Err(e) => eprintln!("warning: {e}"),
                    },
                }
            }
        });
        // SAFETY: getppid has no preconditions.
        Self { rx, gone, announced, parent: unsafe { libc::getppid() } }
    }

    /// After a stop request: was it because the launcher died? True once stdin ended without a
    /// `stop` line or this process was re-parented; false once the `stop` line came. Neither
    /// may be visible yet when the death signal arrives (`PR_SET_PDEATHSIG` fires when the
    /// launcher's *thread* exits, before its other threads, the pipe and the re-parenting), so
    /// this waits up to `wait` for one of them.
    pub fn launcher_gone(&self, wait: std::time::Duration) -> bool {
        use std::sync::atomic::Ordering::SeqCst;
        let deadline = std::time::Instant::now() + wait;
        loop {
            if self.announced.load(SeqCst) {
                return false;
            }
            // SAFETY: as above.
            if self.gone.load(SeqCst) || (unsafe { libc::getppid() }) != self.parent {
                return true;
            }
            if std::time::Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// A control message that is waiting, if any (never blocks).
    pub fn try_recv(&self) -> Option<Control> {
        self.rx.try_recv().ok()
    }
}

/// True if the arguments ask for help (`-h`, `--help`).
pub fn wants_help(args: &[String]) -> bool {
    args.iter().any(|a| a == "-h" || a == "--help")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_line_parses_and_rejects_garbage() {
        assert_eq!(parse_start("start 123\n"), Ok(123));
        assert!(parse_start("start\n").is_err());
        assert!(parse_start("go 1\n").is_err());
        assert!(parse_start("start 1 2\n").is_err());
        assert!(parse_start("start -5").is_err());
    }

    #[test]
    fn control_lines_round_trip_and_reject_garbage() {
        for c in [
            Control::AgentDied { robot: 3, how: "killed by signal 9".into() },
            Control::AgentRestarted { robot: 0 },
            Control::Stop,
        ] {
            assert_eq!(Control::parse(&format!("{}\n", c.to_line())), Ok(c));
        }
        assert!(Control::parse("agent-died x y").is_err());
        assert!(Control::parse("agent-restarted 1 2").is_err());
        assert!(Control::parse("hello").is_err());
    }

    #[test]
    fn atomic_write_replaces_the_file() {
        let d = std::env::temp_dir().join(format!("swarm-atomic-{}", std::process::id()));
        let f = d.join("sub").join("x.json");
        write_atomic(&f, b"one").unwrap();
        write_atomic(&f, b"two").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(f.parent().unwrap()).unwrap().count(), 1, "no temporary file left");
        let w = FileWriter::spawn();
        for k in 0..100 {
            w.write_json(&f, &k);
        }
        w.finish();
        assert_eq!(std::fs::read(&f).unwrap(), b"99");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn cpu_times_are_non_negative() {
        let (u, s) = cpu_times();
        assert!(u >= 0.0 && s >= 0.0);
        assert!(max_rss_kib() > 0);
    }
}

/// Command line of a process binary (world, relative_sensor, robot_agent), as the launcher
/// passes it: `--scenario FILE --domain NAME --mode realtime|lockstep --run-dir DIR [--robot I]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChildArgs {
    /// Resolved scenario TOML (a built-in name works too).
    pub scenario: String,
    /// iceoryx2 domain.
    pub domain: String,
    /// `true` for lockstep, `false` for realtime.
    pub lockstep: bool,
    /// Run directory (statistics go to `<run-dir>/stats/`).
    pub run_dir: std::path::PathBuf,
    /// Robot index (robot_agent only).
    pub robot: Option<usize>,
    /// Start at once instead of waiting for the launcher's `start` line.
    pub standalone: bool,
}

impl ChildArgs {
    /// Usage text for `program`.
    pub fn usage(program: &str, needs_robot: bool) -> String {
        format!(
            "usage: {program}{} --scenario FILE|NAME [--domain NAME] [--mode realtime|lockstep] [--run-dir DIR] [--standalone]",
            if needs_robot { " --robot I" } else { "" }
        )
    }

    /// Parses `args` (without the program name).
    pub fn parse(args: impl IntoIterator<Item = String>, needs_robot: bool) -> Result<Self, String> {
        let mut out = ChildArgs {
            scenario: String::new(),
            domain: "swarm".into(),
            lockstep: false,
            run_dir: std::path::PathBuf::from("."),
            robot: None,
            standalone: false,
        };
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut value = |name: &str| match it.next() {
                Some(v) if !v.starts_with("--") => Ok(v),
                _ => Err(format!("{name} needs a value")),
            };
            match a.as_str() {
                "--scenario" => out.scenario = value("--scenario")?,
                "--domain" => out.domain = value("--domain")?,
                "--run-dir" => out.run_dir = value("--run-dir")?.into(),
                "--mode" => {
                    out.lockstep = match value("--mode")?.as_str() {
                        "lockstep" => true,
                        "realtime" => false,
                        other => return Err(format!("--mode must be realtime or lockstep, got `{other}`")),
                    }
                }
                "--robot" => {
                    let v = value("--robot")?;
                    out.robot = Some(v.parse().map_err(|_| format!("--robot needs a robot index, got `{v}`"))?);
                }
                "--standalone" => out.standalone = true,
                other => return Err(format!("unknown argument `{other}`")),
            }
        }
        if out.scenario.is_empty() {
            return Err("--scenario is required".into());
        }
        if needs_robot && out.robot.is_none() {
            return Err("--robot is required".into());
        }
        Ok(out)
    }

    /// Where this process writes its statistics.
    pub fn stats_path(&self, name: &str) -> std::path::PathBuf {
        self.run_dir.join("stats").join(format!("{name}.json"))
    }
}

/// Announces readiness and waits for the common start time, or starts now when standalone.
pub fn ready_and_wait_start(args: &ChildArgs, now_ns: impl Fn() -> u64) -> Result<u64, String> {
    if args.standalone {
        return Ok(now_ns());
    }
    announce_ready().map_err(|e| format!("cannot tell the launcher we are ready: {e}"))?;
    wait_start()
}

#[cfg(test)]
mod args_tests {
    use super::*;

    fn v(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parses_and_rejects() {
        let a = ChildArgs::parse(v("--scenario x.toml --domain d1 --mode lockstep --robot 3"), true).unwrap();
        assert_eq!((a.domain.as_str(), a.lockstep, a.robot), ("d1", true, Some(3)));
        assert!(ChildArgs::parse(v("--scenario x --robot"), true).unwrap_err().contains("--robot needs a value"));
        assert!(ChildArgs::parse(v("--scenario x"), true).unwrap_err().contains("--robot is required"));
        assert!(ChildArgs::parse(v("--scenario x --mode fast"), false).unwrap_err().contains("realtime or lockstep"));
        assert!(ChildArgs::parse(v("--bogus"), false).unwrap_err().contains("unknown argument"));
        assert!(ChildArgs::parse(v("--robot x --scenario s"), true).unwrap_err().contains("robot index"));
    }
}
