//! Recording a run to MCAP (`record.mcap` in the run directory) and reading it back.
//!
//! The recorder (`swarm record`, started by `swarm run` like the other children) subscribes to
//! truth and to every robot's odometry, neighbours and command, and writes each sample's bytes
//! into the MCAP chunk: encoding `ros1`, schemas `ros1msg` from
//! [`swarm_runtime::wire::schema`], one channel per service (topic = service name). A message's
//! `log_time` is the run's wall-clock start (Unix ns) plus the sample time (simulated ns since
//! the start), so a viewer's timeline reads as the date of the run; its `publish_time` the
//! publisher's CLOCK_MONOTONIC stamp and its `sequence` the publisher's sequence number. Beside
//! the contract channels, the Foxglove view channels ([`crate::view::channels`]: a
//! `foxglove.SceneUpdate` scene, per-robot plot values) draw in a stock Foxglove layout. A metadata record `swarm` describes the run, the
//! resolved scenario is attached as `scenario.toml`, and a metadata record `recorder` at the end
//! gives what was recorded and lost.
//!
//! Keeping up: every queue it drains is latest-value with safe overflow, so the recorder never
//! blocks a publisher. One thread drains the shared-memory queues (in realtime every
//! [`REALTIME_DRAIN`]; the per-step queues hold 64 ms) into a queue of [`WRITE_QUEUE_S`] of the
//! run's traffic, copying each sample out (a truth sample in its wire form, the valid robots
//! only) and handing them over in batches; a writer thread writes the file (Foxglove view, chunk
//! compression, flushes), in realtime at a lowered CPU priority, so a writer held up by a busy
//! machine or a slow disk does not let the shared-memory queues overflow. In lockstep the world
//! waits for the drain thread's progress reports ([`swarm_runtime::ipc::RecorderGate`]) and a
//! full writer queue holds those back, so that nothing is lost. Gaps in a publisher's sequence
//! numbers are counted as lost and reported.
//!
//! Dying: the recorder ends a chunk and flushes it every [`FLUSH_EVERY`], so that a recorder
//! killed (or out of disk space) leaves a file readable up to then; the run goes on without it,
//! and the launcher finishes the file afterwards ([`repair`]) and says the recording is
//! incomplete. A write error names the file and its cause (`no space left on device writing
//! runs/…/record.mcap`).
//!
//! [`writer`] is the MCAP writer, [`process`] the `swarm record` process, [`reader`] reads a
//! recording back, [`repair`] finishes the file of a recorder that died.

mod error;
pub mod export;
pub mod process;
pub mod reader;
pub mod repair;
pub mod view;
pub mod writer;

use std::time::Duration;

use swarm_runtime::ipc::services;
use swarm_runtime::wire::msg::MAX_ROBOTS;
use swarm_runtime::wire::schema::{self, MsgDef};

pub use error::{ExportError, RecordError};
pub use process::run_recorder;
pub use reader::{for_each_flat, read_file, Recording, TruthSample};
pub use writer::McapRecorder;

/// The recorder's name among the run's processes (its statistics: `stats/recorder.json`).
pub const RECORDER: &str = "recorder";

/// File name of the recording in the run directory.
pub const RECORD_FILE: &str = "record.mcap";
/// How often a realtime recorder drains its queues.
pub const REALTIME_DRAIN: Duration = Duration::from_millis(10);
/// How often the recorder ends its chunk and flushes the file (wall time): what a killed
/// recorder can lose at most.
pub const FLUSH_EVERY: Duration = Duration::from_millis(500);
/// CPU niceness of a realtime recorder's writer thread (it yields to the world, the sensor and
/// the agents; the thread that drains the shared-memory queues keeps the normal priority).
pub const REALTIME_NICE: i32 = 10;
/// How much of the run's traffic (s) the queue between the draining thread and the writer
/// thread holds: a writer held up longer than that (realtime) loses samples, counted as lost.
pub const WRITE_QUEUE_S: f64 = 0.5;

/// Which channel a message belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Topic {
    Truth,
    Odometry(usize),
    Neighbors(usize),
    Command(usize),
}

impl Topic {
    /// The service name (= MCAP topic).
    pub fn name(self) -> String {
        use services::{robot_service_str, RobotTopic};
        match self {
            Topic::Truth => services::TRUTH_SERVICE.to_string(),
            Topic::Odometry(i) => robot_service_str(RobotTopic::Odometry, i),
            Topic::Neighbors(i) => robot_service_str(RobotTopic::Neighbors, i),
            Topic::Command(i) => robot_service_str(RobotTopic::Command, i),
        }
    }

    /// Parses a service name.
    pub fn parse(name: &str) -> Option<Topic> {
        if name == services::TRUTH_SERVICE {
            return Some(Topic::Truth);
        }
        let rest = name.strip_prefix("swarm/robot/")?;
        let (i, kind) = rest.split_once('/')?;
        let i: usize = i.parse().ok().filter(|&i| i < MAX_ROBOTS)?;
        match kind {
            "odometry" => Some(Topic::Odometry(i)),
            "neighbors" => Some(Topic::Neighbors(i)),
            "command" => Some(Topic::Command(i)),
            _ => None,
        }
    }

    /// The schema of its messages.
    pub fn def(self) -> &'static MsgDef {
        match self {
            Topic::Truth => &schema::TRUTH,
            Topic::Odometry(_) => &schema::ODOMETRY,
            Topic::Neighbors(_) => &schema::NEIGHBORS,
            Topic::Command(_) => &schema::COMMAND,
        }
    }
}

/// What the recording of the run in `run_dir` lost: (lost, recorded) samples, from the
/// recorder's statistics (`None` without a recorder or its statistics).
pub fn loss_in(run_dir: &std::path::Path) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(run_dir.join("stats").join(format!("{}.json", crate::RECORDER))).ok()?;
    let stats: swarm_runtime::report::ProcessStats = serde_json::from_str(&text).ok()?;
    stats.recorder().map(|r| (r.recorded.lost, r.recorded.messages))
}
