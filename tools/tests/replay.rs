//! `swarm diff` and `swarm play` against real recorded runs (lock-step runs of the process
//! binaries, recorded by the recorder), not against themselves: two runs of one seed are equal,
//! another seed or an injected fault differs with the right first difference, a cut, damaged or
//! repaired recording is refused with exit 2 and the reason; a replay into today's agents
//! gives back the recorded commands bit for bit.

mod support;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;

use swarm_launch::RunOptions;
use swarm_runtime::model::faults::Window;
use swarm_runtime::model::scenario::{ControllerKind, Scenario};
use swarm_runtime::model::Stepping;

/// A lock-step, recorded run of `sc`; returns its run directory.
fn recorded(sc: Scenario, tag: &str) -> PathBuf {
    let prep = sc.prepare().unwrap();
    let o = RunOptions { record: true, ..support::opts(Stepping::Lockstep, tag) };
    let out = swarm_launch::run(&prep, &o, &AtomicBool::new(false)).unwrap_or_else(|e| panic!("{e}"));
    support::assert_clean(&o.domain);
    out.run_dir
}

fn short(seed: u64) -> Scenario {
    Scenario { duration_s: 1.6, seed, ..Scenario::paper_sim() }
}

/// Robot 1's odometry frozen from 1.0 s on.
fn frozen(sc: Scenario) -> Scenario {
    let mut sc = sc;
    sc.faults.odometry_freeze = vec![Window { robot: 1, start_s: 1.0, duration_s: 0.5 }];
    sc
}

/// The runs the diff tests compare (made once): seed 1 twice, seed 2, seed 1 with a fault.
struct Runs {
    one: PathBuf,
    one_again: PathBuf,
    two: PathBuf,
    fault: PathBuf,
}

fn runs() -> &'static Runs {
    static RUNS: OnceLock<Runs> = OnceLock::new();
    RUNS.get_or_init(|| Runs {
        one: recorded(short(1), "diff-1"),
        one_again: recorded(short(1), "diff-1b"),
        two: recorded(short(2), "diff-2"),
        fault: recorded(frozen(short(1)), "diff-f"),
    })
}

fn diff(a: &Path, b: &Path, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec!["diff", a.to_str().unwrap(), b.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = support::swarm(&args);
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stdout).into(), support::stderr(&o))
}

fn json(out: &str) -> serde_json::Value {
    serde_json::from_str(out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

/// The differing streams' first differences: (stream, index, t_ns, field).
fn firsts(j: &serde_json::Value) -> Vec<(String, u64, u64, String)> {
    j["streams"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| !s["first"].is_null())
        .map(|s| {
            let f = &s["first"];
            (
                s["stream"].as_str().unwrap().to_string(),
                f["index"].as_u64().unwrap(),
                f["t_ns"].as_u64().unwrap_or(u64::MAX),
                f["field"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn diff_the_same_seed_twice_is_equal() {
    let r = runs();
    let (code, out, err) = diff(&r.one, &r.one_again, &[]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("streams: 19 compared, 0 differ") && out.contains("\nequal:"), "{out}");
    // the result files side by side: the same trajectory
    assert!(out.contains("summary.trajectory_digest"), "{out}");
    // a record.mcap works like its run directory
    let (code, out, _) = diff(&r.one.join("record.mcap"), &r.one_again.join("record.mcap"), &["--json"]);
    assert_eq!(code, 0, "{out}");
    let j = json(&out);
    assert_eq!((j["equal"].as_bool(), j["streams_compared"].as_u64()), (Some(true), Some(19)));
    assert!(j["streams"][0]["messages_a"].as_u64().unwrap() > 1500, "{out}");
}

#[test]
fn diff_another_seed_differs_from_the_first_odometry_sample() {
    let r = runs();
    let (code, out, err) = diff(&r.one, &r.two, &["--json"]);
    assert_eq!(code, 1, "{out}\n{err}");
    assert!(err.is_empty(), "a difference is not an error: {err}");
    let f = firsts(&json(&out));
    let odo = f.iter().find(|d| d.0 == "robot/0/odometry").expect("robot 0's odometry differs");
    assert_eq!((odo.1, odo.2), (0, 0), "the noise differs from the first sample: {f:?}");
    // the truth differs only once a command computed from other noise acted
    let truth = f.iter().find(|d| d.0 == "world/truth").expect("the truth differs");
    assert!(truth.1 >= 1, "{f:?}");
    let (code, text, _) = diff(&r.one, &r.two, &[]);
    assert_eq!(code, 1);
    assert!(text.contains("different: ") && text.contains("largest absolute difference per field:"), "{text}");
    assert!(text.contains("robot/0/odometry: ") && text.contains("first: message #0 (t = 0.000 s): "), "{text}");
}

#[test]
fn diff_a_fault_names_the_frozen_stream_and_its_instant_first() {
    let r = runs();
    let (code, out, err) = diff(&r.one, &r.fault, &["--json"]);
    assert_eq!(code, 1, "{out}\n{err}");
    let f = firsts(&json(&out));
    let earliest = f.iter().min_by_key(|d| (d.2, d.0 != "robot/1/odometry")).expect("a difference").clone();
    assert_eq!(earliest.0, "robot/1/odometry", "{f:?}");
    // the freeze starts at 1.0 s: everything before it is the same
    assert!((1_000_000_000..1_030_000_000).contains(&earliest.2), "{earliest:?}");
    assert!(earliest.3.starts_with("p_hat") || earliest.3.starts_with("v_hat"), "{earliest:?}");
    assert!(f.iter().all(|d| d.2 >= earliest.2), "{f:?}");
    // a tolerance larger than any difference makes them equal (every float), the integers still count
    let (code, out, _) = diff(&r.one, &r.fault, &["--tolerance", "*=1e9"]);
    assert_eq!(code, 0, "{out}");
    let (code, _, err) = diff(&r.one, &r.fault, &["--tolerance", "header.seq=1"]);
    assert_eq!(code, 2, "a tolerance on an integer field is a usage error: {err}");
    assert!(err.contains("integer fields are compared exactly"), "{err}");
}

#[test]
fn diff_refuses_cut_damaged_and_repaired_recordings_with_exit_2() {
    let r = runs();
    let good = std::fs::read(r.one.join("record.mcap")).unwrap();
    let dir = support::fresh_dir("diff-bad");
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let cut = write("cut.mcap", &good[..good.len() / 2]);
    let (code, out, err) = diff(&cut, &r.one, &[]);
    assert_eq!(code, 2, "{out}\n{err}");
    assert!(err.contains("cut.mcap is unusable: ") && err.lines().count() == 1, "{err}");
    let mut bad = good.clone();
    let mid = bad.len() / 3;
    for b in &mut bad[mid..mid + 64] {
        *b ^= 0x5a;
    }
    let damaged = write("damaged.mcap", &bad);
    let (code, _, err) = diff(&r.one, &damaged, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("damaged.mcap is unusable: "), "{err}");
    // what the launcher makes of a recorder's cut file: complete, but marked incomplete
    let note = std::collections::BTreeMap::from([("ended".to_string(), "recorder was killed by signal 9".to_string())]);
    let (fixed, _) = swarm_record::repair::rewrite_prefix(&good[..good.len() / 2], &note).unwrap();
    let repaired = write("repaired.mcap", &fixed);
    let (code, _, err) = diff(&repaired, &r.one, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("is an incomplete recording") && err.contains("killed by signal 9"), "{err}");
    let (code, _, err) = diff(&dir.join("nothing"), &r.one, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("does not exist"), "{err}");
    let (code, _, err) = diff(&dir, &r.one, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("has no recording"), "{err}");
}

#[allow(dead_code)]
fn controllers() -> [ControllerKind; 2] {
    [ControllerKind::Original, ControllerKind::Robust]
}
