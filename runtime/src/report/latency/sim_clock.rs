//! The world's simulated time against its host's CLOCK_MONOTONIC: a sparse map the world keeps
//! as it publishes its steps and writes with its latency record (`latency/world.json`
//! `sim_clock`), so that the launcher can put its own events, noticed in wall time, on the
//! run's one time base of `events.json`, simulated time, and give every event its wall time
//! beside it (docs/MODEL.md §5.1, "one time base").

use super::*;

/// Points of ([`SimClock::point`]) simulated time of a step, CLOCK_MONOTONIC when the world
/// started publishing it), oldest first: one at least every [`SimClock::SPACING_NS`] of wall
/// time (doubled whenever [`SimClock::MAX_POINTS`] are reached: a long run keeps a coarser map).
#[derive(Debug, Clone)]
pub struct SimClock {
    points: Vec<[u64; 2]>,
    spacing_ns: u64,
}

impl Default for SimClock {
    fn default() -> Self {
        Self::new()
    }
}

impl SimClock {
    /// Wall time between two points at first (ns).
    pub const SPACING_NS: u64 = 10_000_000;
    /// Points kept at most.
    pub const MAX_POINTS: usize = 1 << 15;

    /// An empty map.
    pub fn new() -> Self {
        Self { points: Vec::new(), spacing_ns: Self::SPACING_NS }
    }

    /// The state of simulated time `t_ns` went out from `wall_ns` on. Keeps the first, and one
    /// more whenever the spacing of wall time passed since the newest kept.
    pub fn point(&mut self, t_ns: u64, wall_ns: u64) {
        if let Some(&[_, w]) = self.points.last() {
            if wall_ns < w.saturating_add(self.spacing_ns) {
                return;
            }
        }
        if self.points.len() >= Self::MAX_POINTS {
            let mut k = 0;
            self.points.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            self.spacing_ns = self.spacing_ns.saturating_mul(2);
        }
        self.points.push([t_ns, wall_ns]);
    }

    /// The points kept.
    pub fn points(&self) -> &[[u64; 2]] {
        &self.points
    }
}

/// Simulated time (ns) of the newest state published at or before `wall_ns` according to
/// `points` ([`SimClock`]; to within its spacing); 0 before the first.
pub fn sim_at_wall(points: &[[u64; 2]], wall_ns: u64) -> u64 {
    let k = points.partition_point(|p| p[1] <= wall_ns);
    if k == 0 {
        0
    } else {
        points[k - 1][0]
    }
}

/// CLOCK_MONOTONIC (ns) at which the state of simulated time `t_ns` went out according to
/// `points`: interpolated between the two points around it, the last point's wall time beyond
/// it; `None` without points.
pub fn wall_at_sim(points: &[[u64; 2]], t_ns: u64) -> Option<u64> {
    let first = points.first()?;
    let k = points.partition_point(|p| p[0] <= t_ns);
    if k == 0 {
        return Some(first[1]);
    }
    let [t1, w1] = points[k - 1];
    let Some(&[t2, w2]) = points.get(k) else { return Some(w1) };
    // t1 ≤ t_ns < t2
    let f = (t_ns - t1) as f64 / (t2 - t1) as f64;
    Some(w1 + (f * w2.saturating_sub(w1) as f64) as u64)
}

/// The world's map from `<run>/latency/world.json`; empty when it is absent (no world on this
/// host, or it was killed before it wrote its record) or unreadable.
pub fn read_sim_clock(run_dir: &Path) -> Vec<[u64; 2]> {
    let p = ProcessLatency::path(run_dir, "world");
    let Ok(text) = std::fs::read_to_string(p) else { return Vec::new() };
    serde_json::from_str::<ProcessLatency>(&text).map(|l| l.sim_clock).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_is_sparse_and_bounded() {
        let mut c = SimClock::new();
        // lock-step at 100× real time: 1 ms steps every 10 µs of wall
        for k in 0..100_000u64 {
            c.point(k * 1_000_000, 5_000 + k * 10_000);
        }
        let p = c.points();
        assert_eq!(p[0], [0, 5_000]);
        assert_eq!(p.len(), 100, "one point per 10 ms of wall (1 s of it)");
        assert!(p.windows(2).all(|w| w[1][1] - w[0][1] >= SimClock::SPACING_NS));
        let mut long = SimClock::new();
        for k in 0..(SimClock::MAX_POINTS as u64 * 3) {
            long.point(k, k * SimClock::SPACING_NS);
        }
        assert!(long.points().len() <= SimClock::MAX_POINTS);
        assert_eq!(long.points()[0], [0, 0]);
    }

    #[test]
    fn wall_and_simulated_time_map_both_ways() {
        let p = [[0, 1_000], [10_000_000, 2_000_000], [20_000_000, 5_000_000]];
        assert_eq!(sim_at_wall(&p, 999), 0, "before the start");
        assert_eq!(sim_at_wall(&p, 1_000), 0);
        assert_eq!(sim_at_wall(&p, 3_000_000), 10_000_000, "the newest state out by then");
        assert_eq!(sim_at_wall(&p, u64::MAX), 20_000_000);
        assert_eq!(wall_at_sim(&p, 0), Some(1_000));
        assert_eq!(wall_at_sim(&p, 15_000_000), Some(3_500_000), "interpolated");
        assert_eq!(wall_at_sim(&p, 30_000_000), Some(5_000_000), "after the last point: its wall time");
        assert_eq!(wall_at_sim(&[], 5), None);
        assert_eq!(sim_at_wall(&[], 5), 0);
    }
}
