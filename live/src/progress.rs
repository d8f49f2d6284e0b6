//! The live status line of a run: what the world's snapshots (`summary.partial.json`,
//! `stats/world.json`, every 0.5 s) and the recorder's progress topic say so far, one
//! refreshing terminal line, plus the fault events the moment a snapshot shows them.
//!
//! [`Progress`] is the line's data; each field renders as one [`Segment`], so a new figure is
//! one more field and one more entry in [`Progress::segments`].

use std::collections::HashSet;
use std::path::Path;

use swarm_runtime::model::faults::FaultEvent;
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::report::stats::ProcessStats;

/// What the status line shows: the run's figures so far.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Progress {
    /// Simulated time so far (s).
    pub sim_s: f64,
    /// Simulated duration of the run (s).
    pub duration_s: f64,
    /// Robots that passed the finishing line.
    pub passed: usize,
    /// Robots of the run.
    pub robots: usize,
    /// Pair-onsets of ‖p_i − p_j‖ < 2 r_s so far.
    pub collisions: u64,
    /// Minimum of d_t,all so far (m, ≤ 0).
    pub dt_all_min: f64,
    /// The world's deadline misses so far (realtime pacing).
    pub world_misses: u64,
    /// Samples the recorder lost so far (`None`: no recorder, or nothing heard from it yet).
    pub recorder_lost: Option<u64>,
    /// The swarm's median progress along the tube so far (`None` before the first snapshot):
    /// open tube, fraction of the way to the finishing line; closed tube, laps (docs/MODEL.md §7.1).
    pub median_progress: Option<MedianProgress>,
}

/// The swarm's median progress, as the summary gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MedianProgress {
    /// Open tube: fraction of the way (0..1).
    Fraction(f64),
    /// Closed tube: laps.
    Laps(f64),
}

/// One labelled figure of the status line.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub label: &'static str,
    pub value: String,
}

impl Progress {
    /// The figures of the line, in order.
    pub fn segments(&self) -> Vec<Segment> {
        let seg = |label, value| Segment { label, value };
        let mut v = vec![
            seg("t", format!("{:.1}/{:.0} s", self.sim_s, self.duration_s)),
            seg("passed", format!("{}/{}", self.passed, self.robots)),
            seg("collisions", self.collisions.to_string()),
            seg("min d_t,all", format!("{:.3} m", self.dt_all_min)),
            seg("world misses", self.world_misses.to_string()),
        ];
        match self.median_progress {
            Some(MedianProgress::Fraction(f)) => v.insert(2, seg("median progress", format!("{:.0} %", 100.0 * f))),
            Some(MedianProgress::Laps(l)) => v.insert(2, seg("median progress", format!("{l:.2} laps"))),
            None => {}
        }
        if let Some(l) = self.recorder_lost {
            v.push(seg("rec lost", l.to_string()));
        }
        v
    }

    /// The status line (no newline, no terminal control).
    pub fn line(&self) -> String {
        self.segments().iter().map(|s| format!("{} {}", s.label, s.value)).collect::<Vec<_>>().join(" · ")
    }

    /// Takes what the world's snapshots in `run_dir` say (missing or half-written files change
    /// nothing); the world's statistics snapshot, if there is one.
    pub fn update_from(&mut self, run_dir: &Path) -> Option<ProcessStats> {
        // the final summary once the world finished, its snapshot before
        let summary = read_json::<Summary>(&run_dir.join("summary.json"))
            .or_else(|| read_json::<Summary>(&run_dir.join("summary.partial.json")));
        if let Some(s) = summary {
            self.take_summary(&s);
        }
        let world = read_json::<ProcessStats>(&run_dir.join("stats").join("world.json"))?;
        self.world_misses = world.deadline_misses;
        Some(world)
    }

    /// Takes the summary's figures.
    pub fn take_summary(&mut self, s: &Summary) {
        self.sim_s = s.duration_s;
        self.passed = s.passed;
        self.collisions = s.collisions;
        self.dt_all_min = s.dt_all_min;
        let closed = s.progress.iter().any(|p| p.laps.is_some());
        let m = s.median_progress_fraction;
        self.median_progress = Some(if closed { MedianProgress::Laps(m) } else { MedianProgress::Fraction(m) });
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Prints fault events once each, as snapshots reveal them.
#[derive(Debug, Default)]
pub struct EventFeed {
    seen: HashSet<String>,
}

impl EventFeed {
    /// The events of `events` not printed before, as lines.
    pub fn fresh(&mut self, events: &[FaultEvent]) -> Vec<String> {
        events.iter().map(|e| e.to_string()).filter(|l| self.seen.insert(l.clone())).collect()
    }
}

/// The refreshing status line on the terminal (stdout), drawn by `indicatif`: other output
/// goes above it ([`Self::print_above`]) or is written with the line out of the way
/// ([`Self::suspend`]), so the two never mix on one line.
pub struct StatusLine {
    bar: indicatif::ProgressBar,
    shown: bool,
}

impl Default for StatusLine {
    fn default() -> Self {
        let bar = indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stdout());
        bar.set_style(indicatif::ProgressStyle::with_template("{msg}").expect("static template"));
        StatusLine { bar, shown: false }
    }
}

impl StatusLine {
    /// Redraws the line.
    pub fn draw(&mut self, line: &str) {
        self.bar.set_message(line.to_string());
        self.shown = true;
    }

    /// Prints `text` on stdout above the line.
    pub fn print_above(&mut self, text: &str) {
        if self.shown {
            self.bar.println(text);
        } else {
            println!("{text}");
        }
    }

    /// Runs `f` (which writes to the terminal) with the line cleared, and redraws it after.
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        self.bar.suspend(f)
    }

    /// Leaves the last line on the terminal and moves to the next.
    pub fn finish(&mut self) {
        if self.shown {
            self.bar.abandon();
            println!();
            self.shown = false;
        }
    }
}

/// `true` when standard output is a terminal.
pub fn stdout_is_terminal() -> bool {
    use std::io::IsTerminal;
    std::io::stdout().is_terminal()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_has_every_figure() {
        let p = Progress {
            sim_s: 12.34,
            duration_s: 60.0,
            passed: 2,
            robots: 6,
            collisions: 1,
            dt_all_min: -0.0123,
            world_misses: 3,
            recorder_lost: Some(0),
            median_progress: Some(MedianProgress::Fraction(0.456)),
        };
        assert_eq!(
            p.line(),
            "t 12.3/60 s · passed 2/6 · median progress 46 % · collisions 1 · min d_t,all -0.012 m · world misses 3 · rec lost 0"
        );
        assert!(!Progress { recorder_lost: None, ..p }.line().contains("rec lost"));
        let laps = Progress { median_progress: Some(MedianProgress::Laps(1.25)), ..p.clone() };
        assert!(laps.line().contains("median progress 1.25 laps"));
        assert!(!Progress { median_progress: None, ..p }.line().contains("median progress"));
    }

    #[test]
    fn events_are_fresh_once() {
        let e = FaultEvent::at(1_000_000_000, Some(2), swarm_runtime::model::faults::FaultKind::Fallback, "x");
        let mut f = EventFeed::default();
        assert_eq!(f.fresh(std::slice::from_ref(&e)).len(), 1);
        assert!(f.fresh(&[e]).is_empty());
    }
}
