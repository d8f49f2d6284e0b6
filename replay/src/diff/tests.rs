use super::*;
use swarm_record::{Recording, TruthSample};
use swarm_runtime::model::scenario::Scenario;
use swarm_sim::{Log, Sim};

/// A recording holding exactly what the simulation passed.
fn as_recording(log: &Log) -> Recording {
    Recording {
        truth: log
            .truth
            .iter()
            .map(|t| TruthSample { header: t.header, robots: t.robots[..t.count as usize].to_vec() })
            .collect(),
        odometry: log.odometry.clone(),
        neighbors: log.neighbors.clone(),
        commands: log.commands.clone(),
        ..Default::default()
    }
}

fn log(seed: u64) -> Log {
    let prep = Scenario { duration_s: 1.0, seed, ..Scenario::paper_sim() }.prepare().unwrap();
    let mut sim = Sim::new(&prep, false).with_log();
    while !sim.done() {
        sim.step(None).unwrap();
    }
    sim.log().unwrap().clone()
}

fn first(d: &[StreamDiff]) -> Option<&StreamDiff> {
    d.iter().find(|s| s.differs())
}

#[test]
fn the_same_run_is_equal_and_a_changed_field_is_found_with_its_size() {
    let l = log(1);
    let a = as_recording(&l);
    let none = Tolerances::default();
    let d = compare_recordings(&a, &as_recording(&l), &none);
    assert_eq!(d.len(), 1 + 6 * 3, "truth and three streams per robot");
    assert!(d.iter().all(|s| !s.differs() && s.max_abs.is_empty()), "{d:?}");

    let mut b = as_recording(&l);
    b.commands[3][17].a_c[1] += 1e-6;
    b.commands[3][20].a_c[1] += 2e-6;
    b.commands[3][20].compute_ns += 5; // wall clock: not compared
    b.commands[3][21].odom_publish_time_ns += 5;
    let d = compare_recordings(&a, &b, &none);
    let s = first(&d).expect("a difference");
    let f = s.first.as_ref().unwrap();
    assert_eq!(
        (s.stream.as_str(), f.index, f.field.as_str(), f.t_ns),
        ("robot/3/command", 17, "a_c_y", Some(340_000_000))
    );
    assert_eq!(s.differing, 2);
    assert!((s.max_abs["a_c_y"] - 2e-6).abs() < 1e-12, "{:?}", s.max_abs);
    assert_eq!(d.iter().filter(|s| s.differs()).count(), 1);

    // within a tolerance: equal, the size still reported
    let tol = Tolerances(vec!["command.a_c=1e-5".parse().unwrap()]);
    let d = compare_recordings(&a, &b, &tol);
    assert!(first(&d).is_none(), "{d:?}");
    assert!(d.iter().any(|s| s.max_abs.get("a_c_y").is_some_and(|v| *v > 1e-6)));
}

#[test]
fn counts_array_elements_and_truth_robots_are_compared() {
    let l = log(1);
    let a = as_recording(&l);
    let mut b = as_recording(&l);
    b.neighbors[1].pop();
    let d = compare_recordings(&a, &b, &Tolerances::default());
    let s = first(&d).unwrap();
    assert_eq!(
        (s.stream.as_str(), s.first.as_ref().unwrap().field.as_str()),
        ("robot/1/neighbors", "number of messages")
    );

    let mut b = as_recording(&l);
    let k = b.neighbors[2].iter().position(|n| n.count > 1).expect("a neighbour set of two");
    b.neighbors[2][k].rel[1].v[0] = 9.0;
    let d = compare_recordings(&a, &b, &Tolerances::default());
    let f = first(&d).unwrap().first.clone().unwrap();
    assert_eq!((f.index, f.field.as_str(), f.b.as_str()), (k, "rel[1].v_x", "9"));

    let mut b = as_recording(&l);
    b.truth[500].robots[4].drift[0] = 1.0;
    let s = compare_recordings(&a, &b, &Tolerances::default()).into_iter().find(|s| s.differs()).unwrap();
    assert_eq!((s.stream.as_str(), s.first.unwrap().field.as_str()), ("world/truth", "robots[4].drift_x"));
}

#[test]
fn another_seed_differs_from_its_first_noisy_sample_on() {
    let (a, b) = (as_recording(&log(1)), as_recording(&log(2)));
    let d = compare_recordings(&a, &b, &Tolerances::default());
    // the odometry noise differs from the first sample; the truth only once commands acted
    let o = d.iter().find(|s| s.stream == "robot/0/odometry").unwrap();
    assert_eq!(o.first.as_ref().map(|f| f.index), Some(0), "{o:?}");
    let t = d.iter().find(|s| s.stream == "world/truth").unwrap();
    assert!(t.first.as_ref().is_some_and(|f| f.index >= 1), "{t:?}");
}
