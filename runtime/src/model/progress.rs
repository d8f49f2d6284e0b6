//! Progress along the tube (docs/MODEL.md §7.1): how far each robot has come in arc length, so
//! that a run in which nothing moves and a run that almost finished do not look the same.
//!
//! Per robot, from the arc length s of its true position (the tube projections the metrics make:
//! at least every [`crate::model::metrics::PROGRESS_EVERY`] steps, and at the end of the run):
//! progress = s − s_start, unwrapped across the seam of a closed tube (laps), frozen at
//! L − s_start once the robot passed the finishing line of an open tube.

use serde::{Deserialize, Serialize};

/// One robot's progress along the tube.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotProgress {
    /// Arc length travelled along the tube since the start (m; negative if it went backwards).
    pub progress_m: f64,
    /// Open tube: progress_m / (L − s_start), 1 once passed. Closed tube: laps, progress_m / L.
    pub fraction: f64,
    /// Closed tube: laps completed, progress_m / L (= fraction); null for an open tube.
    pub laps: Option<f64>,
    /// Mean speed along the tube (m/s): progress_m over the time it took (to passing, or the run).
    pub mean_speed_mps: f64,
    /// When the robot passed the finishing line (s); null if it did not (or the tube is closed).
    pub passed_at_s: Option<f64>,
}

/// Tracks every robot's arc-length progress step by step.
#[derive(Debug, Clone)]
pub struct ProgressTracker {
    /// Tube length L (m) and whether it is closed; set at the first observation.
    length: f64,
    closed: bool,
    /// Per robot: arc length at the start, unwrapped arc length now, last projected s (m), pass
    /// time (s).
    start: Vec<f64>,
    now: Vec<f64>,
    last_s: Vec<f64>,
    passed_at_s: Vec<Option<f64>>,
    started: bool,
}

impl ProgressTracker {
    /// A tracker for `robots` robots.
    pub fn new(robots: usize) -> Self {
        Self {
            length: 0.0,
            closed: false,
            start: vec![0.0; robots],
            now: vec![0.0; robots],
            last_s: vec![0.0; robots],
            passed_at_s: vec![None; robots],
            started: false,
        }
    }

    /// Sets the tube (length L in m, closed or open) before the first observation.
    pub fn set_tube(&mut self, length: f64, closed: bool) {
        self.length = length;
        self.closed = closed;
    }

    /// Robot `i` is active at arc length `s` (m, in [0, L) for a closed tube).
    pub fn active(&mut self, i: usize, s: f64) {
        if !self.started {
            self.start[i] = s;
            self.now[i] = s;
            self.last_s[i] = s;
            return;
        }
        let mut ds = s - self.last_s[i];
        self.last_s[i] = s;
        if self.closed {
            if ds > self.length / 2.0 {
                ds -= self.length;
            } else if ds < -self.length / 2.0 {
                ds += self.length;
            }
        }
        self.now[i] += ds;
    }

    /// Robot `i` is not active (it passed the finishing line) at time `t_s` (s).
    pub fn inactive(&mut self, i: usize, t_s: f64) {
        if self.passed_at_s[i].is_none() {
            self.passed_at_s[i] = Some(t_s);
            self.now[i] = self.length;
            if !self.started {
                self.start[i] = self.length;
            }
        }
    }

    /// Ends the observation of one step (the first one fixes the start positions).
    pub fn end_step(&mut self) {
        self.started = true;
    }

    /// Every robot's progress after a run of `elapsed_s` (s).
    pub fn robots(&self, elapsed_s: f64) -> Vec<RobotProgress> {
        (0..self.start.len()).map(|i| self.robot(i, elapsed_s)).collect()
    }

    fn robot(&self, i: usize, elapsed_s: f64) -> RobotProgress {
        let progress_m = self.now[i] - self.start[i];
        let to_go = self.length - self.start[i];
        let fraction = if self.closed {
            progress_m / self.length
        } else if self.passed_at_s[i].is_some() {
            1.0
        } else if to_go > 0.0 {
            progress_m / to_go
        } else {
            0.0
        };
        let took = self.passed_at_s[i].unwrap_or(elapsed_s);
        let mean_speed_mps = if took > 0.0 { progress_m / took } else { 0.0 };
        let laps = self.closed.then_some(fraction);
        RobotProgress { progress_m, fraction, laps, mean_speed_mps, passed_at_s: self.passed_at_s[i] }
    }
}

/// The median of `xs` (mean of the middle two for an even count); 0 for none.
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_tube_counts_laps_across_the_seam() {
        let mut p = ProgressTracker::new(1);
        p.set_tube(10.0, true);
        let mut s = 9.0;
        p.active(0, s);
        p.end_step();
        for _ in 0..250 {
            s = (s + 0.1) % 10.0;
            p.active(0, s);
            p.end_step();
        }
        let r = &p.robots(25.0)[0];
        assert!((r.progress_m - 25.0).abs() < 1e-9, "{r:?}");
        assert!((r.fraction - 2.5).abs() < 1e-9);
        assert_eq!(r.laps, Some(r.fraction));
        assert!((r.mean_speed_mps - 1.0).abs() < 1e-9);
        assert_eq!(r.passed_at_s, None);
    }

    #[test]
    fn open_tube_freezes_at_the_finishing_line() {
        let mut p = ProgressTracker::new(2);
        p.set_tube(10.0, false);
        p.active(0, 2.0);
        p.active(1, -1.0);
        p.end_step();
        p.active(0, 9.0);
        p.active(1, 0.0);
        p.end_step();
        p.inactive(0, 4.0);
        p.active(1, 1.5);
        p.end_step();
        p.inactive(0, 5.0);
        let r = p.robots(8.0);
        assert_eq!(
            r[0],
            RobotProgress { progress_m: 8.0, fraction: 1.0, laps: None, mean_speed_mps: 2.0, passed_at_s: Some(4.0) }
        );
        assert!((r[1].progress_m - 2.5).abs() < 1e-12);
        assert!((r[1].fraction - 2.5 / 11.0).abs() < 1e-12);
        assert!((r[1].mean_speed_mps - 2.5 / 8.0).abs() < 1e-12);
    }

    #[test]
    fn median_of_odd_even_and_none() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }
}
