//! `events.json` on one time base (docs/MODEL.md §5.1): every entry's `t_s` is simulated time,
//! and `wall_s` beside it the wall time since the common start (CLOCK_MONOTONIC of this host,
//! seconds; negative before the start). The processes note their events at simulated time; the
//! launcher notes its own (a process failed, a restart failed) at the wall time it saw them:
//! those get the simulated time of the newest state the world had published by then, from the
//! world's map of simulated against wall time (`latency/world.json` `sim_clock`, one point per
//! 10 ms of wall time at least). Without that map (no world on this host, as on the agents host
//! of a split run, or a world killed before it wrote it): realtime, the simulated time is the
//! wall time since the start (the realtime world integrates step k at t0 + k·dt); lock-step,
//! the simulated time the world's last snapshot (`summary.partial.json`) had reached, 0 if none.

use std::path::Path;

use serde::Serialize;
use swarm_runtime::model::faults::FaultEvent;
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::Stepping;
use swarm_runtime::report::latency::{read_sim_clock, sim_at_wall, wall_at_sim};

/// One entry of `events.json`: the event (`t_s` simulated) and its wall time.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct EventEntry {
    #[serde(flatten)]
    pub event: FaultEvent,
    /// Wall time since the common start (s); absent when it cannot be known (an event of a
    /// process at a simulated time the world's map does not reach).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
}

/// What maps the run's wall and simulated times.
pub(crate) struct TimeBase {
    /// The world's map (simulated ns, CLOCK_MONOTONIC ns), oldest first.
    points: Vec<[u64; 2]>,
    /// The common start (CLOCK_MONOTONIC ns of this host); 0 if the run never started.
    t0_ns: u64,
    stepping: Stepping,
    /// Lock-step without a map: the simulated time of the world's last snapshot (ns).
    last_snapshot_ns: u64,
}

impl TimeBase {
    /// The time base of the run in `dir`, started at `t0_ns`.
    pub(crate) fn of(dir: &Path, t0_ns: u64, stepping: Stepping) -> Self {
        let last_snapshot_ns = ["summary.json", "summary.partial.json"]
            .iter()
            .filter_map(|f| std::fs::read_to_string(dir.join(f)).ok())
            .filter_map(|t| serde_json::from_str::<Summary>(&t).ok())
            .map(|s| (s.duration_s.max(0.0) * 1e9) as u64)
            .next()
            .unwrap_or(0);
        Self { points: read_sim_clock(dir), t0_ns, stepping, last_snapshot_ns }
    }

    fn wall_s(&self, mono_ns: u64) -> f64 {
        (mono_ns as i128 - self.t0_ns as i128) as f64 * 1e-9
    }

    /// A launcher event noticed at CLOCK_MONOTONIC `mono_ns` (its `t_s` is replaced by the
    /// simulated time of then, module doc).
    pub(crate) fn launcher_event(&self, mut event: FaultEvent, mono_ns: u64) -> EventEntry {
        let sim_ns = if self.t0_ns == 0 {
            0
        } else if !self.points.is_empty() {
            sim_at_wall(&self.points, mono_ns)
        } else if self.stepping.is_lockstep() {
            self.last_snapshot_ns
        } else {
            mono_ns.saturating_sub(self.t0_ns)
        };
        event.t_s = sim_ns as f64 * 1e-9;
        EventEntry { event, wall_s: Some(self.wall_s(mono_ns)) }
    }

    /// An event a process noted at simulated time `event.t_s`: its wall time from the map
    /// (realtime without a map: the simulated time itself).
    pub(crate) fn process_event(&self, event: FaultEvent) -> EventEntry {
        let sim_ns = (event.t_s.max(0.0) * 1e9).round() as u64;
        let wall_s = match wall_at_sim(&self.points, sim_ns) {
            Some(w) => Some(self.wall_s(w)),
            None if !self.stepping.is_lockstep() && self.t0_ns != 0 => Some(event.t_s),
            None => None,
        };
        EventEntry { event, wall_s }
    }
}

/// Sorts entries like [`swarm_runtime::model::faults::sort_events`]: by simulated time, robot,
/// name.
pub(crate) fn sort_entries(entries: &mut [EventEntry]) {
    entries.sort_by(|a, b| {
        let (a, b) = (&a.event, &b.event);
        a.t_s.total_cmp(&b.t_s).then(a.robot.cmp(&b.robot)).then_with(|| a.event.as_str().cmp(b.event.as_str()))
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::model::faults::FaultKind;

    fn ev(t_s: f64) -> FaultEvent {
        FaultEvent { t_s, robot: None, event: FaultKind::ProcessFailed, detail: String::new() }
    }

    #[test]
    fn launcher_events_get_the_simulated_time_of_the_newest_published_state() {
        // lock-step, 10× real time from t0 = 5 s: state at sim 1 s went out 0.1 s after t0
        let t0 = 5_000_000_000;
        let points = vec![[0, t0], [1_000_000_000, t0 + 100_000_000], [2_000_000_000, t0 + 200_000_000]];
        let b = TimeBase { points, t0_ns: t0, stepping: Stepping::Lockstep, last_snapshot_ns: 0 };
        let e = b.launcher_event(ev(99.0), t0 + 150_000_000);
        assert_eq!(e.event.t_s, 1.0);
        assert!((e.wall_s.unwrap() - 0.15).abs() < 1e-9);
        let before = b.launcher_event(ev(0.0), t0 - 1_000_000_000);
        assert_eq!((before.event.t_s, before.wall_s), (0.0, Some(-1.0)), "before the start");
        let p = b.process_event(ev(1.5));
        assert_eq!(p.event.t_s, 1.5);
        assert!((p.wall_s.unwrap() - 0.15).abs() < 1e-9, "interpolated: {:?}", p.wall_s);
        let json = serde_json::to_value(&p).unwrap();
        assert_eq!(json["t_s"], 1.5);
        assert_eq!(json["event"], "process_failed");
        assert!(json["wall_s"].is_number(), "{json}");
    }

    #[test]
    fn without_the_worlds_map_realtime_is_the_wall_clock_and_lockstep_the_last_snapshot() {
        let t0 = 1_000;
        let rt = TimeBase { points: vec![], t0_ns: t0, stepping: Stepping::Realtime, last_snapshot_ns: 0 };
        assert_eq!(rt.launcher_event(ev(0.0), t0 + 2_500_000_000).event.t_s, 2.5);
        assert_eq!(rt.process_event(ev(0.7)).wall_s, Some(0.7));
        let ls = TimeBase { points: vec![], t0_ns: t0, stepping: Stepping::Lockstep, last_snapshot_ns: 3_000_000_000 };
        assert_eq!(ls.launcher_event(ev(0.0), t0 + 1).event.t_s, 3.0);
        assert_eq!(ls.process_event(ev(0.7)).wall_s, None);
        let never = TimeBase { points: vec![], t0_ns: 0, stepping: Stepping::Realtime, last_snapshot_ns: 0 };
        assert_eq!(never.launcher_event(ev(4.0), 123).event.t_s, 0.0, "a run that never started");
    }

    #[test]
    fn entries_sort_like_events() {
        let mut v = vec![EventEntry { event: ev(2.0), wall_s: None }, EventEntry { event: ev(1.0), wall_s: Some(0.1) }];
        sort_entries(&mut v);
        assert_eq!(v[0].event.t_s, 1.0);
    }
}
