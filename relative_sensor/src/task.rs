//! The relative sensor's task: everything it decides per truth sample, with no iceoryx2, clock,
//! thread or file in sight. The `relative_sensor` process ([`crate::node`]) and the in-process
//! simulation (`swarm sim`) both run it, so the two cannot drift apart.
//!
//! Per sample: is it sensed at all ([`Sensor::accepts`]: newer than the last, and in lock-step
//! only control ticks before the end of the run); the sensor faults see the truth (the delay line,
//! `SensorFaults::push_truth`); every served robot gets its neighbour set under the faults
//! ([`sense_faulty`]), stamped with the time of the truth it was sensed from (earlier than the
//! sample under an injected delay), or — in lock-step — a placeholder when the faults drop it or
//! the delay has nothing old enough yet, so the agent still learns that the tick has passed.

use swarm_runtime::model::faults::{FaultCounters, SensorFaults};
use swarm_runtime::model::scenario::{RobotTopic, Scenario};
use swarm_runtime::model::Stepping;
use swarm_runtime::wire::msg::{Header, Neighbors, RobotTruth};

use crate::{sense_faulty, Near};

/// The relative sensor of one run: radius, faults, the robots it serves and the last sample
/// sensed.
#[derive(Debug, Clone)]
pub struct Sensor {
    r_d: f64,
    faults: SensorFaults,
    scratch: Vec<(f64, usize)>,
    near: Near,
    out: Neighbors,
    /// Per robot: does this sensor publish its neighbours (false: an outside sensor does)?
    served: Vec<bool>,
    last_t: Option<u64>,
    lockstep: bool,
    control_period_ns: u64,
    end_ns: u64,
}

impl Sensor {
    /// The sensor of scenario `sc` (already validated) in lock-step or realtime mode. It serves
    /// every robot whose neighbour stream is not external.
    pub fn new(sc: &Scenario, stepping: Stepping) -> Self {
        let lockstep = stepping.is_lockstep();
        let n = sc.robots;
        let dt_ns = sc.timing.dt_ns();
        Self {
            r_d: sc.controller.r_d,
            faults: SensorFaults::new(&sc.faults, sc.seed, &sc.timing),
            scratch: Vec::with_capacity(n),
            near: Near::default(),
            out: Neighbors::default(),
            served: (0..n).map(|i| !sc.is_external(RobotTopic::Neighbors, i)).collect(),
            last_t: None,
            lockstep,
            control_period_ns: sc.timing.control_period_ns().max(1),
            end_ns: sc.total_steps() * dt_ns,
        }
    }

    /// Does this sensor publish robot `i`'s neighbours?
    pub fn serves(&self, robot: usize) -> bool {
        self.served.get(robot).copied().unwrap_or(false)
    }

    /// Is `t_ns` a control tick (the agents are woken by the samples of these)?
    pub fn is_control_tick(&self, t_ns: u64) -> bool {
        t_ns.is_multiple_of(self.control_period_ns)
    }

    /// Should this truth sample be sensed? It must be newer than the last one sensed; in
    /// lock-step it must also be a control tick before the end of the run (a timed-out wait may
    /// find a sample in between, or the world's final state, on which no agent acts).
    pub fn accepts(&self, t_ns: u64) -> bool {
        if self.last_t.is_some_and(|last| t_ns <= last) {
            return false;
        }
        !self.lockstep || (self.is_control_tick(t_ns) && t_ns < self.end_ns)
    }

    /// Senses truth sample `t_ns` (`table`: the robots of that sample, at most the scenario's):
    /// calls `out(i, &neighbors)` for every served robot that gets a sample now, in robot order —
    /// a real neighbour set (`header.sample_time_ns` = the time of the truth it was sensed from,
    /// earlier than `t_ns` under an injected delay; the rest of the header is the publisher's) or,
    /// in lock-step, [`Neighbors::placeholder`]`(t_ns)` when the faults drop it or the delay has
    /// nothing yet. In realtime a dropped sample sends nothing. Call only for samples
    /// [`Self::accepts`] takes.
    pub fn tick(&mut self, t_ns: u64, table: &[RobotTruth], mut out: impl FnMut(usize, &Neighbors)) {
        let source_t = self.faults.push_truth(t_ns, table);
        // the table sensed (the delayed one under a delay), indexed once for every robot
        self.near.index(self.faults.source().unwrap_or(table));
        let count = table.len().min(self.served.len());
        for i in (0..count).filter(|&i| self.served[i]) {
            let near = &self.near;
            if sense_faulty(&mut self.faults, table, near, i, t_ns, self.r_d, &mut self.scratch, &mut self.out) {
                self.out.header = Header { sample_time_ns: source_t.unwrap_or(t_ns), ..Default::default() };
                out(i, &self.out);
            } else if self.lockstep {
                // dropped or not due yet: the placeholder tells the agent this tick has passed
                // (and the lock-step world waits for the sensor at every tick)
                out(i, &Neighbors::placeholder(t_ns));
            }
        }
        self.last_t = Some(t_ns);
    }

    /// The time of the last truth sample sensed.
    pub fn last_sample_ns(&self) -> Option<u64> {
        self.last_t
    }

    /// The sensor faults' counters so far (dropped, delayed, noised samples of active robots).
    pub fn counters(&self) -> &FaultCounters {
        self.faults.counters()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::model::scenario::Source;
    use swarm_runtime::wire::msg::FLAG_ACTIVE;

    fn scenario(f: impl FnOnce(&mut Scenario)) -> Scenario {
        let mut sc = Scenario::load("paper-sim").unwrap();
        f(&mut sc);
        sc.prepare().unwrap();
        sc
    }

    /// Robots on a line 0.5 m apart, all active.
    fn table(sc: &Scenario) -> Vec<RobotTruth> {
        (0..sc.robots)
            .map(|k| RobotTruth { p: [0.5 * k as f64, 0.0], active: FLAG_ACTIVE, ..Default::default() })
            .collect()
    }

    fn period(sc: &Scenario) -> u64 {
        sc.timing.control_period_ns()
    }

    fn collect(s: &mut Sensor, t: u64, tab: &[RobotTruth]) -> Vec<(usize, Neighbors)> {
        let mut v = Vec::new();
        s.tick(t, tab, |i, nb| v.push((i, *nb)));
        v
    }

    #[test]
    fn senses_every_robot_in_order_stamped_with_the_sample_time() {
        let sc = scenario(|_| {});
        let tab = table(&sc);
        for lockstep in [false, true] {
            let mut s = Sensor::new(&sc, Stepping::from_lockstep(lockstep));
            let t = 3 * period(&sc);
            let got = collect(&mut s, t, &tab);
            assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), (0..sc.robots).collect::<Vec<_>>());
            for (i, nb) in &got {
                assert!(!nb.is_placeholder());
                assert_eq!(nb.header.sample_time_ns, t);
                let mut want = Neighbors::default();
                crate::sense(&tab, *i, sc.controller.r_d, &mut Vec::new(), &mut want);
                assert_eq!((nb.count, nb.truncated, nb.rel), (want.count, want.truncated, want.rel));
            }
            assert_eq!(s.last_sample_ns(), Some(t));
            assert!(s.counters().is_zero());
        }
    }

    #[test]
    fn accepts_newer_samples_and_in_lockstep_only_control_ticks_before_the_end() {
        let sc = scenario(|_| {});
        let (p, dt) = (period(&sc), sc.timing.dt_ns());
        assert!(p > dt, "the test needs several physics steps per control period");
        let end = sc.total_steps() * dt;
        let tab = table(&sc);

        let mut rt = Sensor::new(&sc, Stepping::Realtime);
        let mut ls = Sensor::new(&sc, Stepping::Lockstep);
        for s in [&rt, &ls] {
            assert!(s.accepts(0) && s.accepts(p));
        }
        assert!(rt.accepts(dt) && !ls.accepts(dt), "between ticks: realtime only");
        assert!(rt.accepts(end) && !ls.accepts(end), "the final state: realtime only");
        assert!(!ls.accepts(end + p));
        for s in [&mut rt, &mut ls] {
            collect(s, 2 * p, &tab);
            assert!(!s.accepts(2 * p) && !s.accepts(p), "not newer than the last");
            assert!(s.accepts(3 * p));
        }
        assert!(rt.accepts(2 * p + dt) && !ls.accepts(2 * p + dt));
    }

    #[test]
    fn outside_sensor_robots_are_not_served() {
        let sc = scenario(|sc| {
            sc.set_source(RobotTopic::Neighbors, 1, Source::External);
        });
        let mut s = Sensor::new(&sc, Stepping::Lockstep);
        assert!(s.serves(0) && !s.serves(1) && !s.serves(sc.robots));
        let got = collect(&mut s, 0, &table(&sc));
        assert!(got.iter().all(|g| g.0 != 1));
        assert_eq!(got.len(), sc.robots - 1);
    }

    #[test]
    fn dropped_samples_become_placeholders_in_lockstep_and_nothing_in_realtime() {
        let sc = scenario(|sc| sc.faults.sensor_dropout = 1.0);
        let tab = table(&sc);
        let t = 5 * period(&sc);
        let got = collect(&mut Sensor::new(&sc, Stepping::Realtime), t, &tab);
        assert!(got.is_empty(), "{got:?}");
        let mut ls = Sensor::new(&sc, Stepping::Lockstep);
        let got = collect(&mut ls, t, &tab);
        assert_eq!(got.len(), sc.robots);
        for (i, nb) in &got {
            assert!(nb.is_placeholder(), "robot {i}");
            assert_eq!(nb.header.sample_time_ns, t);
        }
        assert_eq!(ls.counters().neighbor_samples_dropped, sc.robots as u64);
    }

    #[test]
    fn delay_sends_older_truth_stamped_with_its_time() {
        let probe = scenario(|_| {});
        let p = period(&probe);
        let sc = scenario(|sc| sc.faults.sensor_delay_s = 2.0 * sc.timing.control_period_s);
        assert_eq!(SensorFaults::new(&sc.faults, sc.seed, &sc.timing).delay_ns(), 2 * p);
        for lockstep in [false, true] {
            let mut s = Sensor::new(&sc, Stepping::from_lockstep(lockstep));
            let tables: Vec<Vec<RobotTruth>> = (0..4)
                .map(|k| {
                    let mut t = table(&sc);
                    t.iter_mut().for_each(|r| r.p[1] = k as f64 * 0.01);
                    t[0].p[0] = 0.1 * k as f64; // robot 0 moves: its neighbours show when
                    t
                })
                .collect();
            // ticks 0 and 1: nothing is old enough yet
            for k in 0..2 {
                let got = collect(&mut s, k * p, &tables[k as usize]);
                if lockstep {
                    assert_eq!(got.len(), sc.robots);
                    assert!(got.iter().all(|(_, nb)| nb.is_placeholder() && nb.header.sample_time_ns == k * p));
                } else {
                    assert!(got.is_empty());
                }
            }
            // ticks 2 and 3 see the truth of ticks 0 and 1
            for k in 2..4u64 {
                let got = collect(&mut s, k * p, &tables[k as usize]);
                assert_eq!(got.len(), sc.robots);
                let old = &tables[(k - 2) as usize];
                for (i, nb) in &got {
                    assert!(!nb.is_placeholder());
                    assert_eq!(nb.header.sample_time_ns, (k - 2) * p);
                    let mut want = Neighbors::default();
                    crate::sense(old, *i, sc.controller.r_d, &mut Vec::new(), &mut want);
                    assert_eq!((nb.count, nb.rel), (want.count, want.rel), "robot {i} at tick {k}");
                }
            }
            assert_eq!(s.counters().neighbor_samples_delayed, 2 * sc.robots as u64);
        }
    }

    #[test]
    fn inactive_robots_get_an_empty_set_and_are_not_counted() {
        let sc = scenario(|sc| sc.faults.neighbor_noise_p_m = 0.1);
        let mut tab = table(&sc);
        tab[0].active = 0;
        let mut s = Sensor::new(&sc, Stepping::Lockstep);
        let got = collect(&mut s, 0, &tab);
        assert_eq!(got.len(), sc.robots);
        assert_eq!(got[0].1.count, 0);
        assert!(!got[0].1.is_placeholder());
        assert_eq!(s.counters().neighbor_samples_noised, sc.robots as u64 - 1);
    }
}
