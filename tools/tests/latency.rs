//! Latency figures of real multi-process runs (latency.json, applied_commands.csv), `swarm
//! report` and `swarm bench`. Facts only (presence, ordering, counts, per-sample identities),
//! no timing thresholds.

mod support;

use std::path::Path;
use std::process::Command;

use support::{assert_clean, opts, NO_STOP};
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;
use swarm_runtime::report::latency::{Figures, Histogram, LatencyReport, APPLIED_HEADER, REPORT_KEYS};

fn ordered(name: &str, f: &Figures) {
    assert!(
        f.p50_us <= f.p90_us && f.p90_us <= f.p99_us && f.p99_us <= f.p999_us && f.p999_us <= f.max_us,
        "{name}: percentiles out of order: {f:?}"
    );
    assert!(f.p50_us >= 0.0, "{name}: {f:?}");
    // the embedded histogram is the one the figures come from
    let h = Histogram::decode(&f.hdr).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(h.count(), f.count, "{name}");
    assert_eq!(h.figures().p99_us, f.p99_us, "{name}");
}

/// One row of applied_commands.csv.
#[derive(Debug)]
struct Applied {
    robot: usize,
    s2c: u64,
    c2a: u64,
    e2e: u64,
    compute: u64,
    cmd_pub: u64,
    applied: u64,
    state_wall: u64,
    odom_sample: u64,
    applied_step: u64,
    odom_pub: u64,
    nbr_pub: u64,
    step_wall: u64,
    state_pub: u64,
    e2s: u64,
}

fn read_applied(dir: &Path) -> Vec<Applied> {
    let text = std::fs::read_to_string(dir.join("applied_commands.csv")).expect("applied_commands.csv");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(APPLIED_HEADER));
    let cols: Vec<&str> = APPLIED_HEADER.split(',').collect();
    let at = |name: &str| cols.iter().position(|c| *c == name).unwrap();
    lines
        .map(|l| {
            let v: Vec<u64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(v.len(), cols.len(), "{l}");
            Applied {
                robot: v[at("robot")] as usize,
                s2c: v[at("sensor_to_command_ns")],
                c2a: v[at("command_to_actuation_ns")],
                e2e: v[at("end_to_end_ns")],
                compute: v[at("compute_ns")],
                cmd_pub: v[at("command_publish_ns")],
                applied: v[at("applied_ns")],
                state_wall: v[at("state_wall_ns")],
                odom_sample: v[at("odom_sample_ns")],
                applied_step: v[at("applied_step")],
                odom_pub: v[at("odom_publish_ns")],
                nbr_pub: v[at("nbr_publish_ns")],
                step_wall: v[at("step_wall_ns")],
                state_pub: v[at("state_published_ns")],
                e2s: v[at("end_to_state_ns")],
            }
        })
        .collect()
}

/// Everything the latency figures of a finished run must satisfy; returns the report and rows.
fn check_run(dir: &Path, robots: usize) -> (LatencyReport, Vec<Applied>) {
    let text = std::fs::read_to_string(dir.join("latency.json")).expect("latency.json");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
    keys.sort();
    let mut want: Vec<_> = REPORT_KEYS.iter().map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(keys, want, "top-level keys of latency.json");
    for k in ["sensor_to_command", "command_to_actuation", "end_to_end", "end_to_state", "compute"] {
        for f in ["p50_us", "p90_us", "p99_us", "p999_us", "max_us", "count"] {
            assert!(v[k][f].is_number(), "{k}.{f} missing");
        }
    }
    let r: LatencyReport = serde_json::from_value(v).unwrap();
    for (n, f) in [
        ("sensor_to_command", &r.sensor_to_command),
        ("command_to_actuation", &r.command_to_actuation),
        ("end_to_end", &r.end_to_end),
        ("end_to_state", &r.end_to_state),
        ("compute", &r.compute),
    ] {
        ordered(n, f);
    }
    for p in ["world", "relative_sensor", "robot_agent"] {
        ordered(&format!("jitter {p}"), &r.jitter[p]);
        assert!(r.deadline_misses.contains_key(p), "deadline_misses.{p}");
    }
    assert_eq!(r.robots.len(), robots);

    // counts: every histogram counts each applied command once
    let rows = read_applied(dir);
    let n = rows.len() as u64;
    assert!(n > 0, "the world applied no command");
    for f in [&r.sensor_to_command, &r.command_to_actuation, &r.end_to_end, &r.end_to_state, &r.compute] {
        assert_eq!(f.count, n);
    }
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap();
    let procs = stats["processes"].as_array().unwrap();
    let world = procs.iter().find(|p| p["name"] == "world").unwrap();
    // (a command naming no input sample, a hold before the first odometry, has no figures)
    let without_inputs = world["node"]["commands_without_inputs"].as_u64().unwrap();
    assert_eq!(world["node"]["commands_applied"].as_f64().unwrap() as u64, n + without_inputs);
    assert_eq!(
        r.jitter["relative_sensor"].count,
        procs.iter().find(|p| p["name"] == "relative_sensor").unwrap()["loops"].as_u64().unwrap()
    );
    let mut agent_misses = 0;
    for x in &r.robots {
        let mine: Vec<&Applied> = rows.iter().filter(|a| a.robot == x.robot).collect();
        for f in [&x.sensor_to_command, &x.command_to_actuation, &x.end_to_end, &x.end_to_state, &x.compute, &x.jitter]
        {
            ordered(&format!("robot {}", x.robot), f);
        }
        assert_eq!(x.end_to_end.count, mine.len() as u64, "robot {}", x.robot);
        assert_eq!(x.compute.count, mine.len() as u64);
        assert!(x.jitter.count > 0, "robot {}'s agent recorded no wake-up", x.robot);
        // the robot's largest end-to-end sample lies in the top histogram bucket
        let m = mine.iter().map(|a| a.e2e).max().unwrap_or(0);
        let h = Histogram::decode(&x.end_to_end.hdr).unwrap();
        assert!(
            h.max_ns() >= m && h.max_ns() as f64 <= m as f64 * 1.001 + 1.0,
            "robot {}: {} vs {m}",
            x.robot,
            h.max_ns()
        );
        let a = procs.iter().find(|p| p["name"] == format!("robot_agent-{}", x.robot)).unwrap();
        assert_eq!(x.deadline_misses, a["deadline_misses"].as_u64().unwrap());
        agent_misses += x.deadline_misses;
    }
    assert_eq!(r.deadline_misses["robot_agent"], agent_misses);
    assert_eq!(r.deadline_misses["world"], world["deadline_misses"].as_u64().unwrap());

    per_sample(&rows);
    (r, rows)
}

/// Per sample: end_to_end ≥ sensor_to_command + command_to_actuation, each part from the
/// stamps, and the causal chain of the stamps.
fn per_sample(rows: &[Applied]) {
    for a in rows {
        assert!(a.e2e >= a.s2c + a.c2a, "end_to_end {} < {} + {}", a.e2e, a.s2c, a.c2a);
        // the controller step lies between receiving the inputs and publishing the command
        assert!(a.s2c >= a.compute, "sensor_to_command {} < compute {}", a.s2c, a.compute);
        assert_eq!(a.c2a, a.applied - a.cmd_pub, "applied before it was published");
        assert_eq!(a.e2e, a.applied - a.state_wall);
        // a command applies at a step after the state it was computed from
        assert!(a.applied_step * 1_000_000 >= a.odom_sample);
        // the causal chain: actuation ≥ command publish ≥ input publish ≥ the state's time
        assert!(a.applied >= a.cmd_pub, "actuation {} before the command's publish {}", a.applied, a.cmd_pub);
        assert!(a.cmd_pub >= a.odom_pub.max(a.nbr_pub), "command published before its inputs");
        assert!(
            a.odom_pub.min(a.nbr_pub) >= a.state_wall,
            "an input published before its state's time: odometry {} (of {}), neighbours {}, state {}: {a:?}",
            a.odom_pub,
            a.odom_sample,
            a.nbr_pub,
            a.state_wall
        );
        // the first state reflecting it goes out after it acted
        assert!(a.state_pub >= a.applied && a.e2s >= a.e2e, "end_to_state {} < end_to_end {}", a.e2s, a.e2e);
        assert_eq!(a.e2s, a.state_pub - a.state_wall);
    }
}

/// Realtime: each command acts at the instant it became visible (its publish stamp), inside
/// the step whose integration it joined, so neither the actuation instants nor `end_to_end`
/// lie on the 1 ms grid any more (docs/MODEL.md §5.1).
fn acts_at_arrival(rows: &[Applied]) {
    const DT: u64 = 1_000_000;
    for a in rows {
        assert_eq!(a.applied, a.cmd_pub.max(a.step_wall), "acts when it became visible");
        assert!(a.step_wall <= a.applied && a.applied < a.step_wall + DT, "outside its step");
    }
    let off_grid = rows.iter().filter(|a| a.applied != a.step_wall).count();
    assert!(off_grid > 0, "every command acted exactly at a step start");
    let e2e_multiples = rows.iter().filter(|a| a.e2e % DT == 0).count();
    assert!(e2e_multiples < rows.len(), "every end_to_end is a multiple of the physics step");
}

#[test]
fn realtime_latency_figures_are_present_and_consistent() {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = 2.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Realtime, "lat-rt");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{e}"));
    let (r, rows) = check_run(&out.run_dir, sc.robots);
    // realtime: the world paced every step boundary (t0 … t_2000); every agent's commands reached it
    assert_eq!(r.jitter["world"].count, 2001);
    acts_at_arrival(&rows);
    for i in 0..sc.robots {
        assert!(rows.iter().any(|a| a.robot == i), "no command of robot {i} applied");
    }
    assert_clean(&o.domain);

    // swarm report shows the run
    let rep = Command::new(env!("CARGO_BIN_EXE_swarm")).arg("report").arg(&out.run_dir).output().unwrap();
    assert!(rep.status.success(), "{}", String::from_utf8_lossy(&rep.stderr));
    let text = String::from_utf8_lossy(&rep.stdout);
    for needle in [
        "trajectory digest",
        "end_to_end",
        "end_to_state",
        "sensor_to_command",
        "command_to_actuation",
        "compute",
        "jitter world",
        "deadline misses",
        "robot 5",
        "relative_sensor",
        "robot_agent-0",
    ] {
        assert!(text.contains(needle), "`swarm report` lacks {needle}:\n{text}");
    }
    assert!(text.split_whitespace().any(|w| w == r.end_to_end.count.to_string()), "count not shown:\n{text}");
}

/// The start of a realtime run waits until every process has connected its ports (`Connect`,
/// `Armed`), and the start time is chosen after that: the first ticks of 50 agents find their
/// odometry and neighbours as every later tick does (before, the world spent the first steps
/// connecting to 100 subscribers and publishers, and at 50 robots nearly every agent went
/// silent at t = 40–60 ms).
#[test]
fn a_realtime_run_of_50_robots_starts_without_a_stall() {
    let mut sc = Scenario::paper_sim();
    sc.robots = 50;
    sc.duration_s = 0.5;
    let prep = sc.prepare().unwrap();
    let o = support::quiet_opts(Stepping::Realtime, "start50");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{e}"));
    let silent: Vec<_> = support::events(&out.run_dir)
        .into_iter()
        .filter(|e| e.event == swarm_runtime::model::faults::FaultKind::StreamSilent && e.t_s <= 0.1)
        .collect();
    assert!(silent.is_empty(), "agents went silent in the first five ticks: {silent:?}");
    // every agent acted on inputs from its first ticks on
    for i in 0..sc.robots {
        let a = support::child_stats(&out.run_dir, &format!("robot_agent-{i}"));
        assert!(a["received"].as_u64().unwrap() > 0, "robot {i} received nothing: {a}");
    }
    assert_clean(&o.domain);
}

#[test]
fn lockstep_counts_every_command_of_every_tick() {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 1.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Lockstep, "lat-ls");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{e}"));
    let (r, rows) = check_run(&out.run_dir, sc.robots);
    // 1 s at 20 ms: ticks at 0, 20, …, 980 ms, every robot active, one command each
    let ticks = 50;
    assert_eq!(r.end_to_end.count, ticks * sc.robots as u64);
    for x in &r.robots {
        assert_eq!(x.end_to_end.count, ticks);
        assert_eq!(x.jitter.count, ticks, "robot {}'s agent woke once per tick", x.robot);
    }
    // lockstep: each command applies at the very step it was computed from; no world schedule
    for a in &rows {
        assert_eq!(a.applied_step * 1_000_000, a.odom_sample);
    }
    assert_eq!(r.jitter["world"].count, 0);
    assert_eq!(r.deadline_misses["world"], 0);
    assert_clean(&o.domain);
}

#[test]
fn swarm_report_refuses_what_is_not_a_run() {
    let dir = support::run_dir("not-a-run");
    std::fs::create_dir_all(&dir).unwrap();
    for (path, msg) in [(dir.clone(), "not a run directory"), (dir.join("missing"), "no such directory")] {
        let out = Command::new(env!("CARGO_BIN_EXE_swarm")).arg("report").arg(&path).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(msg), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn swarm_bench_writes_its_table_and_json() {
    // make sure the process binaries are next to `swarm`
    support::bin_dir();
    let dir = support::run_dir("bench");
    let domain = support::domain("b");
    let out = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["bench", "--robots", "1,3", "--duration", "0.5", "--lockstep-duration", "1", "--repeats", "1"])
        .args(["--floor-duration", "0.3", "--background-load", "1"])
        .arg("--out")
        .arg(&dir)
        .args(["--domain", &domain])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Machine:") && text.contains("| M |") && text.contains("real time"), "{text}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("bench.json")).unwrap()).unwrap();
    assert!(!v["machine"]["cpu_model"].as_str().unwrap().is_empty());
    assert!(v["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(!v["machine"]["kernel"].as_str().unwrap().is_empty());
    let rows = v["realtime"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for (row, m) in rows.iter().zip([1, 3]) {
        assert_eq!(row["robots"], m);
        for k in ["end_to_end_p50_us", "end_to_end_p99_us", "end_to_end_max_us", "cpu_s_per_sim_s"] {
            assert!(row[k].as_f64().unwrap() > 0.0, "{k} of M = {m}");
        }
        assert!(row["end_to_end_p50_us"].as_f64() <= row["end_to_end_p99_us"].as_f64());
        assert!(row["world_deadline_misses"].is_u64());
        assert!(row["commands_applied"].as_u64().unwrap() > 0);
        // start-up CPU of the swarm's processes (not the recorder's)
        assert!(row["startup_cpu_ms_max"].as_f64().unwrap() >= row["startup_cpu_ms_mean"].as_f64().unwrap());
        let who = row["startup_cpu_max_process"].as_str().unwrap();
        assert!(who == "world" || who == "relative_sensor" || who.starts_with("robot_agent-"), "{who}");
        // each loop's CPU per iteration
        for k in ["world_cpu_us_per_step", "sensor_cpu_us_per_step", "agent_cpu_us_per_tick"] {
            assert!(row[k].as_f64().unwrap() > 0.0, "{k} of M = {m}");
        }
    }
    // the background load ran beside it, and is gone
    assert_eq!(v["background_load"], 1);
    let left = support::processes_mentioning("swarm busy");
    assert!(left.is_empty(), "busy processes left behind: {left:?}");
    // the floor, measured in the same bench, and every realtime row against it
    let f = &v["floor"];
    for lp in ["loop_1khz", "loop_50hz"] {
        assert!(f[lp]["wakes"].as_u64().unwrap() > 0, "{lp}");
        assert!(f[lp]["cpu_s_per_s"].as_f64().unwrap() > 0.0, "{lp}");
        assert!(f[lp]["lateness_p50_us"].as_f64() <= f[lp]["lateness_p99_us"].as_f64(), "{lp}");
    }
    assert_eq!(f["loop_1khz"]["wakes"], 300);
    let hops = f["hop"]["hops"].as_u64().unwrap();
    assert_eq!(hops + 2 * f["hop"]["lost"].as_u64().unwrap(), 600, "two hops per ping");
    assert!(f["hop"]["p50_us"].as_f64().unwrap() > 0.0);
    let vs = v["vs_floor"].as_array().unwrap();
    assert_eq!(vs.len(), 2);
    for (x, row) in vs.iter().zip(rows) {
        assert_eq!(x["robots"], row["robots"]);
        assert_eq!(x["end_to_end_p50_us"]["swarm"], row["end_to_end_p50_us"]);
        assert_eq!(x["loop_cpu"]["swarm"], row["loop_cpu_s_per_sim_s"]);
        for k in ["end_to_end_p50_us", "end_to_end_p99_us", "sensor_to_command_p50_us", "loop_cpu"] {
            let (s, fl) = (x[k]["swarm"].as_f64().unwrap(), x[k]["floor"].as_f64().unwrap());
            assert!(fl > 0.0, "{k}: no floor");
            assert_eq!(x[k]["ratio"].as_f64().unwrap(), s / fl, "{k}");
        }
    }
    assert!(text.contains("Floor of this machine") && text.contains("against the floor"), "{text}");
    assert_clean(&format!("{domain}-fl"));
    let l = &v["lockstep"];
    assert_eq!(l["digests_equal"], true);
    assert!(l["lockstep_x"].as_f64().unwrap() > 0.0 && l["sim_x"].as_f64().unwrap() > 0.0);
    for tag in ["rt1", "rt3", "ls0"] {
        assert_clean(&format!("{domain}-{tag}"));
    }
}
