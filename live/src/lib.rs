//! Watching a run while it goes: the terminal status line ([`progress`]), children's log lines
//! prefixed by process name (`--verbose`, [`logs`]), and the live pictures (Foxglove,
//! [`foxglove`]; the browser view uses [`frame`] too), all fed by one [`Session`] thread beside
//! the launcher. The session only reads the run directory and subscribes to the run's topics
//! ([`tap`]); the world never waits for it.

pub mod dirs;
pub mod foxglove;
pub mod logs;
pub mod monitor;
pub mod progress;
pub mod tap;
mod term;
pub mod view;

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use swarm_runtime::ipc::{self, unix_ns_at};
use swarm_runtime::model::scenario::Prepared;

use self::foxglove::FoxgloveLive;
use self::progress::{EventFeed, Progress, StatusLine};
use self::tap::Tap;
use swarm_record::view::frame::Frame;
use swarm_record::view::scene::SceneBase;

/// What a session shows.
#[derive(Debug, Clone, Default)]
pub struct LiveOptions {
    /// The refreshing status line and fault events on stdout (a terminal, no `--json`).
    pub status: bool,
    /// Children's log lines on stderr, prefixed by process name.
    pub verbose: bool,
    /// Serve the Foxglove WebSocket protocol here.
    pub foxglove: Option<SocketAddr>,
    /// Follow the run's truth so that [`Session::finish`] returns the last frame.
    pub last_frame: bool,
}

impl LiveOptions {
    /// The status line only when stdout is a terminal and the output is not JSON.
    pub fn for_terminal(json: bool, verbose: bool, foxglove: Option<SocketAddr>) -> Self {
        LiveOptions { status: !json && progress::stdout_is_terminal(), verbose, foxglove, last_frame: true }
    }

    fn idle(&self) -> bool {
        !self.status && !self.verbose && self.foxglove.is_none() && !self.last_frame
    }
}

/// A live session beside one launch; [`Session::finish`] ends it.
pub struct Session {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<Option<Frame>>>,
    /// Lines to print above the status line ([`Session::print_above`]), for its thread.
    above: Arc<Mutex<Vec<String>>>,
}

/// How often the status line is redrawn and the pictures sent.
const STATUS_EVERY: Duration = Duration::from_millis(250);
const FRAME_EVERY: Duration = Duration::from_millis(40);

struct Worker {
    run_dir: PathBuf,
    domain: String,
    robots: usize,
    r_s: f64,
    opts: LiveOptions,
    fox: Option<FoxgloveLive>,
    progress: Progress,
    events: EventFeed,
    line: StatusLine,
    /// Lines the session's owner printed ([`Session::print_above`]).
    above: Arc<Mutex<Vec<String>>>,
    logs: logs::LogTail,
    t0: Option<u64>,
    /// Unix ns of the start time t0: a sample at simulated time t is logged at anchor + t.
    anchor_ns: u64,
    tap_done: bool,
    last: Option<Frame>,
    /// When the session started (Unix s): an older `run.json` is not this run's.
    since_unix_s: u64,
}

impl Session {
    /// Starts watching the run of `prep` in `run_dir` / `domain` (the Foxglove server binds now,
    /// so a taken address fails before the run starts).
    pub fn start(prep: &Prepared, run_dir: PathBuf, domain: &str, opts: LiveOptions) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let above = Arc::new(Mutex::new(Vec::new()));
        if opts.idle() {
            return Ok(Session { stop, handle: None, above });
        }
        let sc = &prep.scenario;
        let fox = match opts.foxglove {
            Some(addr) => {
                let f = FoxgloveLive::start(addr, SceneBase::new(&prep.tube, sc.controller.r_s), sc.robots)?;
                eprintln!("swarm: Foxglove live view on ws://{}:{} (open it in Foxglove: Open connection → Foxglove WebSocket)", addr.ip(), f.port());
                Some(f)
            }
            None => None,
        };
        let mut w = Worker {
            logs: logs::LogTail::new(run_dir.join("logs")),
            run_dir,
            domain: domain.to_string(),
            robots: sc.robots,
            r_s: sc.controller.r_s,
            progress: Progress { duration_s: sc.duration_s, robots: sc.robots, ..Default::default() },
            opts,
            fox,
            events: EventFeed::default(),
            line: StatusLine::default(),
            above: above.clone(),
            t0: None,
            anchor_ns: 0,
            tap_done: false,
            last: None,
            since_unix_s: unix_ns_at(ipc::monotonic_ns()) / 1_000_000_000,
        };
        let s = stop.clone();
        let handle = std::thread::Builder::new().name("swarm-live".into()).spawn(move || w.run(&s))?;
        Ok(Session { stop, handle: Some(handle), above })
    }

    /// Prints `text` on stdout above the status line (at once without one), so that the line
    /// and the caller's output do not overwrite each other.
    pub fn print_above(&self, text: &str) {
        let Some(h) = &self.handle else {
            println!("{text}");
            return;
        };
        self.above.lock().unwrap_or_else(|e| e.into_inner()).push(text.to_string());
        h.thread().unpark();
    }

    /// Ends the session (the status line stays on the terminal as it last was); the last
    /// frame of the run it saw.
    pub fn finish(mut self) -> Option<Frame> {
        self.stop.store(true, Ordering::SeqCst);
        let h = self.handle.take()?;
        h.thread().unpark();
        h.join().ok().flatten()
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

impl Worker {
    fn run(&mut self, stop: &AtomicBool) -> Option<Frame> {
        let mut next_status = Instant::now();
        // the tap's iceoryx2 ports belong to this thread
        let mut tap = None;
        while !stop.load(Ordering::SeqCst) {
            self.print_above();
            self.poll_tap(&mut tap);
            if self.opts.verbose {
                self.print_logs();
            }
            if self.opts.status && Instant::now() >= next_status {
                next_status += STATUS_EVERY;
                self.status();
            }
            std::thread::park_timeout(FRAME_EVERY); // `finish` unparks it
        }
        if self.opts.verbose {
            self.print_logs();
        }
        drop(tap);
        self.print_above();
        if self.opts.status {
            self.status();
            self.line.finish();
        }
        if let Some(f) = self.fox.take() {
            f.stop();
        }
        self.last.take()
    }

    /// Joins the run's topics once it started; sends the newest frame; leaves with the world.
    fn poll_tap(&mut self, slot: &mut Option<Tap>) {
        if self.tap_done {
            return;
        }
        if self.t0.is_none() {
            self.t0 = tap::start_time(&self.run_dir, self.since_unix_s);
            let Some(t0) = self.t0 else { return };
            self.anchor_ns = unix_ns_at(t0);
        }
        if slot.is_none() {
            let robots = if self.fox.is_some() { self.robots } else { 0 };
            match Tap::open(&self.domain, robots) {
                Ok(t) => *slot = Some(t),
                Err(e) => {
                    tracing::debug!("live view: not yet in the domain: {e:#}");
                    return;
                }
            }
        }
        let tap = slot.as_mut().expect("opened");
        match tap.next(Duration::ZERO, self.r_s) {
            Ok(Some(frame)) => {
                if let Some(f) = &self.fox {
                    f.log(&frame, self.anchor_ns + (frame.t_s * 1e9) as u64);
                }
                self.last = Some(frame);
            }
            Ok(None) => {}
            Err(e) => tracing::warn!("live view: {e:#}"),
        }
        self.progress.recorder_lost = tap.recorder_lost().or(self.progress.recorder_lost);
        if tap.world_left() {
            *slot = None;
            self.tap_done = true;
        }
    }

    /// The owner's lines ([`Session::print_above`]) above the status line.
    fn print_above(&mut self) {
        let lines = std::mem::take(&mut *self.above.lock().unwrap_or_else(|e| e.into_inner()));
        for l in lines {
            self.line.print_above(&l);
        }
    }

    fn status(&mut self) {
        if let Some(world) = self.progress.update_from(&self.run_dir) {
            for e in self.events.fresh(&world.events) {
                self.line.print_above(&format!("  event  {e}"));
            }
        }
        self.line.draw(&self.progress.line());
    }

    /// The children's new log lines on stderr, the status line out of their way.
    fn print_logs(&mut self) {
        let lines = self.logs.fresh();
        if lines.is_empty() {
            return;
        }
        self.line.suspend(|| {
            let mut err = std::io::stderr().lock();
            for (name, l) in lines {
                let _ = writeln!(err, "[{name}] {l}");
            }
        });
    }
}

/// Logging of the `swarm` process through `tracing`, on stderr, at the level `RUST_LOG` says
/// (`RUST_LOG=info`, `RUST_LOG=swarm_live=debug`; default: warnings), one line per event with
/// control characters escaped and at most 20 a second (a Foxglove
/// client's text is logged through here).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(false)
        .with_writer(term::SafeStderr::default)
        .try_init();
}
