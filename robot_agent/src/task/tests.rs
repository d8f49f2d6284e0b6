//! The agent task's unit tests.

use super::*;
use swarm_runtime::model::faults::Window;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::wire::msg::NeighborRel;

const T: u64 = 20_000_000;

fn prep(edit: impl FnOnce(&mut Scenario)) -> Prepared {
    let mut sc = Scenario::paper_sim();
    edit(&mut sc);
    sc.prepare().unwrap()
}

fn od(p: &Prepared, i: usize, t: u64, active: bool) -> Odometry {
    let s = p.starts[i];
    Odometry {
        header: Header {
            sample_time_ns: t,
            source: i as u32,
            seq: t / T,
            publish_time_ns: t + 7,
            ..Default::default()
        },
        p_hat: [s.x, s.y],
        v_hat: [0.3, -0.1],
        flags: if active { FLAG_ACTIVE } else { 0 },
        _pad: 0,
    }
}

fn nb(i: usize, t: u64) -> Neighbors {
    let mut n = Neighbors {
        header: Header {
            sample_time_ns: t,
            source: i as u32,
            seq: 100 + t / T,
            publish_time_ns: t + 9,
            ..Default::default()
        },
        count: 1,
        ..Default::default()
    };
    n.rel[0] = NeighborRel { p: [0.4, 0.1], v: [0.0, 0.2] };
    n
}

/// Feeds both streams of tick t and ticks.
fn step(a: &mut Agent, p: &Prepared, t: u64) -> Option<Command> {
    a.offer_odometry(&od(p, a.robot(), t, true));
    a.offer_neighbors(&nb(a.robot(), t));
    a.tick(t)
}

#[test]
fn a_controlled_tick_names_its_inputs_and_is_stamped_with_the_tick() {
    let p = prep(|_| {});
    for lockstep in [true, false] {
        let mut a = Agent::new(&p, 2, Stepping::from_lockstep(lockstep));
        let c = step(&mut a, &p, 0).unwrap();
        assert_eq!((c.header.sample_time_ns, c.flags, c.compute_ns), (0, 0, 0));
        a.offer_odometry(&od(&p, 2, 3 * T - 1_000_000, true));
        a.offer_neighbors(&nb(2, 3 * T));
        let c = a.tick(3 * T).unwrap();
        assert_eq!(c.header.sample_time_ns, 3 * T, "lockstep {lockstep}");
        assert_eq!(
            (c.odom_sample_time_ns, c.odom_seq, c.odom_publish_time_ns),
            (3 * T - 1_000_000, 2, 3 * T - 999_993)
        );
        assert_eq!((c.nbr_sample_time_ns, c.nbr_seq, c.nbr_publish_time_ns), (3 * T, 103, 3 * T + 9));
        assert!(c.a_c.iter().chain(&c.v_c).all(|x| x.is_finite()) && c.v_c != [0.0; 2]);
    }
}

#[test]
fn lockstep_stall_answers_no_command_stamped_with_the_tick() {
    let p = prep(|sc| sc.faults.agent_stall = vec![Window { robot: 1, start_s: 0.04, duration_s: 0.04 }]);
    let mut a = Agent::new(&p, 1, Stepping::Lockstep);
    let mut r = Agent::new(&p, 1, Stepping::Realtime);
    for k in 0..6 {
        let t = k * T;
        let (c, rc) = (step(&mut a, &p, t), step(&mut r, &p, t));
        if (2..4).contains(&k) {
            let c = c.unwrap();
            assert_eq!((c.flags, c.header.sample_time_ns, c.a_c), (FLAG_NO_COMMAND, t, [0.0; 2]));
            assert!(a.is_stalled(t) && rc.is_none(), "realtime stall sends nothing");
        } else {
            assert_eq!(c.unwrap().flags, 0, "tick {k}");
            assert_eq!(rc.unwrap().flags, 0, "tick {k}");
        }
    }
    for x in [&a, &r] {
        assert_eq!((x.counters().stalled_ticks, x.counters().ticks), (2, 4));
        let ev: Vec<_> = x.events().iter().map(|e| (e.event.as_str(), e.t_s)).collect();
        assert_eq!(ev, [("agent_stalled", 0.04), ("agent_resumed", 0.08)]);
    }
    // an inactive robot's agent is not stalled in lock-step
    let mut a = Agent::new(&p, 1, Stepping::Lockstep);
    a.offer_odometry(&od(&p, 1, 2 * T, false));
    a.offer_neighbors(&nb(1, 2 * T));
    assert!(a.tick(2 * T).is_none());
    assert_eq!(a.counters().stalled_ticks, 0);
}

#[test]
fn silent_odometry_holds_and_rejected_neighbours_brake() {
    let p = prep(|_| {});
    let mut a = Agent::new(&p, 0, Stepping::Lockstep);
    step(&mut a, &p, 0).unwrap();
    // odometry stops: stale for two ticks (controlled), then silent → hold
    let mut flags = Vec::new();
    for k in 1..=4 {
        a.offer_neighbors(&nb(0, k * T));
        flags.push(a.tick(k * T).unwrap().flags);
    }
    assert_eq!(flags, [0, 0, FLAG_FALLBACK_HOLD, FLAG_FALLBACK_HOLD]);
    let c = a.counters();
    assert_eq!((c.fallback_hold_ticks, c.stale_inputs, c.odometry.silent, c.odometry.stale), (2, 2, 1, 2));
    assert_eq!(c.odometry.silent_first_s, Some(3.0 * T as f64 * 1e-9));
    // a rejected neighbours sample (wrong source): brake against v̂, and ready at once
    let t = 5 * T;
    a.offer_odometry(&od(&p, 0, t, true));
    assert!(a.odometry_ready(t) && !a.neighbors_ready(t));
    a.offer_neighbors(&nb(3, t));
    assert!(a.neighbors_ready(t));
    let c = a.tick(t).unwrap();
    assert_eq!((c.flags, c.v_c), (FLAG_FALLBACK_BRAKE, [0.0; 2]));
    assert_eq!(c.a_c, [-2.0 * 0.3, 2.0 * 0.1]);
    let k = a.counters();
    assert_eq!((k.fallback_brake_ticks, k.neighbors.rejected, k.neighbors.rejected_wrong_source), (1, 1, 1));
    assert_eq!(k.neighbors.received, 6);
    // and back to control
    assert_eq!(step(&mut a, &p, 6 * T).unwrap().flags, 0);
}

#[test]
fn a_lost_outside_stream_brakes_from_the_tick_it_is_found_lost() {
    let p = prep(|sc| sc.set_source(RobotTopic::Neighbors, 0, swarm_runtime::model::scenario::Source::External));
    let mut a = Agent::new(&p, 0, Stepping::Lockstep);
    assert_eq!(step(&mut a, &p, 0).unwrap().flags, 0);
    a.offer_odometry(&od(&p, 0, T, true));
    let e = a.stream_lost(RobotTopic::Neighbors, T).expect("the loss starts");
    assert_eq!((e.event, e.robot, e.t_s), (FaultKind::StreamLost, Some(0), T as f64 * 1e-9));
    assert!(e.detail.contains("neighbors") && e.detail.contains("brakes"), "{e}");
    // not stale first: brake on this very tick
    assert_eq!(a.tick(T).unwrap().flags, FLAG_FALLBACK_BRAKE);
    assert!(a.is_lost(RobotTopic::Neighbors) && !a.is_lost(RobotTopic::Odometry));
    a.offer_odometry(&od(&p, 0, 2 * T, true));
    assert!(a.stream_lost(RobotTopic::Neighbors, 2 * T).is_none(), "still the same loss");
    assert_eq!(a.tick(2 * T).unwrap().flags, FLAG_FALLBACK_BRAKE);
    // a publisher is back
    assert_eq!(step(&mut a, &p, 3 * T).unwrap().flags, 0);
    assert!(!a.is_lost(RobotTopic::Neighbors));
    let c = a.counters();
    assert_eq!((c.neighbors.lost, c.fallback_brake_ticks, c.neighbors.stale), (1, 2, 0));
    assert_eq!(a.events().len(), 1);
}

#[test]
fn a_strangers_samples_are_counted_evented_once_per_process_and_brake() {
    let p = prep(|sc| sc.set_source(RobotTopic::Neighbors, 0, swarm_runtime::model::scenario::Source::External));
    let mut a = Agent::new(&p, 0, Stepping::Lockstep);
    assert_eq!(step(&mut a, &p, 0).unwrap().flags, 0);
    let e = a.unauthorised(RobotTopic::Neighbors, 2, Some(77), Some(5)).expect("the first refusal is evented");
    assert_eq!((e.event, e.robot), (FaultKind::InputRejected, Some(0)));
    assert!(e.detail.starts_with("unauthorised: neighbors from process 77"), "{e}");
    assert!(e.detail.contains("registered publisher (process 5)"), "{e}");
    assert!(a.unauthorised(RobotTopic::Neighbors, 1, Some(77), Some(5)).is_none(), "once per process");
    assert!(a.unauthorised(RobotTopic::Odometry, 1, Some(77), Some(5)).is_some(), "and per stream");
    // they announce no tick and close none: the stream goes stale, then silent
    a.offer_odometry(&od(&p, 0, T, true));
    assert!(!a.neighbors_ready(T));
    let flags: Vec<u32> = (1..=3)
        .map(|k| {
            a.offer_odometry(&od(&p, 0, k * T, true));
            a.tick(k * T).unwrap().flags
        })
        .collect();
    assert_eq!(flags, [0, 0, FLAG_FALLBACK_BRAKE]);
    let c = a.counters();
    assert_eq!((c.neighbors.rejected_unauthorised, c.neighbors.received, c.odometry.rejected_unauthorised), (3, 4, 1));
    let kinds: Vec<_> = a.events().iter().map(|e| (e.event.as_str(), e.t_s)).collect();
    assert_eq!(kinds, [("input_rejected", 0.0), ("input_rejected", 0.0), ("stream_silent", 0.06)]);
}

#[test]
fn a_stream_going_silent_is_one_event_and_timeouts_are_counted() {
    let p = prep(|_| {});
    let mut a = Agent::new(&p, 1, Stepping::Lockstep);
    step(&mut a, &p, 0).unwrap();
    for k in 1..=5 {
        a.offer_odometry(&od(&p, 1, k * T, true));
        a.tick(k * T).unwrap();
    }
    let silent: Vec<_> = a.events().iter().filter(|e| e.event == FaultKind::StreamSilent).collect();
    assert_eq!(silent.len(), 1, "{silent:?}");
    assert_eq!(silent[0].t_s, 0.06);
    assert!(silent[0].detail.contains("neighbors: no valid sample for 3 control periods; the agent brakes"));
    a.input_timed_out(RobotTopic::Neighbors);
    assert_eq!((a.counters().neighbors.timed_out, a.counters().odometry.timed_out), (1, 0));
}

#[test]
fn a_passed_robot_idles() {
    let p = prep(|_| {});
    let mut a = Agent::new(&p, 4, Stepping::Lockstep);
    step(&mut a, &p, 0).unwrap();
    a.offer_odometry(&od(&p, 4, T, false));
    a.offer_neighbors(&nb(4, T));
    assert!(a.tick(T).is_none());
    assert!(a.counters().idle_at_end);
    assert_eq!(a.counters().ticks, 2);
}

/// Lock-step, robot 0's neighbours from an outside sensor: once its robot passed the world no
/// longer waits for the agent, which may lag behind the sensor's ticks — and, once the world
/// ended (every robot passed), get the sensor's last ticks with no new odometry for any of
/// them. It idles through them: no stale or silent odometry, no holding commands, no events.
#[test]
fn a_passed_robot_lagging_behind_an_outside_stream_idles_without_judging_its_streams() {
    let p = prep(|sc| sc.set_source(RobotTopic::Neighbors, 0, swarm_runtime::model::scenario::Source::External));
    let mut a = Agent::new(&p, 0, Stepping::Lockstep);
    step(&mut a, &p, 0).unwrap();
    // the world's last odometry: robot 0 passed, the world went on (and ended) at 10 T
    a.offer_odometry(&od(&p, 0, T, false));
    a.offer_odometry(&od(&p, 0, 10 * T - 1_000_000, false));
    for k in 1..=10 {
        a.offer_neighbors(&nb(0, k * T));
        assert_eq!(a.pending_tick(), Some(k * T));
        assert!(a.tick(k * T).is_none(), "tick {k}: the agent of a passed robot sends nothing");
    }
    let c = a.counters();
    assert!(c.idle_at_end);
    assert_eq!((c.fallback_hold_ticks, c.fallback_brake_ticks), (0, 0));
    assert_eq!((c.odometry.silent, c.neighbors.silent, c.odometry.stale + c.neighbors.stale), (0, 0, 0));
    assert!(a.events().is_empty(), "{:?}", a.events());
}

#[test]
fn a_placeholder_passes_the_tick_without_being_used() {
    let p = prep(|_| {});
    let mut a = Agent::new(&p, 0, Stepping::Lockstep);
    step(&mut a, &p, 0).unwrap();
    a.offer_odometry(&od(&p, 0, T, true));
    assert_eq!(a.pending_tick(), Some(T));
    assert!(!a.neighbors_ready(T));
    a.offer_neighbors(&Neighbors::placeholder(T));
    assert!(a.neighbors_ready(T));
    assert!(a.neighbors_of_tick(T).is_none());
    let c = a.tick(T).unwrap();
    // the stale neighbour set of tick 0 is used
    assert_eq!((c.flags, c.nbr_sample_time_ns, c.nbr_seq), (0, 0, 100));
    let k = a.counters();
    assert_eq!((k.neighbors.received, k.neighbors.stale), (1, 1));
    assert_eq!(a.pending_tick(), None);
}

#[test]
fn realtime_start_up_and_the_end_of_the_run_send_nothing() {
    let p = prep(|sc| sc.duration_s = 0.1);
    let mut a = Agent::new(&p, 0, Stepping::Realtime);
    a.offer_neighbors(&nb(0, 0));
    assert!(a.tick(0).is_none(), "no odometry yet");
    a.offer_odometry(&od(&p, 0, T, true));
    assert!(a.tick(T).is_some());
    assert!(a.in_run(4 * T) && !a.in_run(5 * T));
    assert!(step(&mut a, &p, 5 * T).is_none());
    assert_eq!(a.counters().ticks, 2);
    // lock-step: a missing stream is a fallback (hold), answered
    let mut l = Agent::new(&p, 0, Stepping::Lockstep);
    l.offer_neighbors(&nb(0, 0));
    assert_eq!(l.tick(0).unwrap().flags, FLAG_FALLBACK_HOLD);
}

#[test]
fn the_sensor_delay_shifts_the_neighbours_tick() {
    let p = prep(|sc| sc.faults.sensor_delay_s = 0.04);
    let mut a = Agent::new(&p, 0, Stepping::Lockstep);
    // ticks 0 and T: the delayed sensor has nothing yet (placeholders)
    for k in 0..2 {
        let t = k * T;
        a.offer_odometry(&od(&p, 0, t, true));
        a.offer_neighbors(&Neighbors::placeholder(t));
        assert_eq!(a.pending_tick(), Some(t));
        assert!(a.neighbors_ready(t));
        assert_eq!(a.tick(t).unwrap().flags, FLAG_FALLBACK_BRAKE, "tick {k}");
    }
    // tick 2T gets the sample of 0, which is fresh for it
    let t = 2 * T;
    a.offer_odometry(&od(&p, 0, t, true));
    assert!(!a.neighbors_ready(t));
    a.offer_neighbors(&nb(0, 0));
    assert!(a.neighbors_ready(t) && a.neighbors_of_tick(t).is_some());
    assert_eq!(a.pending_tick(), Some(t), "a delayed sample announces no new tick");
    let c = a.tick(t).unwrap();
    assert_eq!((c.flags, c.header.sample_time_ns, c.nbr_sample_time_ns), (0, t, 0));
    // realtime: ready once the sample of t − delay is there
    let mut r = Agent::new(&p, 0, Stepping::Realtime);
    r.offer_neighbors(&nb(0, T));
    assert!(!r.neighbors_ready(4 * T) && r.neighbors_ready(3 * T));
    // an external neighbours stream has no simulated delay
    let q = prep(|sc| {
        sc.faults.sensor_delay_s = 0.04;
        sc.set_source(RobotTopic::Neighbors, 0, swarm_runtime::model::scenario::Source::External);
    });
    let mut e = Agent::new(&q, 0, Stepping::Lockstep);
    e.offer_neighbors(&nb(0, 0));
    assert!(e.neighbors_ready(0) && !e.neighbors_ready(T));
}

#[test]
fn lockstep_ticks_are_taken_in_order_once() {
    let p = prep(|_| {});
    let mut a = Agent::new(&p, 0, Stepping::Lockstep);
    assert_eq!(a.pending_tick(), None);
    a.offer_odometry(&od(&p, 0, 1_000_000, true));
    assert_eq!(a.pending_tick(), None, "not a control tick");
    a.offer_neighbors(&nb(0, T));
    assert_eq!(a.pending_tick(), Some(T));
    a.offer_odometry(&od(&p, 0, T, true));
    a.tick(T).unwrap();
    assert_eq!(a.pending_tick(), None);
    a.offer_odometry(&od(&p, 0, 2 * T, true));
    assert_eq!(a.pending_tick(), Some(2 * T));
}
