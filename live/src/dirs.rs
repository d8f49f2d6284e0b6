//! The status line of a command that launches several runs one after the other (`swarm bench`):
//! it follows whichever run directory under a parent is going, from its files alone.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use swarm_runtime::model::scenario::Scenario;

use super::progress::{EventFeed, Progress, StatusLine};
use swarm_launch::RunRecord;

/// Follows the running run directory under a parent; [`DirWatch::finish`] ends it.
pub struct DirWatch {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

/// The directory under `parent` whose run.json says `running`, the newest if several.
fn running_dir(parent: &Path) -> Option<PathBuf> {
    let mut best: Option<(u64, PathBuf)> = None;
    for e in std::fs::read_dir(parent).ok()?.flatten() {
        let Ok(text) = std::fs::read_to_string(e.path().join("run.json")) else { continue };
        let Ok(rec) = serde_json::from_str::<RunRecord>(&text) else { continue };
        if rec.status == "running" && best.as_ref().is_none_or(|(t, _)| rec.started_unix_s >= *t) {
            best = Some((rec.started_unix_s, e.path()));
        }
    }
    best.map(|(_, p)| p)
}

impl DirWatch {
    /// Starts following `parent` (only when `on`: a terminal, no JSON).
    pub fn start(parent: PathBuf, on: bool) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let handle = on.then(|| std::thread::spawn(move || watch(&parent, &s)));
        DirWatch { stop, handle }
    }

    /// Ends the line.
    pub fn finish(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn watch(parent: &Path, stop: &AtomicBool) {
    let mut line = StatusLine::default();
    let mut events = EventFeed::default();
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(250));
        let Some(dir) = running_dir(parent) else { continue };
        let Ok(sc) = Scenario::load(&dir.join("scenario.toml").to_string_lossy()) else { continue };
        let mut p = Progress { duration_s: sc.duration_s, robots: sc.robots, ..Default::default() };
        if let Some(world) = p.update_from(&dir) {
            for e in events.fresh(&world.events) {
                line.print_above(&format!("  event  {e}"));
            }
        }
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        line.draw(&format!("{name} · {}", p.line()));
    }
    line.finish();
}
