//! `run.json`: what a run is doing or how it ended.

use std::path::Path;

use serde::{Deserialize, Serialize};
use swarm_runtime::report;

use super::LaunchError;
use swarm_runtime::report::FileError;

/// `run.json`: what the run is doing or how it ended, written whenever that changes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// `starting`, `running`, `finished`, `interrupted`, `failed: <reason>`, or `abandoned` (set by
    /// the next run in the domain when this run's launcher was killed).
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
    pub fn read(dir: &Path) -> Result<Self, LaunchError> {
        let p = dir.join("run.json");
        let text = std::fs::read_to_string(&p).map_err(FileError::to("cannot read", &p))?;
        serde_json::from_str(&text).map_err(|error| LaunchError::BadJson { verb: "parse", path: p, error })
    }

    /// Writes `<dir>/run.json` atomically; on a full disk (no room for the temporary copy) it is
    /// written over the old one instead ([`Self::write_in_place`]), so that it never stays
    /// `running`.
    pub(super) fn write(&self, dir: &Path) {
        let path = dir.join("run.json");
        let r = report::write_atomic(&path, self.to_json().as_bytes()).or_else(|e| {
            if e.raw_os_error() == Some(libc::ENOSPC) || e.kind() == std::io::ErrorKind::StorageFull {
                self.write_in_place(&path)
            } else {
                Err(e)
            }
        });
        if let Err(e) = r {
            eprintln!("swarm: warning: cannot write {}: {e}", path.display());
        }
    }

    fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("run record serialises")
    }

    /// Overwrites `path` with this record if it fits in the space the old one takes (else
    /// without the full error and the children, the status says how the run ended).
    fn write_in_place(&self, path: &Path) -> std::io::Result<()> {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(path)?;
        let room = m.len().max(m.blocks() * 512);
        let short = RunRecord { error: None, children: Vec::new(), ..self.clone() };
        match [self.to_json(), short.to_json()].into_iter().find(|t| t.len() as u64 <= room) {
            Some(text) => std::fs::write(path, text),
            None => Err(std::io::Error::from_raw_os_error(libc::ENOSPC)),
        }
    }
}
