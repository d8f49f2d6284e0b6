//! The browser view (`swarm view [RUN_DIR | --live [DOMAIN]]`): one self-contained web page (embedded in the
//! binary: no build step, no CDN) that draws the tube and the robots moving, replaying a
//! recording or following a running swarm, with a time slider. The server ([`http`], on
//! `hyper`) is plain HTTP, read-only, bounded and loopback by default: `/` the page, `/scene.json` the tube and r_s, `/frames.json?after=T` the
//! frames after simulated time T (and whether there will be more).

mod frames;
mod http;

use std::io::Write;
use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{bail, Context};
use hyper::StatusCode;
use serde_json::json;
use swarm_runtime::model::scenario::{Prepared, Scenario};

use swarm_record::view::frame::Frame;

/// The page.
const PAGE: &str = include_str!("page.html");
/// Most frames in one `/frames.json` answer.
const MAX_FRAMES_PER_ANSWER: usize = 5000;
/// How long `/frames.json` waits for a new frame of a live run before it answers with none.
const LONG_POLL: Duration = Duration::from_secs(1);

/// The frames the page can ask for, growing while a live run goes.
#[derive(Default)]
pub struct Frames {
    pub frames: Mutex<Vec<Frame>>,
    /// No more frames will come.
    pub done: AtomicBool,
}

/// What `swarm view` shows: a finished run's recording, or the run going on in a domain.
#[derive(Debug, Clone)]
pub enum Source {
    /// A run directory (its record.mcap and scenario.toml).
    Replay(PathBuf),
    /// The run going on in `domain`; its scenario by name or file (None: that of the newest run
    /// directory under runs/ going on in the domain).
    Live { domain: String, scenario: Option<String> },
}

/// Serves the page for `source` on `addr` until `stop` is set.
pub fn run(source: &Source, addr: SocketAddr, stop: &'static AtomicBool) -> anyhow::Result<()> {
    let (prep, title, live) = match source {
        Source::Replay(dir) => {
            let sc = Scenario::load(&dir.join("scenario.toml").to_string_lossy())
                .with_context(|| format!("{} is not a run directory with a scenario.toml", dir.display()))?;
            (sc.prepare()?, format!("{} (replay)", dir.display()), None)
        }
        Source::Live { domain, scenario } => {
            let sc = live_scenario(scenario.as_deref(), domain)?;
            (sc.prepare()?, format!("{} · domain {domain} (live)", sc.name), Some(domain.clone()))
        }
    };
    let data = Arc::new(Frames::default());
    match (source, &live) {
        (Source::Replay(dir), _) => {
            *data.frames.lock().expect("not poisoned") = frames::from_recording(dir, &prep)?;
            data.done.store(true, Ordering::SeqCst);
        }
        (_, Some(domain)) => frames::follow(domain.clone(), &prep, data.clone(), stop),
        _ => unreachable!("checked above"),
    }
    let listener = TcpListener::bind(addr).with_context(|| format!("cannot listen on {addr}"))?;
    let addr = listener.local_addr()?;
    println!("swarm view: open http://{addr}/ (Ctrl-C ends)");
    let _ = std::io::stdout().flush();
    let scene = scene_json(&prep, &title, live.is_some());
    serve(listener, Arc::new(scene), data, stop)
}

/// The scenario of the live run in `domain`.
fn live_scenario(name: Option<&str>, domain: &str) -> anyhow::Result<Scenario> {
    if let Some(n) = name {
        return Ok(Scenario::load(n)?);
    }
    let Some(dir) = newest_run_in(Path::new("runs"), domain) else {
        bail!(
            "no run directory under runs/ is running in domain `{domain}`: start one (`swarm run --domain {domain}`), \
             pick the domain with `--live DOMAIN` or SWARM_DOMAIN, or name the run's scenario with --scenario"
        )
    };
    Ok(Scenario::load(&dir.join("scenario.toml").to_string_lossy())?)
}

/// The newest directory under `runs` whose run.json says it is starting or running in `domain`.
fn newest_run_in(runs: &Path, domain: &str) -> Option<PathBuf> {
    let mut best: Option<(u64, PathBuf)> = None;
    for e in std::fs::read_dir(runs).ok()?.flatten() {
        let Ok(text) = std::fs::read_to_string(e.path().join("run.json")) else { continue };
        let Ok(rec) = serde_json::from_str::<swarm_launch::RunRecord>(&text) else { continue };
        let going = rec.status == "running" || rec.status == "starting";
        if going && rec.domain == domain && best.as_ref().is_none_or(|(t, _)| rec.started_unix_s >= *t) {
            best = Some((rec.started_unix_s, e.path()));
        }
    }
    best.map(|(_, p)| p)
}

/// `/scene.json`: the tube's walls and centre line, r_s, the duration.
pub fn scene_json(prep: &Prepared, title: &str, live: bool) -> String {
    let tube = &prep.tube;
    let samples: Vec<_> = tube.samples().collect();
    let step = samples.len().div_ceil(800).max(1);
    let mut walls = [Vec::new(), Vec::new(), Vec::new()];
    for s in samples.iter().step_by(step).chain(samples.last()) {
        let r_t = tube.half_width(s.s);
        for (k, side) in [1.0, -1.0, 0.0].into_iter().enumerate() {
            let p = s.point + s.normal * (side * r_t);
            walls[k].push([p.x, p.y]);
        }
    }
    let sc = &prep.scenario;
    json!({
        "title": title, "live": live, "r_s": sc.controller.r_s, "duration_s": sc.duration_s,
        "robots": sc.robots, "left": walls[0], "right": walls[1], "centre": walls[2],
    })
    .to_string()
}

fn serve(listener: TcpListener, scene: Arc<String>, data: Arc<Frames>, stop: &AtomicBool) -> anyhow::Result<()> {
    http::serve(listener, stop, move |req| match req.path.as_str() {
        "/" | "/index.html" => (StatusCode::OK, "text/html; charset=utf-8", PAGE.to_string()),
        "/scene.json" => (StatusCode::OK, "application/json", scene.to_string()),
        "/frames.json" => {
            let after = after(&req.query);
            wait_for_frame(&data, after);
            (StatusCode::OK, "application/json", frames_json(&data, after))
        }
        path => (StatusCode::NOT_FOUND, "text/plain", format!("no {path} here\n")),
    })
}

/// Long poll: waits up to [`LONG_POLL`] until there is a frame after `after` or no more will come.
fn wait_for_frame(data: &Frames, after: f64) {
    let until = std::time::Instant::now() + LONG_POLL;
    while std::time::Instant::now() < until && !data.done.load(Ordering::SeqCst) {
        if data.frames.lock().expect("not poisoned").last().is_some_and(|f| f.t_s > after) {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn after(query: &str) -> f64 {
    query.split('&').find_map(|kv| kv.strip_prefix("after=")).and_then(|v| v.parse().ok()).unwrap_or(-1.0)
}

/// `/frames.json`: the frames after simulated time `after` (at most [`MAX_FRAMES_PER_ANSWER`])
/// and whether more will come.
pub fn frames_json(data: &Frames, after: f64) -> String {
    let done = data.done.load(Ordering::SeqCst);
    let all = data.frames.lock().expect("not poisoned");
    let start = all.partition_point(|f| f.t_s <= after);
    let end = (start + MAX_FRAMES_PER_ANSWER).min(all.len());
    let frames = &all[start..end];
    json!({ "frames": frames, "done": done && end == all.len() }).to_string()
}
