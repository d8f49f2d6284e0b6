//! Run metrics (docs/MODEL.md §7), accumulated step by step from the true state. The reference simulation
//! and the multi-process world feed the same accumulator, so their summaries are comparable.
//!
//! A robot's true position is projected on the tube only when its step needs it
//! ([`CertifiedSkips`]): when d_t > r_s is not certified from the foot of its last projection
//! (then the step's d_t counts), and at least every [`PROGRESS_EVERY`] steps for its progress.
//! A certified step has no boundary violation and adds exactly +0.0 to d_t,all, so every figure
//! but the progress is the one of a projection every step, bit for bit; the progress sums the
//! increments of s over the projected steps instead of over every step (the same telescoping
//! sum, so it differs in the last bits only, docs/MODEL.md §7.1).

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::model::progress::{median, ProgressTracker, RobotProgress};
use crate::model::tube::{CertifiedSkips, CurveTube};
use crate::wire::msg::{RobotTruth, FLAG_ACTIVE};
use nalgebra::Vector2;

/// Most steps between two projections of an active robot for its progress: the s of its true
/// position is unwrapped over at most this many steps (20 ms at the 1 ms step, one control
/// period of the built-in scenarios), valid while it moves less than L/2 along a closed tube in
/// that time.
pub const PROGRESS_EVERY: u64 = 20;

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
    /// The feet of the robots' last projections and the certificates that skip one.
    skips: CertifiedSkips,
    /// Per robot: its newest observed position whose s the progress does not hold yet (the
    /// steps after its last projection); folded in by [`Metrics::summary`].
    unfolded: Vec<Option<Vector2<f64>>>,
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
            skips: CertifiedSkips::new(robots),
            unfolded: vec![None; robots],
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
        let for_progress = (self.steps - 1).is_multiple_of(PROGRESS_EVERY);
        for (i, r) in robots.iter().enumerate() {
            if r.active & FLAG_ACTIVE == 0 {
                self.progress.inactive(i, now_s);
                self.unfolded[i] = None;
                continue;
            }
            active += 1;
            self.active_steps += 1;
            let p = Vector2::from(r.p);
            let pr = if for_progress {
                Some(self.skips.project(tube, i, &p))
            } else {
                self.skips.unless_clear(tube, i, &p, self.r_s)
            };
            let Some(pr) = pr else {
                // Certified d_t > r_s: no violation, and (d_t − r_s).min(0.0) would add +0.0 to
                // d_t,all, which never is −0.0 (it starts at +0.0 and only negative terms move
                // it), so skipping the addition changes no bit.
                self.unfolded[i] = Some(p);
                continue;
            };
            self.progress.active(i, pr.s);
            self.unfolded[i] = None;
            let d_t = pr.d_t;
            dt_all += (d_t - self.r_s).min(0.0);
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

    /// The summary; `tube` is the one observed, `scenario`, `controller`, `seed`, `robots`,
    /// `mode` describe the run. The progress includes the positions observed since each robot's
    /// last projection (projected here).
    pub fn summary(
        &self,
        tube: &CurveTube,
        scenario: &str,
        controller: &str,
        seed: u64,
        robots: usize,
        mode: &str,
    ) -> Summary {
        let hex: String = self.digest.clone().finalize().iter().map(|b| format!("{b:02x}")).collect();
        let duration_s = self.steps as f64 * self.dt;
        let mut tracker = self.progress.clone();
        for (i, p) in self.unfolded.iter().enumerate() {
            if let Some(p) = p {
                tracker.active(i, tube.project(p).s);
            }
        }
        let progress = tracker.robots(duration_s);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::scenario::Scenario;

    /// Truth tables of robots weaving along `tube` (some beyond the wall, open tubes' robots
    /// retiring past the line, a fast one), `steps` steps of 1 ms.
    fn weaving(tube: &CurveTube, robots: usize, steps: usize) -> Vec<Vec<RobotTruth>> {
        let mut passed = vec![false; robots];
        (1..=steps)
            .map(|k| {
                (0..robots)
                    .map(|i| {
                        let speed = if i == robots - 1 { 3.0 } else { 0.6 + 0.1 * i as f64 };
                        let s = 0.5 + speed * k as f64 * 1e-3;
                        let amp = [0.0, 0.4, 0.75, 0.95, 1.2][i % 5];
                        let off = amp * (1.7 * s + i as f64).sin() * tube.half_width(s);
                        let p = tube.point(s) + tube.normal(s) * off;
                        passed[i] |= tube.has_passed(&p);
                        let active = if passed[i] { 0 } else { FLAG_ACTIVE };
                        RobotTruth { p: [p.x, p.y], v: [speed, 0.0], active, ..Default::default() }
                    })
                    .collect()
            })
            .collect()
    }

    /// The same accumulator with a projection of every active robot every step (the metrics
    /// before the certified skips): d_t,all, violations, progress.
    fn reference(tables: &[Vec<RobotTruth>], tube: &CurveTube, r_s: f64) -> (f64, f64, u64, Vec<RobotProgress>) {
        let n = tables[0].len();
        let mut progress = ProgressTracker::new(n);
        progress.set_tube(tube.length(), tube.closed());
        let (mut integral, mut min, mut violating) = (0.0f64, 0.0f64, 0u64);
        for (k, t) in tables.iter().enumerate() {
            let mut dt_all = 0.0;
            for (i, r) in t.iter().enumerate() {
                if r.active & FLAG_ACTIVE == 0 {
                    progress.inactive(i, (k + 1) as f64 * 1e-3);
                    continue;
                }
                let pr = tube.project_uncached(&r.p.into());
                progress.active(i, pr.s);
                dt_all += (pr.d_t - r_s).min(0.0);
                violating += (pr.d_t < r_s) as u64;
            }
            progress.end_step();
            integral += dt_all.abs() * 1e-3;
            min = min.min(dt_all);
        }
        (integral, min, violating, progress.robots(tables.len() as f64 * 1e-3))
    }

    /// With the skips, every figure but the progress is bit for bit that of a projection every
    /// step, and the progress within rounding; the skips did skip.
    #[test]
    fn skipped_projections_change_no_figure() {
        for sc in [Scenario::paper_sim(), Scenario::robotarium()] {
            let prep = sc.prepare().unwrap();
            let tube = &prep.tube;
            let r_s = sc.controller.r_s;
            let steps = if tube.closed() { 12_000 } else { 40_000 };
            let tables = weaving(tube, 7, steps);
            let mut m = Metrics::new(7, r_s, 1e-3, true);
            for t in &tables {
                m.observe(t, tube);
            }
            let got = m.summary(tube, "s", "c", 1, 7, "m");
            let (integral, min, violating, progress) = reference(&tables, tube, r_s);
            assert!(violating > 0 && integral > 0.0, "{}: the robots never left the tube", sc.name);
            assert_eq!(got.dt_all_integral.to_bits(), integral.to_bits(), "{}", sc.name);
            assert_eq!(got.dt_all_min.to_bits(), min.to_bits(), "{}", sc.name);
            assert_eq!(m.violating_steps, violating, "{}", sc.name);
            assert_eq!(got.passed > 0, !tube.closed(), "{}", sc.name);
            let projections = m.skips.projections();
            assert!(projections * 3 < m.active_steps, "{}: {projections} in {} steps", sc.name, m.active_steps);
            for (a, b) in got.progress.iter().zip(&progress) {
                assert_eq!(a.passed_at_s, b.passed_at_s, "{}", sc.name);
                assert!((a.progress_m - b.progress_m).abs() < 1e-9, "{}: {a:?} vs {b:?}", sc.name);
                assert!((a.progress_m - b.progress_m).abs() <= 1e-12 * b.progress_m.abs().max(1.0));
            }
            // the fast robot's progress is that of its last position, not of its last projection
            let last = &got.progress[6];
            assert!(last.passed_at_s.is_some() || (last.progress_m - 3.0 * steps as f64 * 1e-3).abs() < 0.1);
        }
    }
}
