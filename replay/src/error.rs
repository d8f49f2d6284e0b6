//! [`ReplayError`]: a recording that cannot be replayed or compared, or a replay that failed.

use std::path::PathBuf;

/// Why a recording is unusable, or a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Neither a directory nor a file.
    #[error("{} does not exist (give a run directory or its record.mcap)", .0.display())]
    Missing(PathBuf),
    /// A run directory without its recording.
    #[error("{} has no recording ({} missing; was the run made with --no-record?)", run_dir.display(), file.display())]
    NoRecording { run_dir: PathBuf, file: PathBuf },
    /// The file does not read as a recording (not MCAP, cut, damaged, a crafted index).
    #[error("{} is unusable: {error}", path.display())]
    Unreadable { path: PathBuf, error: String },
    /// A recording repaired after its recorder died.
    #[error("{} is an incomplete recording: {why}", path.display())]
    Incomplete { path: PathBuf, why: String },
    /// A rosbag2 directory that cannot be played.
    #[error("rosbag2 {}: {why}", dir.display())]
    Bag { dir: PathBuf, why: String },
    /// An MCAP file without the swarm's run metadata.
    #[error("{} is not a swarm recording (it has no `swarm` metadata record)", .0.display())]
    NotSwarm(PathBuf),
}
