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
    // damaged records after the magic (a flip inside an unchecked chunk's message bytes would be
    // read as different data, exit 1: where it lands depends on the file's layout)
    let mut bad = good.clone();
    for b in &mut bad[8..8 + 64] {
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

/// `swarm play RUN --lockstep --agents` into a domain of its own: today's agents against the
/// recorded inputs; returns the replay's run directory.
fn replay_with_agents(run: &Path, tag: &str) -> PathBuf {
    let out = support::run_dir(tag);
    let domain = support::domain(tag);
    let o = support::swarm(&[
        "play",
        run.to_str().unwrap(),
        "--lockstep",
        "--agents",
        "--domain",
        &domain,
        "--out",
        out.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", support::stderr(&o));
    assert!(text.contains("commands received") && text.contains("replay recording"), "{text}");
    support::assert_clean(&domain);
    out
}

/// The controller regression: the recorded inputs played tick by tick into today's agents give
/// the recorded commands back bit for bit (every stream equal, no tolerance).
fn regression(kind: ControllerKind, faults: bool, tag: &str) {
    let mut sc = Scenario { duration_s: 1.6, ..Scenario::paper_sim() };
    sc.controller.kind = kind;
    if faults {
        // the windows of every injected fault lie before 2.3 s
        sc = Scenario { duration_s: 2.6, ..support::with_injected_faults(sc) };
    }
    let run = recorded(sc, &format!("{tag}-rec"));
    let out = replay_with_agents(&run, &format!("{tag}-play"));
    let (code, text, err) = diff(&run, &out, &[]);
    assert_eq!(code, 0, "the replayed commands differ from the recorded ones:\n{text}\n{err}");
    assert!(text.contains("streams: 19 compared, 0 differ"), "{text}");
    // the replay did run today's agents: their statistics are in the replay's run directory
    let stats = support::child_stats(&out, "robot_agent-2");
    assert!(stats["published"].as_u64().unwrap() > 50, "{stats}");
}

#[test]
fn play_agents_original_controller_gives_the_recorded_commands() {
    regression(ControllerKind::Original, false, "reg-o");
}

#[test]
fn play_agents_robust_controller_with_faults_gives_the_recorded_commands() {
    regression(ControllerKind::Robust, true, "reg-rf");
}

#[test]
fn play_agents_original_controller_with_faults_gives_the_recorded_commands() {
    regression(ControllerKind::Original, true, "reg-of");
}

#[test]
fn play_agents_of_the_chosen_robots_only() {
    let r = runs();
    let out = support::run_dir("reg-k");
    let domain = support::domain("reg-k");
    let o = support::swarm(&[
        "play",
        r.one.to_str().unwrap(),
        "--lockstep",
        "--agents",
        "--robots",
        "0-2",
        "--domain",
        &domain,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    support::assert_clean(&domain);
    let (code, out_text, _) = diff(&r.one, &out, &["--json"]);
    assert_eq!(code, 1, "robots 3-5 were not played: {out_text}");
    let j = json(&out_text);
    let streams = j["streams"].as_array().unwrap();
    let differs = |name: &str| streams.iter().find(|s| s["stream"] == name).map(|s| !s["first"].is_null());
    // robots 0-2 were played and answered as recorded; 3-5 have no stream in the replay
    assert_eq!(differs("robot/1/command"), Some(false), "{out_text}");
    assert_eq!(differs("robot/4/command"), Some(true), "{out_text}");
    assert_eq!(differs("world/truth"), Some(false), "{out_text}");
}

#[test]
fn play_refuses_a_domain_where_a_service_has_a_live_publisher() {
    let r = runs();
    let domain = support::domain("play-taken");
    let cfg = swarm_runtime::ipc::domain_config(&domain).unwrap();
    let node = swarm_runtime::ipc::create_node(&cfg, "taken").unwrap();
    let _p = swarm_runtime::ipc::neighbors_publisher(&node, 3).unwrap();
    let o = support::swarm(&["play", r.one.to_str().unwrap(), "--domain", &domain, "--rate", "0"]);
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("swarm/robot/3/neighbors already has a live publisher")
            && err.contains(&format!("(process {})", std::process::id())),
        "{err}"
    );
    // nothing was published: no truth publisher came and went
    use iceoryx2::service::port_factory::PortFactory as _;
    let truth = swarm_runtime::ipc::open_truth(&node).unwrap();
    assert_eq!(truth.dynamic_config().number_of_publishers(), 0);
}

#[test]
fn play_realtime_publishes_the_recorded_samples_in_order_within_the_span() {
    use swarm_runtime::ipc;
    let r = runs();
    let rec = swarm_record::Recording::read(&r.one.join("record.mcap"), |_, _| {}).unwrap();
    let domain = support::domain("play-rt");
    let cfg = ipc::domain_config(&domain).unwrap();
    let node = ipc::create_node(&cfg, "probe").unwrap();
    let sub = ipc::neighbors_subscriber(&node, 2).unwrap();
    let mut child = support::swarm_command()
        .args(["play", r.one.to_str().unwrap(), "--domain", &domain, "--rate", "2", "--topics", "neighbors"])
        .args(["--robots", "2", "--start", "0.5", "--end", "1.2"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut got = Vec::new();
    let t = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        sub.drain(|n| got.push(*n)).unwrap();
        assert!(t.elapsed() < std::time::Duration::from_secs(60), "swarm play did not end");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    sub.drain(|n| got.push(*n)).unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want: Vec<_> =
        rec.neighbors[2].iter().filter(|n| (500_000_000..=1_200_000_000).contains(&n.header.sample_time_ns)).collect();
    assert_eq!(got.len(), want.len(), "every neighbour set of 0.5–1.2 s, once");
    for (g, w) in got.iter().zip(want) {
        let mut g = *g;
        assert!(g.header.publish_time_ns > w.header.publish_time_ns, "re-stamped on the replay's clock");
        g.header.publish_time_ns = w.header.publish_time_ns;
        assert_eq!(&g, w, "as recorded");
    }
}
