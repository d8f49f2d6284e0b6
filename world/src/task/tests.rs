//! The plant task's unit tests.

use super::*;
use swarm_runtime::model::faults::CommandWatchdog;
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::Vector2;

const TICK_NS: u64 = 20_000_000; // paper-sim: 20 ms control period, 1 ms physics step

fn prep(duration_s: f64) -> Prepared {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = duration_s;
    sc.prepare().unwrap()
}

fn cmd(t_ns: u64, seq: u64, a: [f64; 2]) -> Command {
    Command {
        header: Header { sample_time_ns: t_ns, seq, publish_time_ns: 1000 + seq, ..Default::default() },
        a_c: a,
        ..Default::default()
    }
}

/// Runs steps (no commands) until the plant is at a control tick after `begin_step`.
fn to_next_tick(p: &mut Plant, s: &mut StepSamples) {
    loop {
        p.end_step();
        p.begin_step(s);
        if s.control_tick {
            return;
        }
    }
}

#[test]
fn a_lockstep_command_for_another_tick_is_rejected_and_counted() {
    let prep = prep(1.0);
    let mut p = Plant::new(&prep, Stepping::Lockstep);
    let mut s = StepSamples::default();
    p.begin_step(&mut s);
    to_next_tick(&mut p, &mut s);
    assert_eq!(s.t_ns, TICK_NS);
    let wrong = Ok(CommandOutcome::Rejected(CommandRejection::WrongTick));
    assert_eq!(p.command(2, &cmd(0, 0, [0.1, 0.0])), wrong);
    assert_eq!(p.command(2, &cmd(0, 0, [0.1, 0.0])), Ok(CommandOutcome::Duplicate), "counted once");
    assert_eq!(p.command(2, &cmd(TICK_NS + 1, 1, [0.1, 0.0])), wrong);
    let e = p.events().iter().find(|e| e.event == FaultKind::CommandRejected).unwrap();
    assert!(e.detail.contains("answered t = 0 ns for the current tick t = 20000000 ns"), "{e:?}");
    assert_eq!(p.events().len(), 1, "one event per robot and reason");
    let st = p.stats();
    assert_eq!((st.commands_rejected[2].total, st.commands_rejected[2].wrong_tick), (2, 2));
    assert_eq!(p.fault_counters().commands_rejected, 2);
    assert_eq!(p.world().robots()[2].a, Vector2::zeros(), "never applied");
    assert_eq!(p.command(2, &cmd(TICK_NS, 2, [0.1, 0.0])), Ok(CommandOutcome::Applied));
    assert!(matches!(p.command(9, &cmd(TICK_NS, 1, [0.0; 2])), Err(PlantError::NoSuchRobot { robot: 9, .. })));
}

#[test]
fn a_duplicate_command_is_ignored() {
    let prep = prep(1.0);
    for lockstep in [true, false] {
        let mut p = Plant::new(&prep, Stepping::from_lockstep(lockstep));
        let mut s = StepSamples::default();
        p.begin_step(&mut s);
        assert_eq!(p.command(0, &cmd(0, 5, [0.2, 0.0])), Ok(CommandOutcome::Applied));
        assert_eq!(p.command(0, &cmd(0, 5, [0.9, 0.9])), Ok(CommandOutcome::Duplicate));
        assert_eq!(p.world().robots()[0].a, Vector2::new(0.2, 0.0));
        let st = p.stats();
        assert_eq!((st.commands_from[0], st.last_command_seq[0]), (1, Some(5)));
        assert_eq!(st.last_command_seq[1], None);
    }
}

#[test]
fn no_command_keeps_the_held_command_and_lets_it_age() {
    let prep = prep(1.0);
    let mut p = Plant::new(&prep, Stepping::Lockstep);
    let mut s = StepSamples::default();
    p.begin_step(&mut s);
    assert_eq!(p.command(3, &cmd(0, 0, [0.3, -0.1])), Ok(CommandOutcome::Applied));
    let mut none = cmd(TICK_NS, 1, [5.0, 5.0]);
    none.flags = FLAG_NO_COMMAND;
    // the timeout is 5 periods: NO_COMMAND answers every tick, yet the fallback engages
    for k in 1..=5u64 {
        to_next_tick(&mut p, &mut s);
        none.header.sample_time_ns = s.t_ns;
        none.header.seq = k;
        assert_eq!(p.command(3, &none), Ok(CommandOutcome::NoCommand));
        if k < 5 {
            assert_eq!(p.world().robots()[3].a, Vector2::new(0.3, -0.1), "tick {k}");
        }
    }
    assert_eq!(p.stats().commands_from[3], 6);
    p.end_step();
    assert_eq!(p.fault_counters().fallbacks, 6, "every robot, robot 3 too");
    assert!(p.events().iter().any(|e| e.event == FaultKind::Fallback && e.robot == Some(3)));
}

#[test]
fn a_given_up_agent_is_not_awaited_and_is_revived_by_its_next_command() {
    let prep = prep(1.0);
    let mut p = Plant::new(&prep, Stepping::Lockstep);
    let mut s = StepSamples::default();
    p.begin_step(&mut s);
    assert_eq!(p.awaited().collect::<Vec<_>>(), vec![0, 1, 2, 3, 4, 5]);
    p.agent_died(1, "killed by signal 9");
    p.agent_unresponsive(4, 10.0);
    p.agent_died(99, "not a robot"); // ignored
    assert_eq!(p.awaited().collect::<Vec<_>>(), vec![0, 2, 3, 5]);
    assert!(p.is_given_up(1) && p.is_given_up(4) && !p.is_given_up(0) && !p.is_given_up(99));
    let ev: Vec<_> = p.events().iter().map(|e| (e.event.as_str(), e.robot)).collect();
    assert_eq!(ev, [("agent_died", Some(1)), ("agent_unresponsive", Some(4))]);
    assert_eq!(p.events()[1].detail, "no command within 10.0 s of wall time; not waited for any more");
    // not a control tick: nobody is awaited
    p.end_step();
    p.begin_step(&mut s);
    assert_eq!(p.awaited().count(), 0);
    to_next_tick(&mut p, &mut s);
    p.agent_restarted(1);
    // a given-up agent's command is taken whatever tick it names (a restarted agent's first)
    assert_eq!(p.command(1, &cmd(0, 0, [0.4, 0.0])), Ok(CommandOutcome::Applied));
    assert!(!p.is_given_up(1));
    assert_eq!(p.awaited().collect::<Vec<_>>(), vec![0, 1, 2, 3, 5]);
    assert_eq!(p.world().robots()[1].a, Vector2::new(0.4, 0.0));
    let ev: Vec<_> = p.events().iter().skip(2).map(|e| (e.event.as_str(), e.robot)).collect();
    assert_eq!(ev, [("agent_restarted", Some(1)), ("command_resumed", Some(1))]);
    assert_eq!(p.fault_counters().commands_resumed, 1);
    // revived: waited for again, so it must answer this tick from now on
    to_next_tick(&mut p, &mut s);
    assert_eq!(p.command(1, &cmd(0, 1, [0.0; 2])), Ok(CommandOutcome::Rejected(CommandRejection::WrongTick)));
}

#[test]
fn the_fallback_engages_after_the_timeout() {
    let prep = prep(1.0);
    let mut p = Plant::new(&prep, Stepping::Realtime);
    let mut s = StepSamples::default();
    // everyone commanded at t = 0 (initially), robot 0 commands again at 40 ms
    let timeout_steps = 5 * 20;
    for k in 0..=timeout_steps + 40 {
        p.begin_step(&mut s);
        if k == 40 {
            assert_eq!(p.command(0, &cmd(40_000_000, 0, [0.5, 0.0])), Ok(CommandOutcome::Applied));
        }
        p.end_step();
        let fallbacks = p.fault_counters().fallbacks;
        match k {
            _ if k < timeout_steps => assert_eq!(fallbacks, 0, "step {k}"),
            _ if k < timeout_steps + 40 => assert_eq!(fallbacks, 5, "step {k}"),
            _ => assert_eq!(fallbacks, 6, "step {k}"),
        }
    }
    let f = p.events().iter().find(|e| e.event == FaultKind::Fallback).unwrap();
    assert_eq!((f.t_s, f.robot), (0.1, Some(1)));
    // brake (a = −k_v·v): robot 0, moving, decelerates
    let r = p.world().robots()[0];
    assert!(r.v.x > 0.0 && r.a.x < 0.0, "{r:?}");
    assert!(p.fault_counters().fallback_steps > 0);
}

#[test]
fn final_truth_is_the_state_after_the_last_step() {
    let prep = prep(0.05);
    let mut p = Plant::new(&prep, Stepping::Lockstep);
    let mut s = StepSamples::default();
    assert!(p.final_truth().is_some(), "before any step: the initial state");
    while !p.done() {
        p.begin_step(&mut s);
        assert!(p.final_truth().is_none(), "this state goes out with the step");
        for i in p.awaited().collect::<Vec<_>>() {
            p.command(i, &cmd(s.t_ns, s.step, [0.5, 0.1])).unwrap();
        }
        p.end_step();
    }
    let f = p.final_truth().expect("the last state was not published");
    assert_eq!(f.header.sample_time_ns, 50_000_000);
    assert_eq!(s.t_ns, 49_000_000);
    assert_eq!(f.count, 6);
    let mut table = vec![RobotTruth::default(); 6];
    p.world().truth_table(&mut table);
    assert_eq!(&f.robots[..6], &table[..]);
    assert_eq!(f.robots[6], RobotTruth::default());
    assert!(f.robots[0].v[0] > 0.0);
}

#[test]
fn the_world_publishes_no_odometry_for_robots_whose_odometry_is_external() {
    let mut sc = Scenario::paper_sim();
    sc.set_source(RobotTopic::Odometry, 2, Source::External);
    let prep = sc.prepare().unwrap();
    let mut p = Plant::new(&prep, Stepping::Realtime);
    let mut s = StepSamples::default();
    p.begin_step(&mut s);
    let own: Vec<bool> = s.odometry.iter().map(Option::is_some).collect();
    assert_eq!(own, [true, true, false, true, true, true]);
    let o = s.odometry[0].unwrap();
    assert_eq!((o.header.sample_time_ns, o.flags, o.p_hat), (0, FLAG_ACTIVE, s.truth.robots[0].p));
    assert_eq!((s.truth.count, s.truth.header.sample_time_ns, s.control_tick), (6, 0, true));
}

#[test]
fn a_realtime_command_acts_from_the_instant_it_became_visible() {
    let prep = prep(1.0);
    let (a_old, a_new) = ([0.2, 0.1], [0.8, -0.4]);
    // two steps: a_old from the start, then a_new visible `after` into the second step
    let run = |after: Option<u64>| {
        let mut p = Plant::new(&prep, Stepping::Realtime);
        let mut s = StepSamples::default();
        p.begin_step(&mut s);
        p.command(0, &cmd(0, 1, a_old)).unwrap();
        p.end_step();
        let first = p.world().robots()[0];
        p.begin_step(&mut s);
        let c = cmd(0, 2, a_new);
        let out = match after {
            Some(t) => p.command_at(0, &c, t),
            None => p.command(0, &c),
        };
        assert_eq!(out, Ok(CommandOutcome::Applied));
        p.end_step();
        (first, p.world().robots()[0])
    };
    let (_, plain) = run(None);
    assert_eq!(run(Some(0)).1, plain, "visible at the step start: the unsplit step");
    let (first, split) = run(Some(400_000));
    let (mut p, mut v) = (first.p, first.v);
    let d = crate::zoh::hold(&mut p, &mut v, a_old.into(), 400_000.0 * 1e-9)
        + crate::zoh::hold(&mut p, &mut v, a_new.into(), 600_000.0 * 1e-9);
    assert_eq!((split.p, split.v, split.a), (p, v, a_new.into()));
    assert_eq!(split.p_hat, first.p_hat + d + first.n_p * 1e-3);
    assert_ne!(split.p, plain.p);
    // beyond the step: it holds from the end (the old acceleration over the whole step)
    let (first, late) = run(Some(5_000_000));
    let (mut p, mut v) = (first.p, first.v);
    crate::zoh::hold(&mut p, &mut v, a_old.into(), 1e-3);
    assert_eq!((late.p, late.v, late.a), (p, v, a_new.into()));
}

/// A deterministic "controller" of the tests: brake towards 0.4 m/s along x.
fn policy(r: &RobotTruth) -> [f64; 2] {
    [2.0 * (0.4 - r.v[0]), -2.0 * r.v[1]]
}

#[test]
fn the_metrics_equal_those_of_an_independently_stepped_world() {
    let prep = prep(3.0);
    let sc = &prep.scenario;
    let n = prep.starts.len();
    // the reference: World + Metrics + watchdog by hand, every robot answering every tick
    // except robot 5, silent from 1 s (fallback)
    let mut world = World::new(&prep);
    let mut metrics = Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, false);
    let mut wd = CommandWatchdog::new(&sc.watchdog, &sc.timing, sc.controller.k_v, n);
    let mut events = Vec::new();
    let mut table = vec![RobotTruth::default(); n];
    while world.step() < sc.total_steps() && world.active_count() > 0 {
        world.begin_step();
        let t = world.time_ns();
        if world.is_control_tick() {
            world.truth_table(&mut table);
            for i in (0..n).filter(|&i| table[i].active != 0 && (i != 5 || t < 1_000_000_000)) {
                if wd.command(i, t, t, &mut events) {
                    world.set_command(i, policy(&table[i]).into());
                }
            }
        }
        world.watchdog_step(&mut wd, &mut events);
        world.integrate(&prep.tube);
        world.truth_table(&mut table);
        metrics.observe(&table, &prep.tube);
    }
    let expected = metrics.summary(&prep.tube, &sc.name, sc.controller.kind.as_str(), sc.seed, n, "m");
    assert!(wd.counters().fallbacks > 0);
    for lockstep in [true, false] {
        let mut p = Plant::new(&prep, Stepping::from_lockstep(lockstep));
        let mut s = StepSamples::default();
        let mut seq = 0;
        while !p.done() {
            p.begin_step(&mut s);
            if s.control_tick {
                p.observe_pending();
                for i in (0..n).filter(|&i| s.truth.robots[i].active != 0 && (i != 5 || s.t_ns < 1_000_000_000)) {
                    seq += 1;
                    let c = cmd(s.t_ns, seq, policy(&s.truth.robots[i]));
                    assert_eq!(p.command(i, &c), Ok(CommandOutcome::Applied));
                }
            }
            p.end_step();
        }
        assert_eq!(p.summary("m"), expected, "lockstep {lockstep}");
        assert_eq!(p.world().robots(), world.robots());
        assert_eq!(p.fault_counters(), *wd.counters());
        assert_eq!(p.events(), &events[..]);
        // metrics(): lock-step leaves the steps since the last tick pending
        assert_eq!(p.pending_steps() > 0, lockstep);
        p.observe_pending();
        let observed = p.metrics().summary(&prep.tube, &sc.name, sc.controller.kind.as_str(), sc.seed, n, "m");
        assert_eq!(observed, expected);
    }
}

#[test]
fn a_realtime_command_visible_after_the_step_acts_in_its_own_step() {
    let prep = prep(1.0);
    let mut p = Plant::new(&prep, Stepping::Realtime);
    let mut s = StepSamples::default();
    let span = |k: u64| StepSpan { start_ns: 5_000_000 + k * 1_000_000, end_ns: 6_000_000 + k * 1_000_000 };
    let at = |publish_ns: u64, seq: u64, a: [f64; 2]| {
        let mut c = cmd(0, seq, a);
        c.header.publish_time_ns = publish_ns;
        c
    };
    p.begin_step(&mut s);
    // step 0 spans [5, 6] ms, drained at 6.2 ms: one command inside, one after its end
    let (inside, late) = (at(5_400_000, 1, [0.2, 0.0]), at(6_100_000, 2, [0.7, 0.0]));
    let mut acted = Vec::new();
    p.take_realtime(0, &[inside, late], span(0), 6_200_000, |c, t| acted.push((c.header.seq, t))).unwrap();
    assert_eq!(acted, [(1, 5_400_000)]);
    p.end_step();
    assert_eq!(p.world().robots()[0].a, Vector2::new(0.2, 0.0), "acts from its instant on");
    // step 1: the kept one acts from its instant, before what was drained now
    p.begin_step(&mut s);
    let future = at(u64::MAX, 3, [0.9, 0.0]);
    p.take_realtime(0, &[future], span(1), 7_050_000, |c, t| acted.push((c.header.seq, t))).unwrap();
    assert_eq!(acted, [(1, 5_400_000), (2, 6_100_000), (3, 7_000_000)], "a future stamp acts from the end");
    p.end_step();
    assert_eq!(p.world().robots()[0].a, Vector2::new(0.9, 0.0));
    assert!(matches!(p.take_realtime(9, &[], span(1), 0, |_, _| {}), Err(PlantError::NoSuchRobot { robot: 9, .. })));
}

#[test]
fn lockstep_takes_the_awaited_answer_a_given_up_agents_newest_and_nothing_of_a_passed_robot() {
    let prep = prep(1.0);
    let mut p = Plant::new(&prep, Stepping::Lockstep);
    let mut s = StepSamples::default();
    p.begin_step(&mut s);
    assert_eq!(p.lockstep_take(0), Take::Last);
    p.wait_ran_out([2, 4], 10.0);
    assert_eq!((p.lockstep_take(2), p.lockstep_take(4), p.lockstep_take(3)), (Take::Newest, Take::Newest, Take::Last));
    assert_eq!(p.events().iter().filter(|e| e.event == FaultKind::AgentUnresponsive).count(), 2);
    assert_eq!(p.lockstep_take(99), Take::Nothing, "no such robot");
}

/// A runner that records the order of the schedule's hooks and answers every awaited robot.
struct Recorder<'a> {
    plant: Plant<'a>,
    samples: StepSamples,
    calls: Vec<(&'static str, u64)>,
    stop_at_ns: Option<u64>,
}

impl<'a> Runner<'a> for Recorder<'a> {
    type Error = PlantError;

    fn parts(&mut self) -> (&mut Plant<'a>, &mut StepSamples) {
        (&mut self.plant, &mut self.samples)
    }

    fn publish(&mut self) -> Result<bool, PlantError> {
        self.calls.push(("publish", self.samples.t_ns));
        Ok(true)
    }

    fn sense_and_act(&mut self) -> Result<bool, PlantError> {
        self.calls.push(("sense_and_act", self.samples.t_ns));
        assert_eq!(self.plant.pending_steps(), 0, "the metrics are observed before the others compute");
        Ok(self.stop_at_ns != Some(self.samples.t_ns))
    }

    fn collect(&mut self) -> Result<(), PlantError> {
        self.calls.push(("collect", self.samples.t_ns));
        let t = self.samples.t_ns;
        for i in self.plant.awaited().collect::<Vec<_>>() {
            self.plant.command(i, &cmd(t, t / TICK_NS, [0.5, 0.0]))?;
        }
        Ok(())
    }
}

#[test]
fn the_schedule_publishes_every_step_and_senses_acts_and_collects_at_control_ticks() {
    let prep = prep(1.0);
    let mut r = Recorder {
        plant: Plant::new(&prep, Stepping::Lockstep),
        samples: StepSamples::default(),
        calls: Vec::new(),
        stop_at_ns: None,
    };
    for _ in 0..21 {
        assert_eq!(Schedule::step(&mut r), Ok(true));
    }
    let ms = 1_000_000;
    let mut want = vec![("publish", 0), ("sense_and_act", 0), ("collect", 0)];
    want.extend((1..20).map(|k| ("publish", k * ms)));
    want.extend([("publish", TICK_NS), ("sense_and_act", TICK_NS), ("collect", TICK_NS)]);
    assert_eq!(r.calls, want);
    assert_eq!(r.plant.world().step(), 21, "every step ended");
    assert!(r.plant.world().robots()[0].v.x > 0.0, "the commands of tick 0 acted from its step");
    // a stop while the others compute: the step does not end
    r.stop_at_ns = Some(2 * TICK_NS);
    let stopped = (0..20).map(|_| Schedule::step(&mut r).unwrap()).collect::<Vec<_>>();
    assert_eq!(stopped.iter().filter(|s| !**s).count(), 1);
    assert!(!stopped[19] && r.plant.world().step() == 40, "stopped at t = 40 ms before its end");
}
