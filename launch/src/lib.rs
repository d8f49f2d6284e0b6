//! `swarm run`: launches world, relative_sensor and one robot_agent per robot as separate
//! processes in one iceoryx2 domain, starts them on a common start time, watches them, stops
//! and reaps every child, and leaves no shared memory of the domain behind.
//!
//! Faults: an agent that dies is reported to the world (which stops waiting for it and, after
//! the command timeout, applies the fallback) and, with [`RunOptions::restarts`], replaced by a
//! new agent; a world or sensor that dies stops the run with an error naming it; a recorder
//! that dies does not: the run goes on unrecorded (a lockstep world stops waiting for it once
//! its ports are gone) and at the end the launcher finishes `record.mcap` from what the
//! recorder had written ([`swarm_record::repair`]) and says the recording is incomplete. Whatever
//! happens, the run directory says so in `run.json` (status, children, stop time) and keeps the
//! results so far (`summary.json`, or the world's `summary.partial.json` snapshot), `stats.json`
//! and `events.json`.
//!
//! The supervisor ([`supervisor`]) goes through its phases ([`Phase`]) in order: preflight
//! (lock, clean-up, binaries), run directory, spawn, ready, outside publishers, start,
//! supervise (with restarts), stop, domain cleanup, results — the same lifecycle for `swarm
//! run`, the world host of a split run and `swarm agents` (`lifecycle.rs`, [`remote`]).
//! [`child`] holds the pieces that talk to one child (spawning it, its stdout reader, the
//! control frames it is sent).

pub mod child;
pub mod domain_lock;
mod error;
pub mod external;
mod lifecycle;
mod limits;
mod realtime;
pub mod remote;
mod results;
mod run_record;
mod stop;
mod supervise;
mod supervisor;
mod time_base;
pub mod verdict;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use swarm_runtime::model::faults::{FaultCounters, FaultEvent};
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::Prepared;
use swarm_runtime::model::Stepping;

pub use error::LaunchError;
pub use lifecycle::Phase;
pub use limits::LimitError;
pub use realtime::RealTime;
pub use run_record::{ChildRecord, RunRecord};

/// Options of one launch.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub mode: Stepping,
    /// iceoryx2 domain of the run.
    pub domain: String,
    /// Run directory (created).
    pub out: PathBuf,
    /// Where the process binaries are.
    pub bin_dir: PathBuf,
    /// How long children may take to connect.
    pub ready_timeout: Duration,
    /// How long children get to stop after SIGTERM before SIGKILL.
    pub stop_grace: Duration,
    /// How long the start waits for each outside publisher of the scenario's external streams.
    pub external_timeout: Duration,
    /// Record every topic to `record.mcap` (`swarm record` as one more child, stopped last).
    pub record: bool,
    /// How many times a robot's agent is restarted after it died (0: never; the world keeps the
    /// robot on the fallback).
    pub restarts: u32,
    /// Real-time settings (SCHED_FIFO, mlockall, CPU pinning; none by default).
    pub realtime: RealTime,
    /// Publish the run as ROS 2 topics (`swarm run --ros2`: `swarm ros2` as one more child;
    /// none by default).
    pub ros2: Option<Ros2Child>,
}

/// The ROS 2 bridge child of a run (`swarm run --ros2`, docs/ROS2.md).
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Child {
    /// `--ros2-rate` (Hz) of the state topics.
    pub rate_hz: f64,
    /// The DDS domain (`ROS_DOMAIN_ID`).
    pub ros_domain_id: u16,
    /// `--dds-interface` addresses (none: loopback only; `all`: every interface).
    pub dds_interfaces: Vec<String>,
    /// `--ros2-external` values (STREAM:ROBOTS): streams the bridge publishes from ROS 2
    /// (the scenario must have them external).
    pub externals: Vec<String>,
}

/// Process name of the ROS 2 bridge child (`logs/ros2.log`, `stats/ros2.json`).
pub use swarm_ros2::ROS2;

/// Default ready timeout of a launch (children connecting, a restarted agent reconnecting).
pub const DEFAULT_READY_TIMEOUT: Duration = Duration::from_secs(30);
/// Default grace children get between SIGTERM and SIGKILL.
pub const DEFAULT_STOP_GRACE: Duration = Duration::from_millis(1000);

impl Default for RunOptions {
    /// What `swarm run` uses without options: realtime, the default domain, binaries next to
    /// the running executable, recording on, no restarts; the run directory `runs/run`.
    fn default() -> Self {
        RunOptions {
            mode: Stepping::Realtime,
            domain: swarm_runtime::ipc::DEFAULT_DOMAIN.to_string(),
            out: PathBuf::from("runs").join("run"),
            bin_dir: default_bin_dir(),
            ready_timeout: DEFAULT_READY_TIMEOUT,
            stop_grace: DEFAULT_STOP_GRACE,
            external_timeout: external::DEFAULT_EXTERNAL_TIMEOUT,
            record: true,
            restarts: 0,
            realtime: RealTime::default(),
            ros2: None,
        }
    }
}

/// Process name of the recorder child.
pub use swarm_record::RECORDER;

/// What a launch produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub summary: Summary,
    pub run_dir: PathBuf,
    /// `true` when the run was stopped early by a signal.
    pub interrupted: bool,
    /// Input problems the agents reported (rejected samples, silent streams, fallback ticks),
    /// one line per robot; empty when every input was fine.
    pub input_report: Vec<String>,
    /// Fault events of the run (also in `events.json`), sorted by time.
    pub events: Vec<FaultEvent>,
    /// Fault counters summed over the processes and the launcher (also in `stats.json`).
    pub faults: FaultCounters,
    /// Why the recording is incomplete (the recorder died; what `record.mcap` holds now), if
    /// it is.
    pub recording_incomplete: Option<String>,
}

/// The directory of the running executable (where `swarm` finds its sibling binaries).
pub fn default_bin_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

/// Launches the run and blocks until it ends. `stop` is the launcher's stop flag (Ctrl-C).
pub fn run(prep: &Prepared, opts: &RunOptions, stop: &AtomicBool) -> Result<RunOutcome, LaunchError> {
    supervisor::Supervisor::preflight(prep, opts, lifecycle::Layout::Whole, stop)?.run()
}

/// [`run`] with some robots' agents on another host ([`remote::RemoteAgents`]: their commands
/// are external, a bridge child forwards their streams).
pub fn run_split(
    prep: &Prepared,
    opts: &RunOptions,
    remote: &remote::RemoteAgents,
    stop: &AtomicBool,
) -> Result<RunOutcome, LaunchError> {
    supervisor::Supervisor::preflight(prep, opts, lifecycle::Layout::WorldHost(remote), stop)?.run()
}

#[cfg(test)]
mod tests {
    use super::child::Role;
    use super::*;

    #[test]
    fn default_options_are_those_of_swarm_run() {
        let o = RunOptions::default();
        assert_eq!(o.mode, Stepping::Realtime);
        assert_eq!(o.domain, swarm_runtime::ipc::DEFAULT_DOMAIN);
        assert_eq!(
            (o.ready_timeout, o.stop_grace, o.external_timeout),
            (Duration::from_secs(30), Duration::from_secs(1), Duration::from_secs(30))
        );
        assert!(o.record);
        assert_eq!(o.restarts, 0);
        assert_eq!(o.bin_dir, default_bin_dir());
    }

    #[test]
    fn children_are_named_and_called_as_the_processes_expect() {
        assert_eq!(Role::Agent(3).name(), "robot_agent-3");
        assert_eq!(Role::Recorder.name(), RECORDER);
        let o = RunOptions {
            mode: Stepping::Lockstep,
            domain: "d".into(),
            out: "/r".into(),
            bin_dir: "/b".into(),
            ..Default::default()
        };
        let sc = swarm_runtime::model::scenario::Scenario::paper_sim();
        let cmd = Role::Agent(2).command(&o, &child::agent_binary(&o, &sc), Path::new("/r/scenario.toml"));
        assert_eq!(cmd.get_program(), "/b/robot_agent");
        let mine = swarm_runtime::model::scenario::Scenario {
            agent: swarm_runtime::model::scenario::AgentSpec { bin: Some("/x/my_controller".into()) },
            ..sc.clone()
        };
        assert_eq!(child::agent_binary(&o, &mine), Path::new("/x/my_controller"));
        let args: Vec<_> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        assert_eq!(
            args,
            [
                "--robot",
                "2",
                "--scenario",
                "/r/scenario.toml",
                "--domain",
                "d",
                "--mode",
                "lockstep",
                "--run-dir",
                "/r"
            ]
        );
        let rec = Role::Recorder.command(&o, Path::new("/b/robot_agent"), Path::new("/r/scenario.toml"));
        assert_eq!(rec.get_program(), "/b/swarm");
        assert_eq!(rec.get_args().next().unwrap(), "record");
    }
}
