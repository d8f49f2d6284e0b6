//! The statistics file of a process (`stats/<name>.json`) as typed structs — [`ProcessStats`]
//! with the figures every process has and [`NodeStats`] with what one kind of process counts —
//! and the CPU/memory figures in it (read with `getrusage`, so behind the `ipc` feature with
//! libc). The task types' counters (`PlantStats`, `AgentCounters`, `StreamCounters`) are
//! the model's (`swarm_runtime::model::counters`); the statistics embed them.

use serde::{Deserialize, Serialize};

use crate::model::counters::{AgentCounters, PlantStats};
use crate::model::faults::{FaultCounters, FaultEvent};

/// CPU time this process used so far: (user, system) seconds.
#[cfg(feature = "ipc")]
pub fn cpu_times() -> (f64, f64) {
    // SAFETY: getrusage only writes into the struct we pass.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (tv(ru.ru_utime), tv(ru.ru_stime))
}

/// CPU seconds (user + system) this process used since `start` (a [`cpu_times`] reading).
#[cfg(feature = "ipc")]
pub fn cpu_since(start: (f64, f64)) -> f64 {
    let (u, s) = cpu_times();
    (u - start.0) + (s - start.1)
}

/// Peak resident set size of this process (KiB).
#[cfg(feature = "ipc")]
pub fn max_rss_kib() -> u64 {
    // SAFETY: as above.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    ru.ru_maxrss as u64
}

/// Loop timing statistics of one process, written to `stats/<name>.json` in the run directory
/// (and gathered into the run's `stats.json`). The figures every process has are fields here;
/// what only one kind of process counts is in [`ProcessStats::node`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessStats {
    /// `world`, `relative_sensor`, `robot_agent-<i>` or `recorder`.
    pub name: String,
    /// Loop iterations run (physics steps, sensed samples, control ticks, recorder passes).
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
    /// What this kind of process counted (`node.kind` says which kind).
    pub node: NodeStats,
    /// Fault counters of this process (omitted when all are 0).
    #[serde(default, skip_serializing_if = "FaultCounters::is_zero")]
    pub faults: FaultCounters,
    /// Fault events this process saw (omitted when none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<FaultEvent>,
}

impl ProcessStats {
    /// Statistics of process `name` of the kind of `node`, nothing counted yet.
    pub fn new(name: impl Into<String>, node: NodeStats) -> Self {
        Self {
            name: name.into(),
            loops: 0,
            deadline_misses: 0,
            late: 0,
            jitter_mean_us: 0.0,
            jitter_max_us: 0.0,
            published: 0,
            received: 0,
            cpu_user_s: 0.0,
            cpu_sys_s: 0.0,
            wall_s: 0.0,
            max_rss_kib: 0,
            node,
            faults: FaultCounters::default(),
            events: Vec::new(),
        }
    }

    /// Fills in CPU and memory figures now.
    #[cfg(feature = "ipc")]
    pub fn finish(&mut self, wall_s: f64) {
        let (u, s) = cpu_times();
        self.cpu_user_s = u;
        self.cpu_sys_s = s;
        self.wall_s = wall_s;
        self.max_rss_kib = max_rss_kib();
    }

    /// Writes the statistics as JSON to `path` (directories created), atomically.
    pub fn write(&self, path: &std::path::Path) -> std::io::Result<()> {
        super::files::write_atomic(path, self.to_json().as_bytes())
    }

    /// The statistics as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("stats serialise")
    }

    /// The world's figures, if this is the world's statistics.
    pub fn world(&self) -> Option<&WorldStats> {
        match &self.node {
            NodeStats::World(w) => Some(w),
            _ => None,
        }
    }

    /// The relative sensor's figures, if this is the sensor's statistics.
    pub fn sensor(&self) -> Option<&SensorStats> {
        match &self.node {
            NodeStats::Sensor(s) => Some(s),
            _ => None,
        }
    }

    /// A robot agent's figures, if this is an agent's statistics.
    pub fn agent(&self) -> Option<&AgentStats> {
        match &self.node {
            NodeStats::Agent(a) => Some(a),
            _ => None,
        }
    }

    /// The recorder's figures, if this is the recorder's statistics.
    pub fn recorder(&self) -> Option<&RecorderStats> {
        match &self.node {
            NodeStats::Recorder(r) => Some(r),
            _ => None,
        }
    }
}

/// What only one kind of process counts: the `node` object of a statistics file, its `kind`
/// (`world`, `sensor`, `agent`, `recorder`) next to the kind's fields.
// (one per process, filled at its end: the size of the agent's figures costs nothing)
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum NodeStats {
    World(WorldStats),
    Sensor(SensorStats),
    Agent(AgentStats),
    Recorder(RecorderStats),
}

impl NodeStats {
    /// CPU seconds (user + system) of the process's loop alone, without start-up: world, sensor
    /// and agents measure it; the recorder does not (0).
    pub fn loop_cpu_s(&self) -> f64 {
        match self {
            NodeStats::World(w) => w.loop_cpu_s,
            NodeStats::Sensor(s) => s.loop_cpu_s,
            NodeStats::Agent(a) => a.loop_cpu_s,
            NodeStats::Recorder(_) => 0.0,
        }
    }
}

/// The world's figures: the plant's ([`PlantStats`], `swarm_world::task::Plant::stats`) and the
/// process's.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WorldStats {
    #[serde(flatten)]
    pub plant: PlantStats,
    /// The run ended before its duration (a stop request).
    pub stopped_early: bool,
    /// Commands applied to the plant (at the end of the run).
    pub commands_applied: u64,
    /// Of those, commands that named no input sample (no latency figures; docs/USE.md, Latency).
    #[serde(default)]
    pub commands_without_inputs: u64,
    /// Lock-step with a recorder: times the world waited for it (at the end of the run).
    pub recorder_waits: u64,
    /// CPU seconds of the stepping loop (at the end of the run).
    pub loop_cpu_s: f64,
}

/// The relative sensor's figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SensorStats {
    /// Truth samples it did not sense because a newer one was already there.
    pub truth_samples_skipped: u64,
    /// CPU seconds of the sensing loop.
    pub loop_cpu_s: f64,
}

/// A robot agent's figures: the task's counters ([`AgentCounters`],
/// `swarm_robot_agent::task::Agent::counters`) and the process's.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentStats {
    #[serde(flatten)]
    pub counters: AgentCounters,
    /// Mean and maximum compute time of a published command (µs; mean 0 when none).
    pub compute_mean_us: f64,
    pub compute_max_us: f64,
    /// Realtime: control ticks the pacer skipped because the agent woke too late (0 in lockstep).
    pub skipped_ticks: u64,
    /// CPU seconds of the control loop.
    pub loop_cpu_s: f64,
}

/// The recorder's figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecorderStats {
    #[serde(flatten)]
    pub recorded: RecordedCounts,
    /// Longest and mean time of one pass over every queue (µs; mean 0 without passes).
    pub pass_max_us: f64,
    pub pass_mean_us: f64,
    /// Most truth samples one pass found queued.
    pub truth_backlog_max: u64,
    /// Capacity of each per-step topic's queue (samples).
    pub queue_capacity: u64,
    /// Size of the MCAP file (bytes).
    pub file_bytes: u64,
}

/// Messages a recording holds and lost (gaps in the sequence numbers), in all and per kind.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordedCounts {
    pub messages: u64,
    pub lost: u64,
    pub truth: TopicCounts,
    /// All robots' topics of the kind together.
    pub odometry: TopicCounts,
    pub neighbors: TopicCounts,
    pub command: TopicCounts,
}

/// Messages recorded and lost of one kind of topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicCounts {
    pub messages: u64,
    pub lost: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(feature = "ipc")]
    #[test]
    fn cpu_times_are_non_negative() {
        let (u, s) = cpu_times();
        assert!(u >= 0.0 && s >= 0.0);
        assert!(max_rss_kib() > 0);
    }

    #[test]
    fn node_figures_round_trip_under_their_kind() {
        let mut a = AgentStats { compute_max_us: 12.5, ..Default::default() };
        a.counters.neighbors.rejected_nonfinite = 2;
        a.counters.odometry.silent_first_s = Some(0.5);
        let w = WorldStats {
            plant: PlantStats {
                commands_from: vec![3, 4],
                last_command_seq: vec![Some(2), None],
                ..Default::default()
            },
            ..Default::default()
        };
        for (name, node) in [
            ("world", NodeStats::World(w)),
            ("relative_sensor", NodeStats::Sensor(SensorStats { truth_samples_skipped: 1, loop_cpu_s: 0.25 })),
            ("robot_agent-0", NodeStats::Agent(a)),
            ("recorder", NodeStats::Recorder(RecorderStats { file_bytes: 10, ..Default::default() })),
        ] {
            let s = ProcessStats::new(name, node);
            let v: serde_json::Value = serde_json::from_str(&s.to_json()).unwrap();
            let back: ProcessStats = serde_json::from_value(v.clone()).unwrap();
            assert_eq!(back, s, "{v}");
            match name {
                "world" => {
                    assert_eq!(v["node"]["kind"], "world");
                    assert_eq!(v["node"]["commands_from"][1], 4);
                    assert_eq!(v["node"]["last_command_seq"][1], serde_json::Value::Null);
                }
                "relative_sensor" => assert_eq!(v["node"]["truth_samples_skipped"], 1),
                "robot_agent-0" => {
                    assert_eq!(v["node"]["kind"], "agent");
                    assert_eq!(v["node"]["neighbors"]["rejected_nonfinite"], 2);
                    assert_eq!(v["node"]["odometry"]["silent_first_s"], 0.5);
                    assert_eq!(back.agent().unwrap().compute_max_us, 12.5);
                }
                _ => assert_eq!(back.recorder().unwrap().file_bytes, 10),
            }
        }
    }
}
