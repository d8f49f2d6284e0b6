//! Opening a recording to replay or compare: a run directory (its `record.mcap`, with the run's
//! `summary.json` and `latency.json` beside it) or an MCAP file, read through
//! [`swarm_record::Recording`] (which bounds every robot index and count against the file's
//! metadata before it allocates), and refused with the reason when it cannot be trusted whole:
//! not MCAP, cut (no summary section), damaged (a chunk that does not decode), or repaired after
//! its recorder died (the `recorder` metadata says `incomplete`). A rosbag2 directory is read by
//! [`crate::rosbag2`] when the run's scenario is given.

use std::path::{Path, PathBuf};

use swarm_record::{Recording, RECORD_FILE};
use swarm_runtime::model::scenario::Scenario;

use crate::ReplayError;

/// A recording opened for replay or comparison.
#[derive(Debug)]
pub struct Source {
    /// The MCAP file.
    pub path: PathBuf,
    /// The run directory, when a directory was given (its summary and latency files).
    pub run_dir: Option<PathBuf>,
    pub rec: Recording,
}

impl Source {
    /// Opens `path` (a run directory or an MCAP file); see the module documentation for what
    /// is refused.
    pub fn open(path: &Path) -> Result<Self, ReplayError> {
        Self::open_with(path, None)
    }

    /// Like [`Source::open`], and a rosbag2 directory ([`crate::rosbag2`]) of a run of `bag_scenario`
    /// (a bag carries no scenario: without one it is refused, saying so).
    pub fn open_with(path: &Path, bag_scenario: Option<&Scenario>) -> Result<Self, ReplayError> {
        if crate::rosbag2::is_bag(path) {
            let Some(sc) = bag_scenario else {
                return Err(ReplayError::Bag {
                    dir: path.to_path_buf(),
                    why: "a bag carries no scenario: give the run's (--scenario FILE|NAME) to read it".into(),
                });
            };
            let rec = crate::rosbag2::read(path, sc)?;
            return Ok(Source { path: path.to_path_buf(), run_dir: None, rec });
        }
        let (file, run_dir) = if path.is_dir() {
            let f = path.join(RECORD_FILE);
            if !f.is_file() {
                return Err(ReplayError::NoRecording { run_dir: path.to_path_buf(), file: f });
            }
            (f, Some(path.to_path_buf()))
        } else if path.is_file() {
            (path.to_path_buf(), None)
        } else {
            return Err(ReplayError::Missing(path.to_path_buf()));
        };
        let rec = Recording::read(&file, |_, _| {})
            .map_err(|error| ReplayError::Unreadable { path: file.clone(), error: error.to_string() })?;
        if let Some(why) = incomplete(&rec) {
            return Err(ReplayError::Incomplete { path: file, why });
        }
        if rec.metadata.get("swarm").is_none() {
            return Err(ReplayError::NotSwarm(file));
        }
        Ok(Source { path: file, run_dir, rec })
    }

    /// `paper-sim, lockstep, 6 robots`: what the `swarm` metadata says about the run.
    pub fn describe(&self) -> String {
        let m = self.rec.metadata.get("swarm");
        let get = |k: &str| m.and_then(|m| m.get(k)).map(String::as_str).unwrap_or("?");
        format!("{}, {} mode, {} robots", get("scenario"), get("mode"), self.rec.robots())
    }

    /// The mode the run was recorded in (`lockstep`, `realtime`), from the metadata.
    pub fn mode(&self) -> Option<&str> {
        self.rec.metadata.get("swarm").and_then(|m| m.get("mode")).map(String::as_str)
    }
}

/// Why a recording is incomplete (the launcher finished it from what a dead recorder had
/// written, [`swarm_record::repair`]), if it is.
fn incomplete(rec: &Recording) -> Option<String> {
    let r = rec.metadata.get("recorder")?;
    if r.get("incomplete").map(String::as_str) != Some("true") {
        return None;
    }
    let ended = r.get("ended").map(String::as_str).unwrap_or("the recorder did not finish it");
    let kept = r.get("messages").map(String::as_str).unwrap_or("?");
    Some(format!("it was repaired after its recorder ended ({ended}); it holds {kept} messages up to then"))
}
