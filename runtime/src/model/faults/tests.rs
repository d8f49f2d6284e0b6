use super::*;
use crate::wire::msg::NeighborRel;

fn timing() -> Timing {
    Timing { physics_dt_s: 0.001, control_period_s: 0.02, noise_period_s: 0.02, lockstep_input_timeout_s: 1.0 }
}

#[test]
fn defaults_are_off_and_valid() {
    let f = FaultSpec::default();
    assert!(!f.any());
    validate_faults(&f, 6, &timing()).unwrap();
    validate_watchdog(&WatchdogSpec::default()).unwrap();
    assert_eq!(WatchdogSpec::default().command_timeout_periods, 5);
    assert_eq!(WatchdogSpec::default().fallback, Fallback::Brake);
}

#[test]
fn validation_names_the_field() {
    let t = timing();
    let bad = |f: FaultSpec| validate_faults(&f, 6, &t).unwrap_err().0;
    assert_eq!(bad(FaultSpec { sensor_dropout: 1.5, ..Default::default() }), "faults.sensor_dropout");
    assert_eq!(bad(FaultSpec { sensor_dropout: f64::NAN, ..Default::default() }), "faults.sensor_dropout");
    assert_eq!(bad(FaultSpec { sensor_delay_s: 0.03, ..Default::default() }), "faults.sensor_delay_s");
    assert_eq!(bad(FaultSpec { sensor_delay_s: -0.02, ..Default::default() }), "faults.sensor_delay_s");
    assert_eq!(bad(FaultSpec { neighbor_noise_p_m: -1.0, ..Default::default() }), "faults.neighbor_noise_p_m");
    let w = |robot, start_s, duration_s| vec![Window { robot, start_s, duration_s }];
    assert_eq!(
        bad(FaultSpec { odometry_freeze: w(6, 1.0, 1.0), ..Default::default() }),
        "faults.odometry_freeze[0].robot"
    );
    assert_eq!(bad(FaultSpec { agent_stall: w(0, -1.0, 1.0), ..Default::default() }), "faults.agent_stall[0].start_s");
    assert_eq!(
        bad(FaultSpec { agent_stall: w(0, 1.0, 0.0), ..Default::default() }),
        "faults.agent_stall[0].duration_s"
    );
    let wd = WatchdogSpec { command_timeout_periods: 0, ..Default::default() };
    assert_eq!(validate_watchdog(&wd).unwrap_err().0, "watchdog.command_timeout_periods");
    validate_faults(&FaultSpec { sensor_delay_s: 0.06, ..Default::default() }, 6, &t).unwrap();
}

#[test]
fn dropout_is_seeded_per_control_period_and_has_the_right_rate() {
    let f = FaultSpec { sensor_dropout: 0.25, ..Default::default() };
    let mut a = SensorFaults::new(&f, 7, &timing());
    let mut b = SensorFaults::new(&f, 7, &timing());
    let mut c = SensorFaults::new(&f, 8, &timing());
    let period = 20_000_000u64;
    assert!((0..100u64).all(|k| a.delivers(3, k * period) != b.clone().dropped(3, k * period, false)));
    let (mut drops, mut differ) = (0, 0);
    for k in 0..20_000u64 {
        let t = k * period;
        let da = a.dropped(3, t, true);
        assert_eq!(da, b.dropped(3, t, true));
        // every sample time of the window ((k−1)T, kT] shares the draw
        if k > 0 {
            assert_eq!(da, a.dropped(3, t - period + 1_000_000, false));
        }
        drops += da as u32;
        differ += (da != c.dropped(3, t, true)) as u32;
    }
    let rate = drops as f64 / 20_000.0;
    assert!((rate - 0.25).abs() < 0.02, "rate {rate}");
    assert!(differ > 1000, "other seed, other draws");
    assert_eq!(a.counters().neighbor_samples_dropped, drops as u64);
    let never = FaultSpec::default();
    assert!(!SensorFaults::new(&never, 1, &timing()).dropped(0, 0, true));
    let always = FaultSpec { sensor_dropout: 1.0, ..Default::default() };
    assert!(SensorFaults::new(&always, 1, &timing()).dropped(0, 5, true));
}

#[test]
fn delay_senses_the_truth_of_t_minus_d() {
    let f = FaultSpec { sensor_delay_s: 0.04, ..Default::default() };
    let mut s = SensorFaults::new(&f, 1, &timing());
    let table = |x: f64| vec![RobotTruth { p: [x, 0.0], ..Default::default() }];
    // lockstep: only control ticks; nothing before the delay has passed
    for k in 0..10u64 {
        let t = k * 20_000_000;
        let src = s.push_truth(t, &table(k as f64));
        assert_eq!(s.delivers(0, t), k >= 2);
        let Some(want) = t.checked_sub(40_000_000) else {
            assert_eq!(src, None);
            continue;
        };
        assert_eq!(src, Some(want));
        assert_eq!(s.source().unwrap()[0].p[0], (want / 20_000_000) as f64);
    }
    // realtime: every physics step
    let mut s = SensorFaults::new(&f, 1, &timing());
    for k in 0..200u64 {
        let t = k * 1_000_000;
        assert_eq!(s.push_truth(t, &table(k as f64)), t.checked_sub(40_000_000));
    }
    assert!(s.ring.len() <= 42);
    let none = SensorFaults::new(&FaultSpec::default(), 1, &timing());
    assert!(none.source().is_none());
}

#[test]
fn noise_is_deterministic_and_of_the_configured_size() {
    let f = FaultSpec { neighbor_noise_p_m: 0.1, neighbor_noise_v_mps: 0.0, ..Default::default() };
    let mut s = SensorFaults::new(&f, 3, &timing());
    let (mut sum, mut sq, mut n) = (0.0, 0.0, 0.0);
    for k in 0..5000u64 {
        let mut out = Neighbors { count: 2, ..Default::default() };
        out.rel[0] = NeighborRel { p: [1.0, 2.0], v: [0.5, 0.5] };
        let mut again = out;
        s.perturb(1, k * 1_000_000, true, &mut out);
        s.perturb(1, k * 1_000_000, true, &mut again);
        assert_eq!(out, again);
        assert_eq!(out.rel[0].v, [0.5, 0.5], "velocity noise is off");
        assert_eq!(out.rel[2], NeighborRel::default(), "entries past count stay zero");
        let d = out.rel[0].p[0] - 1.0;
        sum += d;
        sq += d * d;
        n += 1.0;
    }
    let std = (sq / n - (sum / n).powi(2)).sqrt();
    assert!((std - 0.1).abs() < 0.01, "std {std}");
    assert_eq!(s.counters().neighbor_samples_noised, 10_000);
}

#[test]
fn odometry_freeze_holds_the_first_value_and_logs_start_and_end() {
    let f = FaultSpec {
        odometry_freeze: vec![Window { robot: 1, start_s: 0.010, duration_s: 0.005 }],
        ..Default::default()
    };
    let mut o = OdometryFaults::new(&f, 2);
    let mut ev = Vec::new();
    let mut seen = Vec::new();
    for k in 0..20u64 {
        let x = k as f64;
        assert_eq!(o.apply(0, k * 1_000_000, [x, 0.0], [x, 0.0], &mut ev).0[0], x, "robot 0 is not frozen");
        seen.push(o.apply(1, k * 1_000_000, [x, 0.0], [x, 1.0], &mut ev).0[0]);
    }
    assert_eq!(&seen[9..17], &[9.0, 10.0, 10.0, 10.0, 10.0, 10.0, 15.0, 16.0]);
    assert_eq!(o.frozen_steps(), 5);
    let names: Vec<_> = ev.iter().map(|e| (e.event.as_str(), e.robot, e.t_s)).collect();
    assert_eq!(names, vec![("odometry_frozen", Some(1), 0.010), ("odometry_resumed", Some(1), 0.015)]);
}

#[test]
fn watchdog_engages_after_the_timeout_brakes_and_resumes() {
    let wd = WatchdogSpec { command_timeout_periods: 3, ..Default::default() };
    let mut w = CommandWatchdog::new(&wd, &timing(), 2.0, 2);
    let mut ev = Vec::new();
    let p = 20_000_000u64;
    assert!(w.command(0, 0, 0, &mut ev));
    w.check(0, |_| true, &mut ev);
    // robot 0 keeps commanding; robot 1 never does after t = 0
    for step in 1..=(3 * 20) {
        let t = step * 1_000_000;
        if t % p == 0 {
            assert!(w.command(0, t, t, &mut ev));
        }
        w.check(t, |_| true, &mut ev);
        assert!(!w.engaged(0));
        assert_eq!(w.engaged(1), t >= 3 * p, "at {t}");
    }
    assert_eq!(ev.len(), 1);
    assert_eq!((ev[0].event.as_str(), ev[0].robot, ev[0].t_s), ("fallback", Some(1), 0.06));
    assert_eq!(w.fallback_accel([1.0, -0.5]), Some([-2.0, 1.0]));
    assert_eq!(w.counters().fallbacks, 1);
    assert_eq!(w.counters().fallback_steps, 1);
    // an old command is not applied; one a timeout old (newer than the last, e.g. of an agent
    // frozen while the world went on) does not end the fallback; a fresh one does
    assert!(!w.command(0, 0, 70_000_000, &mut ev));
    assert!(!w.command(1, 10_000_000, 70_000_000, &mut ev));
    assert!(w.engaged(1) && w.counters().commands_resumed == 0);
    assert!(w.command(1, 70_000_000, 70_500_000, &mut ev));
    assert!(!w.engaged(1));
    assert_eq!(ev.last().unwrap().event, FaultKind::CommandResumed);
    // a dead agent's successor is reported as resumed even without a fallback
    w.agent_died(0);
    assert!(w.command(0, 80_000_000, 80_000_000, &mut ev));
    assert_eq!(ev.last().unwrap().robot, Some(0));
    assert_eq!(w.counters().commands_resumed, 2);
    // retired robots are not watched
    let mut w = CommandWatchdog::new(&wd, &timing(), 2.0, 1);
    w.check(10 * p, |_| false, &mut ev);
    assert!(!w.engaged(0));
    let hold = WatchdogSpec { fallback: Fallback::Hold, ..Default::default() };
    assert_eq!(CommandWatchdog::new(&hold, &timing(), 2.0, 1).fallback_accel([1.0, 1.0]), None);
}

#[test]
fn stall_windows_log_start_and_end_once() {
    let f = FaultSpec { agent_stall: vec![Window { robot: 0, start_s: 0.04, duration_s: 0.04 }], ..Default::default() };
    let mut w = Windows::agent_stalls(&f, 1);
    let mut ev = Vec::new();
    let inside: Vec<bool> = (0..6u64).map(|k| w.observe(0, k * 20_000_000, &mut ev)).collect();
    assert_eq!(inside, vec![false, false, true, true, false, false]);
    assert_eq!(ev.iter().map(|e| e.event.as_str()).collect::<Vec<_>>(), vec!["agent_stalled", "agent_resumed"]);
}

#[test]
fn spec_round_trips_through_toml() {
    let f = FaultSpec {
        sensor_dropout: 0.1,
        odometry_freeze: vec![Window { robot: 1, start_s: 2.0, duration_s: 0.5 }],
        ..Default::default()
    };
    #[derive(Serialize, Deserialize)]
    struct Doc {
        faults: FaultSpec,
        watchdog: WatchdogSpec,
    }
    let text = toml::to_string(&Doc { faults: f.clone(), watchdog: WatchdogSpec::default() }).unwrap();
    let back: Doc = toml::from_str(&text).unwrap();
    assert_eq!(back.faults, f);
    let err = toml::from_str::<Doc>("[faults]\nsensor_drop = 0.1\n[watchdog]\n").err().unwrap();
    assert!(err.to_string().contains("sensor_drop"));
}

#[test]
fn fault_kinds_keep_their_snake_case_names() {
    for k in FaultKind::ALL {
        let json = serde_json::to_string(&k).unwrap();
        assert_eq!(json, format!("\"{}\"", k.as_str()));
        assert_eq!(k.to_string(), k.as_str());
        assert_eq!(serde_json::from_str::<FaultKind>(&json).unwrap(), k);
    }
    let e = FaultEvent::at(60_000_000, Some(1), FaultKind::CommandResumed, "x");
    let v: serde_json::Value = serde_json::to_value(&e).unwrap();
    assert_eq!(v["event"], "command_resumed");
    assert!(e.to_string().contains("robot 1   command_resumed (x)"), "{e}");
}
