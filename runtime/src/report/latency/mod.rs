//! Latency figures of a run, from the stamps the messages carry (docs/MODEL.md §6 header, the command's
//! input stamps and compute time) and the step clock of the world. The formulas live here once;
//! the processes only call them.
//!
//! # Definitions (all times CLOCK_MONOTONIC of the host, figures in µs)
//! For every command the world **applies** (realtime: every command drained, each acting from
//! the instant it became visible; lockstep: the command of a control tick), with the timeline
//! of docs/MODEL.md §5.1:
//! * `sensor_to_command` = command publish − the publish time of the newest input it used
//!   (max of `odom_publish_time_ns`, `nbr_publish_time_ns`): sensing → controller output;
//! * **actuation** = the instant the command starts acting on the plant. Realtime: the instant
//!   it became visible, its publish stamp (clamped into the physics step whose integration it
//!   joins; the step is split there, exactly); lockstep: CLOCK_MONOTONIC right after the world
//!   took the tick's commands (it acts from that step's start). The step index is noted with it;
//! * `command_to_actuation` = actuation − command publish (realtime: 0 unless the stamp lay
//!   outside the step, e.g. a publisher's clock is off). The command publish of every figure is
//!   its stamp bounded by causality into [newest input publish, actuation]
//!   ([`causal_publish_ns`]): a no-op on one host; a remote command's stamp arrives converted to
//!   the world host's clock by the importing bridge (docs/MODEL.md §5.1), right to within the
//!   offset estimate's error, which the bound keeps out of the figures' order;
//! * `end_to_end` = actuation − the wall time of the physical state the command was computed
//!   from: sample → actuation, as the robot's actuator feels it. That state is the *oldest*
//!   input sample (`min(odom_sample_time_ns, nbr_sample_time_ns)`, step k = sample time / dt);
//!   its wall time comes from the world's step clock ([`StepClock`]): realtime, the instant the
//!   state describes, its grid time `t0 + k·dt` (the world publishes it just after); lockstep,
//!   the instant the world started publishing step k. Every input of step ≥ k is published
//!   after it, so per sample `end_to_end ≥ sensor_to_command + command_to_actuation`, and
//!   actuation ≥ command publish ≥ input publish ≥ state time. A sample older than the clock's
//!   window falls back to the command's `odom_publish_time_ns`;
//! * `end_to_state` = the instant the world started publishing the first state that reflects
//!   the command (the end of the step it acted in) − the same state time: what a subscriber of
//!   the truth or the odometry sees. Quantised to the physics step; ≥ `end_to_end`;
//! * `compute` = the controller step time the agent measured (`Command::compute_ns`), of the
//!   same applied commands (so the four counts agree);
//! * `jitter` = actual wake − scheduled wake of a loop. Paced loops (realtime world, realtime
//!   agents): `clock_nanosleep` wake − grid time. Event-driven loops (relative_sensor; agents in
//!   lockstep): wake − publish time of the sample whose notification woke it. The lockstep world
//!   has no schedule: its jitter histogram is empty;
//! * `deadline_misses`: paced loops: ticks that woke more than one period late plus dropped
//!   slots ([`crate::ipc::Pacer::misses`]); the relative_sensor: wakes more than one physics step
//!   after the truth was published.
//!
//! In lockstep the world waits for the agents, so these are the real wall-clock latencies of the
//! lock-step exchange (compute is real in both modes).
//!
//! # Files
//! Each process writes `<run>/latency/<process>.json` ([`ProcessLatency`]: its histograms as
//! HdrHistogram V2, base64); the world also writes one row per applied command to
//! `<run>/applied_commands.csv` ([`APPLIED_HEADER`]). The launcher merges the process files into
//! `<run>/latency.json` ([`LatencyReport`], [`write_report`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use base64::Engine;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use serde::{Deserialize, Serialize};

use crate::wire::msg::Command;

/// Significant decimal digits every histogram keeps (0.1 % resolution).
pub const SIGFIG: u8 = 3;
/// Values a histogram covers without growing (ns); larger ones grow it.
const PRESIZED_MAX_NS: u64 = 10_000_000;

/// Latency kinds measured per applied command, in report order.
pub const COMMAND_KINDS: [&str; 5] =
    ["sensor_to_command", "command_to_actuation", "end_to_end", "end_to_state", "compute"];

/// Top-level keys of `latency.json`, in order.
pub const REPORT_KEYS: [&str; 9] = [
    "sensor_to_command",
    "command_to_actuation",
    "end_to_end",
    "end_to_state",
    "compute",
    "jitter",
    "deadline_misses",
    "robots",
    "clocks",
];

/// Header of `applied_commands.csv`: one row per command the world applied, every stamp on the
/// world host's CLOCK_MONOTONIC (a remote command's publish stamp converted by the bridge that
/// imported it, docs/MODEL.md §5.1). `applied_ns` is the actuation instant; `step_wall_ns` the
/// wall time of the start of the step it acted in (realtime: its grid time);
/// `state_published_ns` when the first state reflecting it went out. `command_stamp_ns` is the
/// command's publish stamp as the world received it, `command_publish_ns` the publish instant
/// the figures use: that stamp bounded by causality ([`causal_publish_ns`]; equal on one host).
pub const APPLIED_HEADER: &str = "robot,cmd_seq,odom_seq,nbr_seq,odom_sample_ns,nbr_sample_ns,odom_publish_ns,\
nbr_publish_ns,command_publish_ns,compute_ns,state_wall_ns,applied_step,applied_ns,\
sensor_to_command_ns,command_to_actuation_ns,end_to_end_ns,step_wall_ns,state_published_ns,end_to_state_ns,\
command_stamp_ns";

/// The publish instant of `cmd`, applied at `applied_ns`, bounded by causality: not before the
/// newest input it used was published, not after it acted. On one host every stamp already lies
/// there; a command of another host lies there to within its clock conversion's error, and this
/// bound keeps that error out of the figures' order (`end_to_end ≥ sensor_to_command +
/// command_to_actuation` per command). The bound wins over the newest input when they cross.
pub fn causal_publish_ns(cmd: &Command, applied_ns: u64) -> u64 {
    let newest_input = cmd.odom_publish_time_ns.max(cmd.nbr_publish_time_ns);
    cmd.header.publish_time_ns.max(newest_input).min(applied_ns)
}

/// A latency histogram of nanosecond values (HdrHistogram, [`SIGFIG`] digits, grows as needed).
#[derive(Debug, Clone)]
pub struct Histogram {
    h: hdrhistogram::Histogram<u64>,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl PartialEq for Histogram {
    fn eq(&self, other: &Self) -> bool {
        self.h == other.h
    }
}

impl Histogram {
    /// An empty histogram.
    pub fn new() -> Self {
        let mut h = hdrhistogram::Histogram::new_with_bounds(1, PRESIZED_MAX_NS, SIGFIG).expect("static bounds");
        h.auto(true);
        Self { h }
    }

    /// Records one value (ns).
    pub fn record_ns(&mut self, ns: u64) {
        if self.h.record(ns).is_err() {
            self.h.saturating_record(ns);
        }
    }

    /// Number of values recorded.
    pub fn count(&self) -> u64 {
        self.h.len()
    }

    /// Adds every value of `other`.
    pub fn merge(&mut self, other: &Histogram) {
        self.h.add(&other.h).expect("auto-resizing histograms always add");
    }

    /// Value at quantile `q` ∈ [0, 1] (ns; the highest value equivalent to it); 0 when empty.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.h.is_empty() {
            0
        } else {
            self.h.value_at_quantile(q)
        }
    }

    /// Largest value (ns, the highest equivalent of the largest recorded); 0 when empty.
    pub fn max_ns(&self) -> u64 {
        if self.h.is_empty() {
            0
        } else {
            self.h.max()
        }
    }

    /// Mean (ns); 0 when empty.
    pub fn mean_ns(&self) -> f64 {
        if self.h.is_empty() {
            0.0
        } else {
            self.h.mean()
        }
    }

    /// The figures of the report.
    pub fn figures(&self) -> Figures {
        let us = |ns: u64| ns as f64 / 1e3;
        Figures {
            p50_us: us(self.quantile_ns(0.50)),
            p90_us: us(self.quantile_ns(0.90)),
            p99_us: us(self.quantile_ns(0.99)),
            p999_us: us(self.quantile_ns(0.999)),
            max_us: us(self.max_ns()),
            count: self.count(),
            hdr: self.encode(),
        }
    }

    /// HdrHistogram V2, base64 (standard alphabet): readable by any HdrHistogram port.
    pub fn encode(&self) -> String {
        let mut bytes = Vec::new();
        V2Serializer::new().serialize(&self.h, &mut bytes).expect("serialising into memory");
        base64::engine::general_purpose::STANDARD.encode(bytes)
    }

    /// Reads [`Histogram::encode`]'s text (also plain V2).
    pub fn decode(text: &str) -> Result<Self, LatencyError> {
        let bytes = base64::engine::general_purpose::STANDARD.decode(text.trim()).map_err(LatencyError::NotBase64)?;
        let mut h: hdrhistogram::Histogram<u64> = Deserializer::new()
            .deserialize(&mut bytes.as_slice())
            .map_err(|e| LatencyError::Undecodable(format!("{e:?}")))?;
        h.auto(true);
        Ok(Self { h })
    }
}

/// One latency figure of the report (µs) with the histogram it comes from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub count: u64,
    /// The whole histogram ([`Histogram::encode`]), for plots and further merging.
    pub hdr: String,
}

/// The latencies of one applied command (ns), from its stamps: the formulas of the module doc.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandLatency {
    pub sensor_to_command_ns: u64,
    pub command_to_actuation_ns: u64,
    pub end_to_end_ns: u64,
    pub compute_ns: u64,
}

impl CommandLatency {
    /// `state_wall_ns`: wall time of the oldest input's state ([`StepClock`]); `applied_ns`: the
    /// step time at which the world applied `cmd`.
    pub fn of(cmd: &Command, state_wall_ns: u64, applied_ns: u64) -> Self {
        let newest_input = cmd.odom_publish_time_ns.max(cmd.nbr_publish_time_ns);
        Self {
            sensor_to_command_ns: cmd.header.publish_time_ns.saturating_sub(newest_input),
            command_to_actuation_ns: applied_ns.saturating_sub(cmd.header.publish_time_ns),
            end_to_end_ns: applied_ns.saturating_sub(state_wall_ns),
            compute_ns: cmd.compute_ns,
        }
    }

    /// Sample time of the physical state a command was computed from: its oldest input.
    pub fn state_sample_time_ns(cmd: &Command) -> u64 {
        cmd.odom_sample_time_ns.min(cmd.nbr_sample_time_ns)
    }
}

/// The world's step clock: step k ↦ the CLOCK_MONOTONIC time at which the world started
/// publishing step k, for the newest [`StepClock::WINDOW`] steps.
#[derive(Debug, Clone)]
pub struct StepClock {
    dt_ns: u64,
    ring: Vec<(u64, u64)>,
}

impl StepClock {
    /// Steps remembered (65 s at 1 ms).
    pub const WINDOW: usize = 1 << 16;

    /// A clock for physics step `dt_ns`.
    pub fn new(dt_ns: u64) -> Self {
        Self { dt_ns: dt_ns.max(1), ring: vec![(u64::MAX, 0); Self::WINDOW] }
    }

    /// Notes that step `step` was published from `wall_ns` on.
    pub fn note(&mut self, step: u64, wall_ns: u64) {
        self.ring[step as usize % Self::WINDOW] = (step, wall_ns);
    }

    /// Wall time of the state with sample time `sample_time_ns`, if that step is remembered.
    pub fn wall_of(&self, sample_time_ns: u64) -> Option<u64> {
        if !sample_time_ns.is_multiple_of(self.dt_ns) {
            return None;
        }
        self.ring_wall(sample_time_ns / self.dt_ns)
    }

    /// Wall time of step `step`, if remembered.
    pub fn ring_wall(&self, step: u64) -> Option<u64> {
        let (s, w) = self.ring[step as usize % Self::WINDOW];
        (s == step).then_some(w)
    }

    /// Wall time of the state `cmd` was computed from (see the module doc).
    pub fn state_wall_of(&self, cmd: &Command) -> u64 {
        self.wall_of(CommandLatency::state_sample_time_ns(cmd)).unwrap_or(cmd.odom_publish_time_ns)
    }
}

/// A command applied at a step whose reflecting state has not gone out yet.
#[derive(Debug, Clone, Copy)]
struct Pending {
    robot: usize,
    cmd: Command,
    step: u64,
    step_wall_ns: u64,
    state_wall_ns: u64,
    applied_ns: u64,
    latency: CommandLatency,
    /// The publish stamp as received ([`APPLIED_HEADER`] `command_stamp_ns`).
    stamp_ns: u64,
}

/// The world's side: notes every applied command, keeps per-robot histograms of the
/// [`COMMAND_KINDS`] and writes `applied_commands.csv`. A command's row and its `end_to_state`
/// are complete when the first state reflecting it is published ([`ActuationLog::step_published`]
/// of the next step).
#[derive(Debug)]
pub struct ActuationLog {
    clock: StepClock,
    dt_ns: u64,
    sim_clock: SimClock,
    per_robot: Vec<[Histogram; 5]>,
    applied: Vec<u64>,
    /// Applied commands that name no input (a fallback of an agent that never received a
    /// sample): applied, but without latency figures.
    without_inputs: u64,
    pending: Vec<Pending>,
    csv: Option<csv::Writer<std::fs::File>>,
    csv_error: Option<String>,
}

impl ActuationLog {
    /// A log for `robots` robots and physics step `dt_ns`; rows go to `csv` (header written now),
    /// or nowhere when `None`.
    pub fn new(robots: usize, dt_ns: u64, csv: Option<&Path>) -> Result<Self, LatencyError> {
        let csv = match csv {
            Some(p) => {
                let f =
                    std::fs::File::create(p).map_err(|e| LatencyError::Create { path: p.to_path_buf(), error: e })?;
                let mut w = csv::WriterBuilder::new().buffer_capacity(1 << 16).from_writer(f);
                w.write_record(APPLIED_HEADER.split(','))
                    .map_err(|e| LatencyError::Write { path: p.to_path_buf(), error: e.into() })?;
                Some(w)
            }
            None => None,
        };
        Ok(Self {
            clock: StepClock::new(dt_ns),
            dt_ns,
            sim_clock: SimClock::new(),
            per_robot: (0..robots).map(|_| Default::default()).collect(),
            applied: vec![0; robots],
            without_inputs: 0,
            pending: Vec::new(),
            csv,
            csv_error: None,
        })
    }

    /// The world is about to publish step `step` (call right before its first publish,
    /// `published_ns`): the state describes the instant `state_wall_ns` (realtime: its grid time;
    /// lockstep: `published_ns`). Completes the commands of the steps before.
    pub fn step_published(&mut self, step: u64, state_wall_ns: u64, published_ns: u64) {
        self.clock.note(step, state_wall_ns);
        self.sim_clock.point(step.saturating_mul(self.dt_ns), published_ns);
        // pushed in step order: the completed ones are a prefix
        let done = self.pending.iter().take_while(|p| p.step < step).count();
        for k in 0..done {
            let p = self.pending[k];
            self.complete(p, published_ns);
        }
        self.pending.drain(..done);
    }

    /// The world applied `cmd` of `robot` at step `step`, acting from `applied_ns` (module doc:
    /// actuation). Records its latencies, its publish stamp bounded by causality
    /// ([`causal_publish_ns`]), and returns them (`end_to_state` follows with the next
    /// published step).
    pub fn applied(&mut self, robot: usize, cmd: &Command, step: u64, applied_ns: u64) -> Option<CommandLatency> {
        self.applied[robot] += 1;
        if cmd.odom_publish_time_ns == 0 && cmd.nbr_publish_time_ns == 0 {
            // computed from no sample (a hold before the first odometry): no latency to measure
            self.without_inputs += 1;
            return None;
        }
        let stamp_ns = cmd.header.publish_time_ns;
        let mut cmd = *cmd;
        cmd.header.publish_time_ns = causal_publish_ns(&cmd, applied_ns);
        let state_wall_ns = self.clock.state_wall_of(&cmd);
        let step_wall_ns = self.clock.ring_wall(step).unwrap_or(applied_ns);
        let latency = CommandLatency::of(&cmd, state_wall_ns, applied_ns);
        let h = &mut self.per_robot[robot];
        h[0].record_ns(latency.sensor_to_command_ns);
        h[1].record_ns(latency.command_to_actuation_ns);
        h[2].record_ns(latency.end_to_end_ns);
        h[4].record_ns(latency.compute_ns);
        self.pending.push(Pending { robot, cmd, step, step_wall_ns, state_wall_ns, applied_ns, latency, stamp_ns });
        Some(latency)
    }

    /// Applied commands without latency figures: they name no input sample.
    pub fn without_inputs(&self) -> u64 {
        self.without_inputs
    }

    /// `end_to_state` of `p` and its CSV row, the reflecting state published at `published_ns`.
    fn complete(&mut self, p: Pending, published_ns: u64) {
        let end_to_state = published_ns.saturating_sub(p.state_wall_ns);
        self.per_robot[p.robot][3].record_ns(end_to_state);
        let Some(w) = self.csv.as_mut() else { return };
        let (c, l) = (&p.cmd, &p.latency);
        let r = w.serialize([
            p.robot as u64,
            c.header.seq,
            c.odom_seq,
            c.nbr_seq,
            c.odom_sample_time_ns,
            c.nbr_sample_time_ns,
            c.odom_publish_time_ns,
            c.nbr_publish_time_ns,
            c.header.publish_time_ns,
            c.compute_ns,
            p.state_wall_ns,
            p.step,
            p.applied_ns,
            l.sensor_to_command_ns,
            l.command_to_actuation_ns,
            l.end_to_end_ns,
            p.step_wall_ns,
            published_ns,
            end_to_state,
            p.stamp_ns,
        ]);
        if let Err(e) = r {
            self.csv_error.get_or_insert(e.to_string());
            self.csv = None;
        }
    }

    /// Commands applied per robot.
    pub fn applied_counts(&self) -> &[u64] {
        &self.applied
    }

    /// The histograms of robot `robot`, in [`COMMAND_KINDS`] order.
    pub fn histograms(&self, robot: usize) -> &[Histogram; 5] {
        &self.per_robot[robot]
    }

    /// Completes what is pending (the run ended before a state reflecting it went out: `now_ns`
    /// stands for it), flushes the CSV and adds the per-robot histograms to `out` (keys
    /// `robot/{i}/{kind}`).
    pub fn finish(mut self, out: &mut ProcessLatency, now_ns: u64) -> Result<(), LatencyError> {
        for p in std::mem::take(&mut self.pending) {
            self.complete(p, now_ns);
        }
        for (i, hs) in self.per_robot.iter().enumerate() {
            for (kind, h) in COMMAND_KINDS.iter().zip(hs) {
                out.histograms.insert(format!("robot/{i}/{kind}"), h.encode());
            }
        }
        out.sim_clock = self.sim_clock.points().to_vec();
        if let Some(mut w) = self.csv.take() {
            w.flush().map_err(|e| LatencyError::AppliedCsv(e.to_string()))?;
        }
        match self.csv_error {
            Some(e) => Err(LatencyError::AppliedCsv(e)),
            None => Ok(()),
        }
    }
}

/// Reading or writing the latency files of a run failed. Paths are the files concerned.
#[derive(Debug, thiserror::Error)]
pub enum LatencyError {
    #[error("histogram is not base64: {0}")]
    NotBase64(base64::DecodeError),
    /// The bytes are no HdrHistogram V2 (the deserializer's error).
    #[error("histogram does not decode: {0}")]
    Undecodable(String),
    /// A histogram of a process's file does not decode.
    #[error("{process} `{key}`: {error}")]
    Histogram { process: String, key: String, error: Box<LatencyError> },
    #[error("cannot create {}: {error}", .path.display())]
    Create { path: PathBuf, error: std::io::Error },
    #[error("cannot write {}: {error}", .path.display())]
    Write { path: PathBuf, error: std::io::Error },
    #[error("cannot read {}: {error}", .path.display())]
    Read { path: PathBuf, error: std::io::Error },
    /// A row (or the header) of `applied_commands.csv` that does not read.
    #[error("{} line {line}: {why}", .path.display())]
    BadApplied { path: PathBuf, line: u64, why: String },
    /// Writing `applied_commands.csv` failed (the first error while the run went on).
    #[error("cannot write applied_commands.csv: {0}")]
    AppliedCsv(String),
    #[error("{} is not a latency record: {error}", .path.display())]
    NotRecord { path: PathBuf, error: serde_json::Error },
    #[error("{} is not a list of host clocks: {error}", .path.display())]
    NotClocks { path: PathBuf, error: serde_json::Error },
    #[error("{} is not a latency report: {error}", .path.display())]
    NotReport { path: PathBuf, error: serde_json::Error },
}

/// Jitter and deadline misses of an event-driven loop: woken by a sample published at
/// `published_ns`, it is late when it woke more than `period_ns` after that.
#[derive(Debug, Clone)]
pub struct WakeJitter {
    period_ns: u64,
    pub hist: Histogram,
    pub misses: u64,
}

impl WakeJitter {
    /// A tracker whose deadline is one `period_ns` after the publish.
    pub fn new(period_ns: u64) -> Self {
        Self { period_ns, hist: Histogram::new(), misses: 0 }
    }

    /// The loop woke at `woke_ns` for a sample published at `published_ns`.
    pub fn woke(&mut self, published_ns: u64, woke_ns: u64) -> u64 {
        let j = woke_ns.saturating_sub(published_ns);
        self.hist.record_ns(j);
        self.misses += (j > self.period_ns) as u64;
        j
    }
}
mod clocks;
mod report;
mod sim_clock;
#[cfg(test)]
mod tests;

pub use clocks::*;
pub use report::*;
pub use sim_clock::*;
