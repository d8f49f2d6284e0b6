//! `swarm sweep`: axes, the order of the runs, determinism across thread counts, the table.

use swarm_runtime::scenario::Scenario;
use swarm_tools::analysis::sweep::{grid, to_csv, to_json, Axis, Sweep};

fn small() -> Sweep {
    let mut base = Scenario::paper_sim();
    base.duration_s = 2.0;
    let axes = vec![Axis::parse("controller.k4=0.5,2").unwrap(), Axis::parse("robots=2:4:2").unwrap()];
    Sweep { base, axes, seeds: 2 }
}

#[test]
fn axes_parse_lists_ranges_and_arrays() {
    let a = Axis::parse("controller.k_v=1:2:0.5").unwrap();
    assert_eq!(a.key, "controller.k_v");
    assert_eq!(a.values, vec![toml::Value::Float(1.0), toml::Value::Float(1.5), toml::Value::Float(2.0)]);
    let a = Axis::parse("controller.feedforward=off,filtered").unwrap();
    assert_eq!(a.values.len(), 2);
    let a = Axis::parse("start.positions=[[0.0, 0.0], [1.0, 0.0]]").unwrap();
    assert_eq!(a.values.len(), 1, "commas inside brackets do not split");
    assert!(Axis::parse("robots=5:1:1").is_err());
    assert!(Axis::parse("robots").is_err());
}

#[test]
fn the_same_sweep_gives_the_same_table_on_any_number_of_threads() {
    let sw = small();
    assert_eq!(sw.len(), 8);
    let one = sw.run(1, &|_, _| {}).unwrap();
    let two = sw.run(2, &|_, _| {}).unwrap();
    let four = sw.run(4, &|_, _| {}).unwrap();
    assert_eq!(one, two);
    assert_eq!(one, four);
    assert_eq!(to_csv(&one), to_csv(&four));
    // order: first axis slowest, seeds fastest
    let order: Vec<(String, String, u64)> =
        one.iter().map(|r| (r.params[0].1.to_string(), r.params[1].1.to_string(), r.seed)).collect();
    assert_eq!(order[0], ("0.5".into(), "2".into(), 1));
    assert_eq!(order[1], ("0.5".into(), "2".into(), 2));
    assert_eq!(order[2], ("0.5".into(), "4".into(), 1));
    assert_eq!(order[7], ("2".into(), "4".into(), 2));
    for r in &one {
        assert_eq!(r.summary.robots, r.params[1].1.as_integer().unwrap() as usize);
        assert_eq!(r.summary.seed, r.seed);
    }
    // different seeds differ (noise is on)
    assert_ne!(one[0].summary.trajectory_digest, one[1].summary.trajectory_digest);
}

#[test]
fn the_table_has_one_row_per_run_with_parameters_and_summary() {
    let rows = small().run(2, &|_, _| {}).unwrap();
    let csv = to_csv(&rows);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + rows.len());
    for col in ["controller.k4", "robots", "seed", "collisions", "median_progress_m", "trajectory_digest", "progress"] {
        assert!(lines[0].split(',').any(|c| c == col), "no column {col} in {}", lines[0]);
    }
    let json = to_json(&rows);
    assert_eq!(json.as_array().unwrap().len(), rows.len());
    assert_eq!(json[0]["controller.k4"], 0.5);
    let cells = grid(&rows, "median_progress_m", "controller.k4", Some("robots"));
    assert_eq!(cells.len(), 4);
    assert!(cells.iter().all(|c| c.3 == 2 && c.2.is_finite()));
}

#[test]
fn an_invalid_combination_is_an_error_naming_the_key() {
    let mut sw = small();
    sw.axes.push(Axis::parse("controller.k_v=1,-1").unwrap());
    let e = sw.run(2, &|_, _| {}).unwrap_err();
    assert_eq!(e.field, "controller.k_v");
    assert!(e.message.contains("controller.k_v=-1"), "{e}");
}
