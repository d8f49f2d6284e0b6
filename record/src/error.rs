//! [`RecordError`]: writing or reading a recording failed.

use std::path::PathBuf;

use swarm_runtime::wire::schema::DecodeError;

use swarm_runtime::report::FileError;

/// Writing or reading an MCAP recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The MCAP writer failed while `what` (`writing a message`, `finishing the MCAP file`, …).
    #[error("{what}: {error}")]
    Mcap { what: &'static str, error: mcap::McapError },
    /// The recorder has no channel for this topic (robot index out of range).
    #[error("no channel for {0}")]
    NoChannel(String),
    #[error(transparent)]
    File(#[from] FileError),
    /// The file does not parse as MCAP.
    #[error("{} is not a readable MCAP file: {error}", path.display())]
    NotMcap { path: PathBuf, error: mcap::McapError },
    /// A buffer does not parse as MCAP.
    #[error("not a readable MCAP file: {0}")]
    NotMcapBuffer(mcap::McapError),
    /// The recorder did not finish the file.
    #[error("{} has no summary section (the recorder did not finish it; was it killed?)", path.display())]
    NoSummary { path: PathBuf },
    /// A truth sample's wire form that does not decode (its robot count is wrong).
    #[error("a truth sample's wire form does not decode as {}", swarm_runtime::wire::schema::TRUTH.name)]
    BadTruth,
    /// A channel of a robot the recording cannot have (index ≥ its robot count or the cap).
    #[error("{}channel {topic}: robot index out of range: the recording has {robots} robot(s) (0..{}); the file is damaged or not a swarm recording", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default(), robots.saturating_sub(1))]
    RobotIndex { path: Option<PathBuf>, topic: String, robots: usize },
    /// A recording whose metadata gives a robot count no run can have.
    #[error("{}: the metadata says {robots} robots, but a run has at most {max}; the file is damaged or not a swarm recording", path.display())]
    RobotCount { path: PathBuf, robots: String, max: usize },
    /// A channel that is no topic of the contract.
    #[error("{}unknown channel {topic}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    UnknownChannel { path: Option<PathBuf>, topic: String },
    /// A message whose bytes are not its topic's type.
    #[error("{}: a message on {topic} does not decode as {def}", path.display())]
    Undecodable { path: PathBuf, topic: String, def: &'static str },
    /// A channel whose schema is not its topic's.
    #[error("channel {topic} has schema {schema} ({encoding}), expected {expected}")]
    WrongSchema { topic: String, schema: String, encoding: String, expected: &'static str },
    /// A message that does not decode through its schema's definition.
    #[error("{topic}: {error}")]
    Decode { topic: String, error: DecodeError },
}

/// `swarm export` failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The run has no `record.mcap`.
    #[error("{} has no recording ({} missing; was the run made with --no-record?)", run_dir.display(), path.display())]
    NoRecording { run_dir: PathBuf, path: PathBuf },
    #[error(transparent)]
    File(#[from] FileError),
    #[error(transparent)]
    Record(#[from] RecordError),
}
