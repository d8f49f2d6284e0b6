//! Metrics observed later, in the same order: the lock-step world buffers the truth tables of
//! the steps between two control ticks and feeds them to [`Metrics`] while it waits for the
//! agents' commands (time it would otherwise spend asleep), instead of on the critical path of
//! every physics step. The summary is identical: the same tables in the same order.

use swarm_runtime::model::metrics::Metrics;
use swarm_runtime::model::tube::CurveTube;
use swarm_runtime::wire::msg::RobotTruth;

/// A [`Metrics`] accumulator with a buffer of not yet observed truth tables.
#[derive(Debug, Clone)]
pub struct DeferredMetrics {
    metrics: Metrics,
    robots: usize,
    pending: Vec<RobotTruth>,
}

impl DeferredMetrics {
    /// Wraps `metrics` for tables of `robots` entries.
    pub fn new(metrics: Metrics, robots: usize) -> Self {
        Self { metrics, robots, pending: Vec::new() }
    }

    /// Buffers the table of one step (`table.len()` must be the robot count).
    pub fn push(&mut self, table: &[RobotTruth]) {
        debug_assert_eq!(table.len(), self.robots);
        self.pending.extend_from_slice(table);
    }

    /// Observes every buffered table, oldest first.
    pub fn flush(&mut self, tube: &CurveTube) {
        for t in self.pending.chunks_exact(self.robots.max(1)) {
            self.metrics.observe(t, tube);
        }
        self.pending.clear();
    }

    /// The accumulator with what was observed so far (not the buffered steps).
    pub fn observed(&self) -> &Metrics {
        &self.metrics
    }

    /// Steps buffered and not yet observed.
    pub fn pending_steps(&self) -> usize {
        self.pending.len() / self.robots.max(1)
    }

    /// Flushes and returns the accumulator.
    pub fn finish(mut self, tube: &CurveTube) -> Metrics {
        self.flush(tube);
        self.metrics
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::model::scenario::Scenario;

    #[test]
    fn deferred_observation_gives_the_same_summary() {
        let prep = Scenario::paper_sim().prepare().unwrap();
        let n = prep.starts.len();
        let mut world = crate::World::new(&prep);
        let mut direct = Metrics::new(n, 0.2, 0.001, false);
        let mut deferred = DeferredMetrics::new(Metrics::new(n, 0.2, 0.001, false), n);
        let mut table = vec![RobotTruth::default(); n];
        for k in 0..200 {
            world.begin_step();
            world.set_command(k % n, swarm_runtime::Vector2::new(0.5, 0.1));
            world.integrate(&prep.tube);
            world.truth_table(&mut table);
            direct.observe(&table, &prep.tube);
            deferred.push(&table);
            if k % 20 == 7 {
                deferred.flush(&prep.tube);
                assert_eq!(deferred.pending_steps(), 0);
            }
        }
        assert!(deferred.pending_steps() > 0);
        let a = direct.summary(&prep.tube, "s", "c", 1, n, "m");
        let b = deferred.finish(&prep.tube).summary(&prep.tube, "s", "c", 1, n, "m");
        assert_eq!(a, b);
    }
}
