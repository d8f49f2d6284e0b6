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

/// `swarm play INPUT ARGS…` into the domain of `tag` (its own), the replay's run directory
/// that of `tag`; returns the output and that directory.
fn play_to(input: &Path, tag: &str, args: &[&str]) -> (std::process::Output, PathBuf) {
    let out = support::run_dir(tag);
    let domain = support::domain(tag);
    let place = ["--domain", &domain, "--out", out.to_str().unwrap()];
    let o = support::swarm(&[&["play", input.to_str().unwrap()][..], args, &place].concat());
    (o, out)
}

/// [`play_to`] that must succeed and leave the domain clean; returns the replay's run directory.
fn played(input: &Path, tag: &str, args: &[&str]) -> PathBuf {
    let (o, out) = play_to(input, tag, args);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", support::stderr(&o));
    assert!(text.contains("commands received") && text.contains("replay recording"), "{text}");
    support::assert_clean(&support::domain(tag));
    out
}

/// `swarm play RUN --lockstep --agents` into a domain of its own: today's agents against the
/// recorded inputs; returns the replay's run directory.
fn replay_with_agents(run: &Path, tag: &str) -> PathBuf {
    played(run, tag, &["--lockstep", "--agents"])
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
    let out = played(&r.one, "reg-k", &["--lockstep", "--agents", "--robots", "0-2"]);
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

fn plot_compare(a: &Path, b: &Path, out: &Path) -> (i32, String, String) {
    let o = support::swarm(&[
        "plot",
        "--compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stdout).into(), support::stderr(&o))
}

/// The largest command difference `swarm plot --compare` reports (m/s²).
fn largest(text: &str) -> f64 {
    let l = text.lines().find_map(|l| l.strip_prefix("largest command difference: ")).expect(text);
    l.split(' ').next().unwrap().parse().unwrap_or_else(|e| panic!("{e}: {l}"))
}

#[test]
fn plot_compare_overlays_two_runs_and_their_command_difference() {
    let r = runs();
    let out = support::fresh_dir("plot-compare");
    let (code, text, err) = plot_compare(&r.one, &r.two, &out);
    assert_eq!(code, 0, "{text}\n{err}");
    for f in ["compare_trajectories", "compare_dt_all", "compare_command"] {
        for ext in ["png", "svg"] {
            let p = out.join(format!("{f}.{ext}"));
            assert!(std::fs::metadata(&p).map(|m| m.len() > 1000).unwrap_or(false), "{} not drawn", p.display());
            assert!(text.contains(&p.display().to_string()), "{text}");
        }
    }
    let svg = std::fs::read_to_string(out.join("compare_trajectories.svg")).unwrap();
    assert!(svg.contains("A (solid)") && svg.contains("B (dashed)") && svg.contains("robot 5"), "legend");
    // another seed: other noise, other commands from the first tick on; every tick paired
    assert!(largest(&text) > 1e-6, "{text}");
    assert!(text.contains("commands without a tick of the other run: A 0, B 0"), "{text}");
    // the same seed twice: no command differs (a record.mcap works like its run directory)
    let (code, text, err) = plot_compare(&r.one.join("record.mcap"), &r.one_again, &support::fresh_dir("plot-same"));
    assert_eq!(code, 0, "{text}\n{err}");
    assert_eq!(largest(&text), 0.0, "{text}");
    // a fault: equal until robot 1's odometry freezes at 1.0 s
    let (code, text, _) = plot_compare(&r.one, &r.fault, &support::fresh_dir("plot-fault"));
    assert_eq!(code, 0);
    let at: f64 = text.split("t = ").nth(1).and_then(|s| s.split(' ').next()).unwrap().parse().unwrap();
    assert!(largest(&text) > 0.0 && at >= 1.0, "{text}");
}

#[test]
fn plot_compare_refuses_unusable_inputs_with_exit_2() {
    let r = runs();
    let dir = support::fresh_dir("plot-compare-bad");
    let good = std::fs::read(r.one.join("record.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &good[..good.len() / 3]).unwrap();
    let out = dir.join("out");
    for (a, b, want) in [
        (cut.clone(), r.one.clone(), "cut.mcap is unusable: "),
        (r.one.clone(), dir.join("nothing"), "does not exist"),
        (r.one.clone(), dir.clone(), "has no recording"),
    ] {
        let (code, text, err) = plot_compare(&a, &b, &out);
        assert_eq!(code, 2, "{text}\n{err}");
        assert!(err.contains(want) && err.lines().count() == 1, "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!out.exists(), "nothing drawn from an unusable input");
    // one run only, or --compare with a plain run: usage errors
    let o = support::swarm(&["plot", "--compare", r.one.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
    let o = support::swarm(&[
        "plot",
        r.one.to_str().unwrap(),
        "--compare",
        r.one.to_str().unwrap(),
        r.two.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
}

/// `swarm play` as a child, `f` probing the domain while it plays (until it returns true or the
/// child ends); returns the child's output.
fn play_while(args: &[&str], mut f: impl FnMut() -> bool) -> std::process::Output {
    let mut child = support::swarm_command()
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if f() {
            support::kill(child.id(), libc::SIGINT);
            break;
        }
        assert!(t.elapsed() < std::time::Duration::from_secs(120), "swarm play did not end");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    f();
    support::wait_child(child, std::time::Duration::from_secs(60), "swarm play")
}

/// A received sample equals the recorded one but for its publish stamp (the replay's clock).
fn as_recorded<T: swarm_runtime::wire::msg::Message + PartialEq + std::fmt::Debug>(got: &T, want: &T) {
    let mut g = *got;
    assert!(g.header().publish_time_ns > want.header().publish_time_ns, "re-stamped on the replay's clock");
    g.header_mut().publish_time_ns = want.header().publish_time_ns;
    assert_eq!(&g, want, "as recorded");
}

#[test]
fn play_at_rate_1_publishes_two_streams_whole_and_in_order() {
    use swarm_runtime::ipc;
    let r = runs();
    let rec = swarm_record::Recording::read(&r.one.join("record.mcap"), |_, _| {}).unwrap();
    let domain = support::domain("play-rate1");
    let node = ipc::create_node(&ipc::domain_config(&domain).unwrap(), "probe").unwrap();
    let (odo, nbr) = (ipc::odometry_subscriber(&node, 0).unwrap(), ipc::neighbors_subscriber(&node, 0).unwrap());
    let (mut go, mut gn) = (Vec::new(), Vec::new());
    let args = ["play", r.one.to_str().unwrap(), "--domain", &domain, "--rate", "1"];
    let o = play_while(
        &[&args[..], &["--topics", "odometry,neighbors", "--robots", "0", "--start", "0.2", "--end", "0.6"]].concat(),
        || {
            odo.drain(|s| go.push(*s)).unwrap();
            nbr.drain(|s| gn.push(*s)).unwrap();
            false
        },
    );
    assert!(o.status.success(), "{}", support::stderr(&o));
    let span = 200_000_000..=600_000_000;
    let wo: Vec<_> = rec.odometry[0].iter().filter(|s| span.contains(&s.header.sample_time_ns)).collect();
    assert_eq!(go.len(), wo.len(), "every odometry sample of 0.2–0.6 s, once");
    go.iter().zip(wo).for_each(|(g, w)| as_recorded(g, w));
    // a neighbour set goes out at the instant its recorded publish fell in (its delay kept)
    use swarm_replay::play::plan::{self, Kind, Selection};
    let sel = Selection {
        kinds: [Kind::Neighbors].into(),
        robots: Some([0].into()),
        start_ns: 2e8 as u64,
        end_ns: 6e8 as u64,
    };
    let wn: Vec<_> = plan::events(&rec, &sel).iter().map(|e| rec.neighbors[0][e.index]).collect();
    assert!(wn.len() >= 19, "{}", wn.len());
    assert_eq!(gn.len(), wn.len(), "every neighbour set going out in 0.2–0.6 s, once");
    gn.iter().zip(&wn).for_each(|(g, w)| as_recorded(g, w));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains(&format!("played {} messages", go.len() + gn.len())), "{text}");
}

#[test]
fn play_loop_plays_the_span_again_and_again_until_stopped() {
    use swarm_runtime::ipc;
    let r = runs();
    let rec = swarm_record::Recording::read(&r.one.join("record.mcap"), |_, _| {}).unwrap();
    let want: Vec<_> = rec.neighbors[2].iter().filter(|n| n.header.sample_time_ns <= 100_000_000).collect();
    assert!(want.len() >= 5, "{}", want.len());
    let domain = support::domain("play-loop");
    let node = ipc::create_node(&ipc::domain_config(&domain).unwrap(), "probe").unwrap();
    let sub = ipc::neighbors_subscriber(&node, 2).unwrap();
    let mut got = Vec::new();
    let passes = 3;
    let args = ["play", r.one.to_str().unwrap(), "--domain", &domain, "--topics", "neighbors", "--robots", "2"];
    let o = play_while(&[&args[..], &["--end", "0.1", "--loop"]].concat(), || {
        sub.drain(|n| got.push(*n)).unwrap();
        got.len() > passes * want.len()
    });
    assert_eq!(o.status.code(), Some(130), "Ctrl-C ends a loop, exit 130: {}", support::stderr(&o));
    assert!(got.iter().all(|n| n.header.sample_time_ns <= 100_000_000), "--end 0.1 holds");
    assert!(got.len() > passes * want.len(), "{} samples", got.len());
    for (k, g) in got.iter().take(passes * want.len()).enumerate() {
        as_recorded(g, want[k % want.len()]);
    }
}

/// The commands of a replay's recording, robot by robot.
fn replay_commands(out: &Path) -> Vec<Vec<swarm_runtime::wire::msg::Command>> {
    swarm_record::Recording::read(&out.join("record.mcap"), |_, _| {}).unwrap().commands
}

#[test]
fn play_agents_in_realtime_records_every_agents_commands() {
    let r = runs();
    let rec = swarm_record::Recording::read(&r.one.join("record.mcap"), |_, _| {}).unwrap();
    let (o, out) = play_to(&r.one, "rt-agents", &["--agents"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", support::stderr(&o));
    support::assert_clean(&support::domain("rt-agents"));
    let m = swarm_record::Recording::read(&out.join("record.mcap"), |_, _| {}).unwrap();
    assert_eq!(m.metadata["swarm"]["mode"], "realtime");
    // every input published (and recorded as published), every agent answered on the control grid
    assert_eq!(m.truth.len(), rec.truth.len());
    assert_eq!(m.odometry[3].len(), rec.odometry[3].len());
    let end = rec.truth.last().unwrap().header.sample_time_ns;
    let mut total = 0;
    for (i, c) in m.commands.iter().enumerate() {
        assert!(!c.is_empty(), "robot {i} sent no command");
        assert!(c.iter().all(|c| c.header.source == i as u32 && c.header.sample_time_ns % 20_000_000 == 0));
        assert!(c.iter().all(|c| c.header.sample_time_ns <= end + 20_000_000), "robot {i}: a tick after the end");
        assert!(c.windows(2).all(|w| w[0].header.sample_time_ns < w[1].header.sample_time_ns), "robot {i}: order");
        total += c.len();
    }
    assert!(text.contains(&format!("commands received   {total}")), "{text}");
    for i in 0..6 {
        assert!(support::child_stats(&out, &format!("robot_agent-{i}"))["published"].as_u64().unwrap() > 0);
    }
    // the replay is a recording `swarm diff` takes (realtime commands depend on the wake-ups:
    // equal or not, the verdict is 0 or 1, never unusable)
    let (code, _, err) = diff(&r.one, &out, &[]);
    assert!(code == 0 || code == 1, "{err}");
    // realtime controllers keep real time: other rates, a later start and --loop are refused
    for extra in [&["--rate", "2"][..], &["--start", "0.5"], &["--loop"]] {
        let (o, _) = play_to(&r.one, "rt-agents-refused", &[&["--agents"][..], extra].concat());
        assert_eq!(o.status.code(), Some(1), "{extra:?}");
        let err = support::stderr(&o);
        let last = err.lines().last().unwrap_or_default();
        assert!(last.starts_with("swarm: error: ") && !err.contains("panicked"), "{err}");
    }
}

/// `swarm play RUN --external command:ROBOT ARGS…` (as [`play_to`] with `tag`) against an
/// outside controller for robot `robot`: today's agent binary started by hand (standalone, not
/// by the player) in `mode`, stopped once the replay ended; returns the replay's run directory.
fn play_outside(run: &Path, tag: &str, robot: usize, mode: &str, args: &[&str]) -> PathBuf {
    let domain = support::domain(tag);
    let dir = support::fresh_dir(&format!("{tag}-agent"));
    let ext = std::process::Command::new(support::bin_dir().join("robot_agent"))
        .args(["--robot", &robot.to_string(), "--scenario", run.join("scenario.toml").to_str().unwrap()])
        .args(["--domain", &domain, "--mode", mode, "--standalone", "--run-dir", dir.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let external = format!("command:{robot}");
    let (o, out) = play_to(run, tag, &[&["--external", &external][..], args].concat());
    support::kill(ext.id(), libc::SIGTERM);
    let e = support::wait_child(ext, std::time::Duration::from_secs(30), "the outside agent");
    assert!(o.status.success(), "{}\noutside agent: {}", support::stderr(&o), support::stderr(&e));
    out
}

#[test]
fn play_external_controller_in_lockstep_gives_the_recorded_commands() {
    let r = runs();
    let out = play_outside(&r.one, "ext-ls", 1, "lockstep", &["--lockstep", "--agents"]);
    // (the player leaves the domain's files while the outside agent lives)
    let domain = support::domain("ext-ls");
    swarm_runtime::ipc::remove_domain_files(&domain).unwrap();
    support::assert_clean(&domain);
    // robot 1's commands came from the outside program (the player started no agent for it)
    assert!(!out.join("logs").join("robot_agent-1.log").exists());
    assert!(out.join("logs").join("robot_agent-0.log").exists());
    let (code, text, err) = diff(&r.one, &out, &[]);
    assert_eq!(code, 0, "the outside controller's commands differ:\n{text}\n{err}");
    assert!(!replay_commands(&out)[1].is_empty());
}

#[test]
fn play_external_controller_in_realtime_is_recorded() {
    let r = runs();
    let out = play_outside(&r.one, "ext-rt", 4, "realtime", &["--robots", "4"]);
    let cmds = replay_commands(&out);
    assert!(!cmds[4].is_empty(), "the outside controller's commands are recorded");
    assert!(cmds.iter().enumerate().all(|(i, c)| i == 4 || c.is_empty()), "only robot 4 was played");
    assert!(!out.join("logs").exists(), "no agent started");
}

/// `swarm export --rosbag2 RUN BAG [--ros2-rate HZ]`; returns the bag directory.
fn export_bag(run: &Path, tag: &str, rate: &str) -> PathBuf {
    let bag = support::fresh_dir(tag).join("bag");
    let o = support::swarm(&["export", "--rosbag2", run.to_str().unwrap(), bag.to_str().unwrap(), "--ros2-rate", rate]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    bag
}

fn play_bag(bag: &Path, scenario: &Path, tag: &str) -> PathBuf {
    played(bag, tag, &["--scenario", scenario.to_str().unwrap(), "--lockstep", "--agents"])
}

#[test]
fn play_a_rosbag2_export_drives_todays_agents_to_the_recorded_commands() {
    let r = runs();
    // every physics step in the bag: the odometry sequence numbers are the world's
    let bag = export_bag(&r.one, "bag-1k", "1000");
    let out = play_bag(&bag, &r.one.join("scenario.toml"), "bag-1k-play");
    let (code, out_text, err) = diff(&r.one, &out, &["--json"]);
    assert_eq!(code, 1, "the truth lacks what ROS 2 does not carry: {out_text}\n{err}");
    let j = json(&out_text);
    for s in j["streams"].as_array().unwrap() {
        let name = s["stream"].as_str().unwrap();
        if name == "world/truth" {
            // p and v are in the bag (/swarm/robot_<i>/odom); a and drift are not
            let fields: Vec<&str> = s["max_abs"].as_object().unwrap().keys().map(String::as_str).collect();
            // (and its source: the world's id, which no ROS 2 message carries)
            let lost = |f: &&str| f.contains(".a_") || f.contains(".drift_") || *f == "header.source";
            assert!(fields.iter().all(lost), "{fields:?}");
            assert_eq!(s["messages_a"], s["messages_b"]);
        } else {
            assert!(s["first"].is_null(), "{name} differs: {s}");
        }
    }
    // at the default 50 Hz the agents' inputs are the same samples, numbered by the bag: only
    // the odometry's sequence numbers (and the commands' odom_seq naming them) differ
    let bag = export_bag(&r.one, "bag-50", "50");
    let out = play_bag(&bag, &r.one.join("scenario.toml"), "bag-50-play");
    let (code, out_text, _) = diff(&r.one, &out, &["--json"]);
    assert_eq!(code, 1);
    let j = json(&out_text);
    for s in j["streams"].as_array().unwrap() {
        let name = s["stream"].as_str().unwrap();
        if name.ends_with("/command") {
            let fields: Vec<&str> = s["max_abs"].as_object().unwrap().keys().map(String::as_str).collect();
            assert!(fields.iter().all(|f| *f == "odom_seq"), "{name}: {fields:?}");
            assert_eq!(s["messages_a"], s["messages_b"], "{name}");
        }
        if name.ends_with("/neighbors") {
            assert!(s["first"].is_null(), "{name} differs: {s}");
        }
    }
}

/// `swarm diff` reads a rosbag2 directory as `swarm play` does (the same reader, the run's
/// scenario given): against the run it was exported from, what ROS 2 carries is equal and only
/// what it does not carry differs; a bag against itself is equal.
#[test]
fn diff_a_rosbag2_bag_against_its_run_differs_only_where_ros2_carries_nothing() {
    let r = runs();
    let bag = export_bag(&r.one, "diff-bag", "1000");
    let sc = r.one.join("scenario.toml");
    let (code, out, err) = diff(&r.one, &bag, &["--scenario", sc.to_str().unwrap(), "--json"]);
    assert_eq!(code, 1, "{out}\n{err}");
    let j = json(&out);
    assert_eq!(j["streams_compared"], 19, "{out}");
    for s in j["streams"].as_array().unwrap() {
        let name = s["stream"].as_str().unwrap();
        let fields: Vec<&str> = s["max_abs"].as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(s["messages_a"], s["messages_b"], "{name}: every message is in the bag");
        if name == "world/truth" {
            // p and v come from /swarm/robot_<i>/odom; a, drift and the world's id do not
            let lost = |f: &&str| f.contains(".a_") || f.contains(".drift_") || *f == "header.source";
            assert!(!fields.is_empty() && fields.iter().all(lost), "{fields:?}");
        } else if name.ends_with("/command") {
            // geometry_msgs/AccelStamped carries the stamp and a_c, nothing else
            assert!(s["first"]["field"].is_string(), "{name}: {s}");
            assert!(
                fields.iter().all(|f| !f.starts_with("a_c") && *f != "header.sample_time_ns"),
                "{name}: {fields:?}"
            );
        } else {
            assert!(s["first"].is_null(), "{name} differs: {s}");
        }
    }
    // a bag against itself, and in either place of the pair
    let (code, out, err) = diff(&bag, &bag, &["--scenario", sc.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("streams: 19 compared, 0 differ"), "{out}");
    let (code, _, err) = diff(&bag, &r.one, &["--scenario", "paper-sim"]);
    assert_eq!(code, 1, "{err}");
    // without the scenario, or a scenario for two recordings: unusable, exit 2, one line
    for (a, b, extra, want) in [
        (&bag, &r.one, &[][..], "a bag carries no scenario: give the run's (--scenario FILE|NAME)"),
        (&r.one, &r.two, &["--scenario", "paper-sim"][..], "--scenario is for a rosbag2 directory"),
        (&r.one, &bag, &["--scenario", "no-such-scenario"][..], "built-in"),
    ] {
        let (code, out, err) = diff(a, b, extra);
        assert_eq!(code, 2, "{want}: {out}\n{err}");
        assert!(err.contains(want) && err.lines().count() == 1 && !err.contains("panicked"), "{want}: {err}");
    }
}

/// A recording whose robot 0 neighbours came from an outside program (this test through the HIL
/// harness: a "real" sensor with a 2 cm bias, not the simulated one) replays like any other:
/// today's agents, given it back, answer as they did, bit for bit.
#[test]
fn a_recording_with_a_substituted_sensor_replays_to_the_recorded_commands() {
    use swarm_runtime::model::scenario::RobotTopic;
    let r = runs();
    let tag = "subst-rec";
    let (domain, run) = (support::domain(tag), support::run_dir(tag));
    let hil = swarm_hil::Hil::builder(short(1))
        .replace(RobotTopic::Neighbors, 0)
        .bin_dir(support::bin_dir())
        .domain(domain.clone())
        .out(&run)
        .record(true)
        .launch()
        .unwrap();
    let mut ticks = 0;
    loop {
        let truth = match hil.next_tick() {
            Ok(t) => t,
            Err(swarm_hil::HilError::RunEnded { .. }) => break,
            Err(e) => panic!("{e}"),
        };
        let mut n = hil.sense(&truth, 0);
        for rel in &mut n.rel[..n.count as usize] {
            rel.p[0] += 0.02;
        }
        hil.publish_neighbors(0, n).unwrap();
        ticks += 1;
    }
    drop(hil);
    let _ = swarm_runtime::ipc::remove_domain_files(&domain);
    support::assert_clean(&domain);
    assert!(ticks >= 80, "{ticks} ticks");
    // the outside sensor's samples are what the run recorded (not the simulated sensor's)
    let (code, out, err) = diff(&r.one, &run, &["--json"]);
    assert_eq!(code, 1, "{out}\n{err}");
    let f = firsts(&json(&out));
    let first = f.iter().min_by_key(|d| (d.2, d.0 != "robot/0/neighbors")).expect("a difference");
    assert_eq!((first.0.as_str(), first.2), ("robot/0/neighbors", 0), "{f:?}");
    assert!(first.3.starts_with("rel[0].p_x"), "{f:?}");
    let replay = replay_with_agents(&run, "subst-play");
    let (code, text, err) = diff(&run, &replay, &[]);
    assert_eq!(code, 0, "the replayed commands differ from the recorded ones:\n{text}\n{err}");
}

/// Ctrl-C (SIGINT) ends `swarm play` with exit 130, as the exit table says, after writing what
/// it played.
#[test]
fn play_stopped_by_sigint_exits_130_and_writes_what_it_played() {
    use swarm_runtime::ipc;
    let r = runs();
    // realtime (at a fifth of the recorded pace: 8 s): stopped once robot 2's first neighbour
    // sets came
    let domain = support::domain("play-int");
    let node = ipc::create_node(&ipc::domain_config(&domain).unwrap(), "probe").unwrap();
    let sub = ipc::neighbors_subscriber(&node, 2).unwrap();
    let mut got = 0;
    let o = play_while(&["play", r.one.to_str().unwrap(), "--domain", &domain, "--rate", "0.2"], || {
        sub.drain(|_| got += 1).unwrap();
        got >= 3
    });
    let (text, err) = (String::from_utf8_lossy(&o.stdout), support::stderr(&o));
    assert_eq!(o.status.code(), Some(130), "{text}\n{err}");
    assert!(text.contains("played ") && text.contains(" messages"), "{text}");
    let last = err.lines().last().unwrap_or_default();
    assert!(last.starts_with("swarm: stopped by a signal at t = "), "{err}");
    // what it played is the span up to the stop, not the whole recording
    let played: f64 =
        text.split(" s of the recording").next().and_then(|s| s.rsplit(' ').next()).unwrap().parse().unwrap();
    assert!(played < 1.5, "{text}");
    assert!(!err.contains("panicked"), "{err}");
    drop((sub, node));
    // (the player leaves the domain's files while another process of the domain lives)
    ipc::remove_domain_files(&domain).unwrap();
    support::assert_clean(&domain);
    // a lock-step regression whose outside controller of robot 1 (this test's publisher) never
    // answers: the replay waits at its first tick until Ctrl-C; its recording so far is whole
    let tag = "play-int-ls";
    let (domain, out) = (support::domain(tag), support::run_dir(tag));
    let node = ipc::create_node(&ipc::domain_config(&domain).unwrap(), "silent-controller").unwrap();
    let silent = ipc::command_publisher(&node, 1).unwrap();
    let truth = ipc::truth_subscriber(&node).unwrap();
    let mut got = 0;
    let args = ["play", r.one.to_str().unwrap(), "--lockstep", "--agents", "--external", "command:1"];
    let place = ["--tick-timeout", "600", "--domain", &domain, "--out", out.to_str().unwrap()];
    let o = play_while(&[&args[..], &place].concat(), || {
        truth.drain(|_| got += 1).unwrap();
        got > 0
    });
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("stopped by a signal at t = 0.000 s") && err.contains("its recording so far: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    drop((truth, silent, node));
    // (the player leaves the domain's files while another process of the domain lives)
    ipc::remove_domain_files(&domain).unwrap();
    support::assert_clean(&domain);
    let rec = swarm_record::Recording::read(&out.join("record.mcap"), |_, _| {}).expect("a whole recording");
    assert!(rec.metadata.get("recorder").is_none_or(|m| m.get("incomplete").is_none()), "{:?}", rec.metadata);
    assert!(!rec.truth.is_empty() && rec.truth.iter().all(|t| t.header.sample_time_ns == 0), "tick 0 only");
    // stopped while waiting for an outside controller to appear: exit 130 too
    let tag = "play-int-ext";
    let domain = support::domain(tag);
    let mut child = support::swarm_command()
        .args(["play", r.one.to_str().unwrap(), "--lockstep", "--external", "command:1", "--domain", &domain])
        .args(["--out", support::run_dir(tag).to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // (the player's node appears once it waits)
    let cfg = ipc::domain_config(&domain).unwrap();
    let t = std::time::Instant::now();
    while !swarm_runtime::ipc::domain_is_busy(&cfg).unwrap_or(false) {
        assert!(t.elapsed() < std::time::Duration::from_secs(60) && child.try_wait().unwrap().is_none());
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    support::kill(child.id(), libc::SIGINT);
    let o = support::wait_child(child, std::time::Duration::from_secs(60), "swarm play");
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(!err.contains("no outside controller") && !err.contains("panicked"), "{err}");
}

#[test]
fn play_refuses_unusable_rosbag2_directories_with_exit_2() {
    let r = runs();
    let bag = export_bag(&r.one, "bag-bad", "50");
    let sc = r.one.join("scenario.toml");
    let mcap = std::fs::read_dir(&bag)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let good = std::fs::read(&mcap).unwrap();
    let meta = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
    let variant = |tag: &str, meta_text: &str, bytes: &[u8]| {
        let d = support::fresh_dir(tag).join("bag");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("metadata.yaml"), meta_text).unwrap();
        std::fs::write(d.join(mcap.file_name().unwrap()), bytes).unwrap();
        d
    };
    let refused = |dir: &Path, scenario: Option<&Path>, want: &str| {
        let mut args = vec!["play", dir.to_str().unwrap(), "--lockstep", "--rate", "0"];
        if let Some(s) = scenario {
            args.extend(["--scenario", s.to_str().unwrap()]);
        }
        let domain = support::domain(want);
        args.extend(["--domain", &domain]);
        let o = support::swarm(&args);
        let err = support::stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want) && err.lines().count() == 1 && !err.contains("panicked"), "{want}: {err}");
    };
    refused(&bag, None, "a bag carries no scenario");
    refused(&variant("bag-cut", &meta, &good[..good.len() / 2]), Some(&sc), "is cut or damaged");
    let sqlite = meta.replace("storage_identifier: mcap", "storage_identifier: sqlite3");
    refused(&variant("bag-sqlite", &sqlite, &good), Some(&sc), "only MCAP bags play");
    let escape = meta.replace(&format!("- {}", mcap.file_name().unwrap().to_str().unwrap()), "- ../../etc/passwd");
    refused(&variant("bag-escape", &escape, &good), Some(&sc), "a bag's files lie beside it");
    // a swarm topic under another type
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
    let schema = w.add_schema("std_msgs/msg/String", "ros2msg", b"string data\n").unwrap();
    let ch = w.add_channel(schema, "/swarm/robot_0/neighbors", "cdr", &Default::default()).unwrap();
    let h = mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: 1, publish_time: 1 };
    w.write_to_known_channel(&h, &[0, 1, 0, 0, 1, 0, 0, 0, 0]).unwrap();
    w.finish().unwrap();
    let wrong = w.into_inner().into_inner();
    refused(
        &variant("bag-schema", &meta, &wrong),
        Some(&sc),
        "is `std_msgs/msg/String` in `cdr`: the swarm's topic is `swarm_msgs/msg/Neighbors`",
    );
    // a bag of other topics only: the recording of a run is no bag of the swarm's topics
    let other = support::fresh_dir("bag-other").join("bag");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("metadata.yaml"), meta.replace(mcap.file_name().unwrap().to_str().unwrap(), "x.mcap"))
        .unwrap();
    std::fs::copy(r.one.join("record.mcap"), other.join("x.mcap")).unwrap();
    refused(&other, Some(&sc), "it holds none of the swarm's input topics");
}
