//! `swarm sweep`: axes, the order of the runs, determinism across thread counts, the table;
//! `--processes` (lockstep multi-process runs) gives the in-process table.

mod support;

use std::process::Command;

use swarm_analysis::sweep::{grid, to_csv, to_json, Axis, Sweep};
use swarm_runtime::model::scenario::Scenario;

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

/// `swarm sweep` with `args` and `TMPDIR=tmp`; the table from `--json`.
fn sweep_table(args: &[&str], tmp: &std::path::Path, json: &std::path::Path) -> Vec<serde_json::Value> {
    let out = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .arg("sweep")
        .args(args)
        .arg("--json")
        .arg(json)
        .env("TMPDIR", tmp)
        .output()
        .expect("swarm runs");
    assert!(out.status.success(), "swarm sweep {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    support::json(json).as_array().expect("a table").clone()
}

const SMALL: [&str; 8] =
    ["paper-sim", "--duration", "2", "--set", "controller.k4=0.5,2", "--set", "robots=2,3", "--seeds"];

#[test]
fn a_processes_sweep_gives_the_same_table_as_the_in_process_sweep() {
    support::bin_dir(); // the process binaries, next to `swarm`
    let dir = support::fresh_dir("sweep-processes");
    let tmp = support::fresh_dir("sweep-processes-tmp");
    let prefix = support::domain("sweep-processes");
    let small: Vec<&str> = SMALL.iter().copied().chain(["2"]).collect();
    let sim = sweep_table(&small, &tmp, &dir.join("sim.json"));
    let mut args = small.clone();
    args.extend(["--processes", "--threads", "2", "--domain", &prefix]);
    let ls = sweep_table(&args, &tmp, &dir.join("lockstep.json"));
    assert_eq!(sim.len(), 8);
    assert_eq!(ls.len(), sim.len());
    for (k, (a, b)) in sim.iter().zip(&ls).enumerate() {
        let (a, b) = (a.as_object().unwrap(), b.as_object().unwrap());
        assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "the same columns");
        assert_eq!((a["mode"].as_str(), b["mode"].as_str()), (Some("sim"), Some("lockstep")));
        for (key, v) in a.iter().filter(|(key, _)| *key != "mode") {
            assert_eq!(v, &b[key], "run {k}: {key} differs between in-process and lockstep processes");
        }
        assert_eq!(a["trajectory_digest"].as_str().map(str::len), Some(64), "run {k} has a digest");
        support::assert_clean(&format!("{prefix}-{k}"));
    }
    // no run directory is left without --out (a temporary directory under TMPDIR)
    let left: Vec<_> = std::fs::read_dir(&tmp).unwrap().flatten().map(|e| e.path()).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_processes_sweep_keeps_its_run_directories_under_out_without_recording() {
    support::bin_dir();
    let tmp = support::fresh_dir("sweep-out-tmp");
    let out = support::fresh_dir("sweep-out").join("runs");
    let prefix = support::domain("sweep-out");
    let mut args: Vec<&str> = SMALL.iter().copied().chain(["1"]).collect();
    let out_s = out.to_string_lossy().into_owned();
    args.extend(["--processes", "--domain", &prefix, "--out", &out_s]);
    let rows = sweep_table(&args, &tmp, &tmp.join("t.json"));
    assert_eq!(rows.len(), 4);
    for (k, row) in rows.iter().enumerate() {
        let run = out.join(format!("run-{k:04}"));
        let summary = support::json(&run.join("summary.json"));
        assert_eq!(summary["trajectory_digest"], row["trajectory_digest"]);
        assert_eq!(summary["mode"], "lockstep");
        assert!(!run.join("record.mcap").exists(), "no recording unless asked");
        assert_eq!(support::json(&run.join("run.json"))["status"], "finished");
        support::assert_clean(&format!("{prefix}-{k}"));
    }
}

#[test]
fn bad_process_sweeps_are_refused_with_a_message() {
    let cases: [(&[&str], &str); 4] = [
        (&["--out", "x"], "--processes"),
        (&["--threads", "0"], "--threads must be at least 1"),
        (&["--processes", "--external", "neighbors:0"], "external streams"),
        (&["--processes", "--domain", "a-domain-prefix-much-too-long-for-iceoryx2"], "characters"),
    ];
    for (extra, says) in cases {
        let mut args = vec!["sweep", "paper-sim", "--duration", "1", "--set", "robots=2,3"];
        args.extend(extra);
        let out = support::swarm(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(says), "{args:?}: wanted `{says}` in: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
