//! The data of a run's figures, with no drawing: taken from a recording and its scenario, the
//! run metrics recomputed from the recorded truth.

use swarm_record::Recording;
use swarm_runtime::model::metrics::{Metrics, Summary};
use swarm_runtime::model::scenario::Prepared;
use swarm_runtime::wire::msg::{Command, FLAG_ACTIVE};

/// What the run figures need, taken from a recording and its scenario.
pub struct RunData {
    /// Sample times of the truth samples (s).
    pub t: Vec<f64>,
    /// positions\[k\]\[i\]: robot i's true position at truth sample k.
    pub positions: Vec<Vec<[f64; 2]>>,
    /// active\[k\]\[i\].
    pub active: Vec<Vec<bool>>,
    /// drift\[k\]\[i\] = ‖p̂ − p‖ (m).
    pub drift: Vec<Vec<f64>>,
    /// d_t,all after each physics step (time t\[k+1\]), from the run metrics.
    pub dt_all: Vec<f64>,
    /// The metrics summary recomputed from the recorded truth.
    pub summary: Summary,
    /// Per command: (sensor_to_command µs, compute µs).
    pub latencies: Vec<(f64, f64)>,
    pub r_s: f64,
    pub title: String,
}

/// sensor_to_command of one command: its newest input sample's publish → its publish (ns).
pub fn sensor_to_command_ns(c: &Command) -> u64 {
    c.header.publish_time_ns.saturating_sub(c.odom_publish_time_ns.max(c.nbr_publish_time_ns))
}

/// Recomputes the run metrics from the recorded truth: the states after each step are the truth
/// samples from the second one on (the first is the start state). Returns the summary and the
/// d_t,all series.
pub fn metrics_from_recording(rec: &Recording, prep: &Prepared, mode: &str) -> (Summary, Vec<f64>) {
    let sc = &prep.scenario;
    let n = rec.robots();
    let mut m = Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, true);
    for t in rec.truth.iter().skip(1) {
        m.observe(&t.robots, &prep.tube);
    }
    let summary = m.summary(&prep.tube, &sc.name, sc.controller.kind.as_str(), sc.seed, n, mode);
    (summary, m.series().map(<[f64]>::to_vec).unwrap_or_default())
}

impl RunData {
    /// Extracts the figure data from a recording.
    pub fn new(rec: &Recording, prep: &Prepared) -> Self {
        let sc = &prep.scenario;
        let mode = rec.metadata.get("swarm").and_then(|m| m.get("mode")).cloned().unwrap_or_else(|| "realtime".into());
        let (summary, dt_all) = metrics_from_recording(rec, prep, &mode);
        let t = rec.truth.iter().map(|s| s.header.sample_time_ns as f64 * 1e-9).collect();
        let positions = rec.truth.iter().map(|s| s.robots.iter().map(|r| r.p).collect()).collect();
        let active = rec.truth.iter().map(|s| s.robots.iter().map(|r| r.active & FLAG_ACTIVE != 0).collect()).collect();
        let drift = rec.truth.iter().map(|s| s.robots.iter().map(|r| r.drift[0].hypot(r.drift[1])).collect()).collect();
        let latencies = rec
            .commands
            .iter()
            .flatten()
            .map(|c| (sensor_to_command_ns(c) as f64 * 1e-3, c.compute_ns as f64 * 1e-3))
            .collect();
        let title = format!(
            "{} · {} controller · seed {} · {} robots · {}",
            sc.name,
            sc.controller.kind.as_str(),
            sc.seed,
            rec.robots(),
            mode
        );
        Self { t, positions, active, drift, dt_all, summary, latencies, r_s: sc.controller.r_s, title }
    }
}
