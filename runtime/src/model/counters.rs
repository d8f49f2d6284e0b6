//! The counters the tasks keep (the world's plant, a robot agent, one of its input streams):
//! pure model types, which the statistics files (`swarm_runtime::report::stats`) embed and the
//! tools read, so that the task writing them and the tools reading them share one definition.

use serde::{Deserialize, Serialize};

/// What the world's plant counted (`swarm_world::task::Plant::stats`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantStats {
    /// Per robot: commands taken (realtime: received, superseded ones included).
    pub commands_from: Vec<u64>,
    /// Per robot: sequence number of the newest command taken (`null`: none yet).
    pub last_command_seq: Vec<Option<u64>>,
    /// Per robot: true speed now (m/s).
    pub speed_final: Vec<f64>,
    /// Mean progress along the tube since the start (m).
    pub mean_progress_m: f64,
    /// Simulated time now (s).
    pub simulated_s: f64,
    /// Per robot: commands the world rejected, per reason (docs/MODEL.md §8.7).
    #[serde(default)]
    pub commands_rejected: Vec<CommandRejections>,
    /// Per robot: commands the link lost (`[link]`), taken as `FLAG_NO_COMMAND`.
    #[serde(default)]
    pub commands_link_lost: Vec<u64>,
    /// Per robot, realtime: commands for a tick older than the newest one the watchdog took (a
    /// past tick: superseded before the world saw them): counted, not applied.
    #[serde(default)]
    pub commands_past_tick: Vec<u64>,
}

/// Commands of one robot the world rejected (`swarm_world::task::CommandRejection`), per reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandRejections {
    /// All reasons together.
    pub total: u64,
    /// a_c not finite (NaN, ±inf).
    pub nonfinite: u64,
    /// |a_c| above the scenario's a_max.
    pub too_large: u64,
    /// Stamped for a tick that does not exist: off the control-tick grid, ahead of the world's
    /// clock, or (lock-step, awaited robot) not the current tick.
    pub wrong_tick: u64,
    /// Published by a process the launcher did not register for the robot (a stranger in the
    /// command slot of a dead agent or outside publisher; docs/CONTRACT.md "Who may command").
    #[serde(default)]
    pub unauthorised: u64,
}

impl CommandRejections {
    /// (reason, count) of every reason, as `swarm run` prints them.
    pub fn reasons(&self) -> [(&'static str, u64); 4] {
        [
            ("nonfinite", self.nonfinite),
            ("too large", self.too_large),
            ("wrong tick", self.wrong_tick),
            ("unauthorised", self.unauthorised),
        ]
    }
}

/// What a robot agent's task counted (`swarm_robot_agent::task::Agent::counters`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentCounters {
    /// Control ticks acted on: not stalled, before the end of the run (`loops`).
    pub ticks: u64,
    /// Ticks inside an injected stall window (`faults.agent_stalled_ticks`).
    pub stalled_ticks: u64,
    /// Ticks under the braking fallback.
    pub fallback_brake_ticks: u64,
    /// Ticks under the holding fallback.
    pub fallback_hold_ticks: u64,
    /// Ticks that used a stale sample, both streams together.
    pub stale_inputs: u64,
    /// The robot has passed the finishing line and the agent idles.
    pub idle_at_end: bool,
    pub odometry: StreamCounters,
    pub neighbors: StreamCounters,
}

/// One input stream's guard counters (`swarm_robot_agent::inputs::StreamGuard::counters`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StreamCounters {
    /// Samples offered, valid or not (placeholders are not offered).
    pub received: u64,
    /// Rejected samples, all reasons, and per reason.
    pub rejected: u64,
    pub rejected_nonfinite: u64,
    pub rejected_over_capacity: u64,
    pub rejected_backwards: u64,
    pub rejected_wrong_source: u64,
    /// Stamped past the receiver's acceptance window (a sample from the future).
    #[serde(default)]
    pub rejected_ahead: u64,
    /// Published by a process the launcher did not register for the stream (a stranger in the
    /// freed slot of a dead publisher; docs/CONTRACT.md "Who may feed an agent").
    #[serde(default)]
    pub rejected_unauthorised: u64,
    /// Times the stream went silent.
    pub silent: u64,
    /// Tick time (s) at which it first went silent (`null`: never).
    pub silent_first_s: Option<f64>,
    /// Times an outside stream was found without a living publisher (lock-step).
    #[serde(default)]
    pub lost: u64,
    /// Tick time (s) at which it was first found so (`null`: never).
    #[serde(default)]
    pub lost_first_s: Option<f64>,
    /// Lock-step, an outside stream: ticks whose wait for it ran out `lockstep_input_timeout_s`
    /// (what a hung outside program cost the run: each such tick took that much wall time).
    #[serde(default)]
    pub timed_out: u64,
    /// Ticks that used a stale sample.
    pub stale: u64,
    /// Ticks at which the stream was not usable.
    pub unusable: u64,
    /// Samples the link lost (`[link]`; odometry: those of control ticks), not offered.
    #[serde(default)]
    pub link_lost: u64,
}

impl StreamCounters {
    /// Rejected samples per reason, named as `swarm_robot_agent::inputs::Rejection::key` names
    /// them (`nonfinite`, `over_capacity`, `backwards`, `wrong_source`, `ahead`,
    /// `unauthorised`), in that order.
    pub fn rejections(&self) -> [(&'static str, u64); 6] {
        [
            ("nonfinite", self.rejected_nonfinite),
            ("over_capacity", self.rejected_over_capacity),
            ("backwards", self.rejected_backwards),
            ("wrong_source", self.rejected_wrong_source),
            ("ahead", self.rejected_ahead),
            ("unauthorised", self.rejected_unauthorised),
        ]
    }
}
