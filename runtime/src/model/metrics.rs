//! Run metrics (docs/MODEL.md §7), accumulated step by step from the true state. The reference simulation
//! and the multi-process world feed the same accumulator, so their summaries are comparable.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::msg::{RobotTruth, FLAG_ACTIVE};
use crate::progress::{median, ProgressTracker, RobotProgress};
use crate::tube::CurveTube;

/// The summary of a run: exactly the fields of docs/MODEL.md §7.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    pub seed: u64,
    pub robots: usize,
    /// Simulated time actually run (s): the duration, or less once every robot passed.
    pub duration_s: f64,
    /// `sim`, `realtime` or `lockstep`.
    pub mode: String,
    /// ∫|d_t,all| dt (m·s), d_t,all = Σ_i min(d_t,i − r_s, 0) over active robots.
    pub dt_all_integral: f64,
    /// Minimum of d_t,all over the run (m, ≤ 0).
    pub dt_all_min: f64,
    /// Smallest distance between two active robots over the run (m); null with < 2 robots.
    pub min_separation_m: Option<f64>,
    /// Number of pair-onsets of ‖p_i − p_j‖ < 2 r_s.
    pub collisions: u64,
    /// Fraction of active robot-steps with d_t,i < r_s.
    pub boundary_violation_fraction: f64,
    /// Number of robots that passed the finishing line.
    pub passed: usize,
    /// Time at which the last robot passed (s), null if not all passed.
    pub all_passed_at_s: Option<f64>,
    /// The swarm's median progress along the tube (m), over every robot (§7.1).
    #[serde(default)]
    pub median_progress_m: f64,
    /// The swarm's median progress fraction (open tube: of the way to the finishing line; closed
    /// tube: laps).
    #[serde(default)]
    pub median_progress_fraction: f64,
    /// Mean over the robots of the mean speed along the tube (m/s).
    #[serde(default)]
    pub mean_speed_along_tube_mps: f64,
    /// Each robot's progress along the tube, in robot order.
    #[serde(default)]
    pub progress: Vec<RobotProgress>,
    /// SHA-256 (hex) of the little-endian bytes of every robot's true p and v after every
    /// physics step, in step then robot order.
    pub trajectory_digest: String,
}

/// Accumulates the metrics of one run.
#[derive(Debug, Clone)]
pub struct Metrics {
    r_s: f64,
    dt: f64,
    steps: u64,
    dt_all_integral: f64,
    dt_all_min: f64,
    min_sep: f64,
    collisions: u64,
    in_contact: Vec<bool>,
    active_steps: u64,
    violating_steps: u64,
    passed: usize,
    all_passed_at_s: Option<f64>,
    digest: Sha256,
    progress: ProgressTracker,
    /// d_t,all after each step (kept only when asked for).
    series: Option<Vec<f64>>,
}

impl Metrics {
    /// An accumulator for `robots` robots with safety radius `r_s` (m) and step `dt` (s).
    pub fn new(robots: usize, r_s: f64, dt: f64, keep_series: bool) -> Self {
        Self {
            r_s,
            dt,
            steps: 0,
            dt_all_integral: 0.0,
            dt_all_min: 0.0,
            min_sep: f64::INFINITY,
            collisions: 0,
            in_contact: vec![false; robots * robots.saturating_sub(1) / 2],
            active_steps: 0,
            violating_steps: 0,
            passed: 0,
            all_passed_at_s: None,
            digest: Sha256::new(),
            progress: ProgressTracker::new(robots),
            series: keep_series.then(Vec::new),
        }
    }

    /// Observes the state after one physics step (`robots` = the truth table, all robots).
    pub fn observe(&mut self, robots: &[RobotTruth], tube: &CurveTube) {
        self.steps += 1;
        if self.steps == 1 {
            self.progress.set_tube(tube.length(), tube.closed());
        }
        // The same bytes in the same order, handed to the hash a block of robots at a time
        // (SHA-256 of a message does not depend on how its updates split it).
        const PER_UPDATE: usize = 32;
        let mut buf = [0u8; 32 * PER_UPDATE];
        for group in robots.chunks(PER_UPDATE) {
            for (r, b) in group.iter().zip(buf.chunks_exact_mut(32)) {
                b[0..8].copy_from_slice(&r.p[0].to_le_bytes());
                b[8..16].copy_from_slice(&r.p[1].to_le_bytes());
                b[16..24].copy_from_slice(&r.v[0].to_le_bytes());
                b[24..32].copy_from_slice(&r.v[1].to_le_bytes());
            }
            self.digest.update(&buf[..32 * group.len()]);
        }
        let mut dt_all = 0.0;
        let mut active = 0usize;
        let now_s = self.steps as f64 * self.dt;
        for (i, r) in robots.iter().enumerate() {
            if r.active & FLAG_ACTIVE == 0 {
                self.progress.inactive(i, now_s);
                continue;
            }
            active += 1;
            let pr = tube.project(&r.p.into());
            self.progress.active(i, pr.s);
            let d_t = pr.d_t;
            dt_all += (d_t - self.r_s).min(0.0);
            self.active_steps += 1;
            if d_t < self.r_s {
                self.violating_steps += 1;
            }
        }
        self.progress.end_step();
        self.dt_all_integral += dt_all.abs() * self.dt;
        self.dt_all_min = self.dt_all_min.min(dt_all);
        if let Some(s) = &mut self.series {
            s.push(dt_all);
        }
        let n = robots.len();
        self.observe_pairs(robots);
        let passed = n - active;
        if passed > self.passed {
            self.passed = passed;
            if passed == n && self.all_passed_at_s.is_none() {
                self.all_passed_at_s = Some(self.steps as f64 * self.dt);
            }
        }
    }

    /// Minimum separation and collision onsets over every pair of active robots.
    fn observe_pairs(&mut self, robots: &[RobotTruth]) {
        let n = robots.len();
        let mut pair = 0;
        for i in 0..n {
            for j in (i + 1)..n {
                let (a, b) = (&robots[i], &robots[j]);
                let both = a.active & b.active & FLAG_ACTIVE != 0;
                let contact = if both {
                    let d = ((a.p[0] - b.p[0]).powi(2) + (a.p[1] - b.p[1]).powi(2)).sqrt();
                    self.min_sep = self.min_sep.min(d);
                    d < 2.0 * self.r_s
                } else {
                    false
                };
                if contact && !self.in_contact[pair] {
                    self.collisions += 1;
                }
                self.in_contact[pair] = contact;
                pair += 1;
            }
        }
    }

    /// Number of steps observed.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The d_t,all series, if kept.
    pub fn series(&self) -> Option<&[f64]> {
        self.series.as_deref()
    }

    /// The summary; `scenario`, `controller`, `seed`, `robots`, `mode` describe the run.
    pub fn summary(&self, scenario: &str, controller: &str, seed: u64, robots: usize, mode: &str) -> Summary {
        let hex: String = self.digest.clone().finalize().iter().map(|b| format!("{b:02x}")).collect();
        let duration_s = self.steps as f64 * self.dt;
        let progress = self.progress.robots(duration_s);
        let of = |f: fn(&RobotProgress) -> f64| progress.iter().map(f).collect::<Vec<f64>>();
        let speeds = of(|p| p.mean_speed_mps);
        Summary {
            scenario: scenario.to_string(),
            controller: controller.to_string(),
            seed,
            robots,
            duration_s,
            mode: mode.to_string(),
            dt_all_integral: self.dt_all_integral,
            dt_all_min: self.dt_all_min,
            min_separation_m: self.min_sep.is_finite().then_some(self.min_sep),
            collisions: self.collisions,
            boundary_violation_fraction: if self.active_steps == 0 {
                0.0
            } else {
                self.violating_steps as f64 / self.active_steps as f64
            },
            passed: self.passed,
            all_passed_at_s: self.all_passed_at_s,
            median_progress_m: median(&of(|p| p.progress_m)),
            median_progress_fraction: median(&of(|p| p.fraction)),
            mean_speed_along_tube_mps: if speeds.is_empty() {
                0.0
            } else {
                speeds.iter().sum::<f64>() / speeds.len() as f64
            },
            progress,
            trajectory_digest: hex,
        }
    }
}
