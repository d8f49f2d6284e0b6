//! ROS 2 without ROS: `swarm run --ros2` publishes the run on DDS, and an independent ROS 2
//! peer — Eclipse Cyclone DDS from Python (PyPI `cyclonedds`, the DDS under ROS 2's
//! `rmw_cyclonedds_cpp`), with its own IDL types written from the ROS 2 message definitions
//! (`tools/tests/ros2/ros2_types.py`) and ROS 2's DDS names — receives it. Each test has its own
//! iceoryx2 domain and its own ROS 2 domain id; DDS stays on loopback.

mod support;

use std::collections::HashMap;
use std::path::Path;
use std::process::{Child, Command};

use serde_json::Value;
use support::ros2::stderr_of;
use support::{assert_clean, NO_STOP};
use swarm_launch::{Ros2Child, RunOptions};
use swarm_record::Recording;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;

/// The Cyclone DDS listener in ROS 2 domain `id`, once its readers exist.
fn listener(id: u16, robots: usize, out: &Path) -> Child {
    support::ros2::node("ros2_listen.py", &[id.to_string(), robots.to_string(), out.display().to_string()])
}

fn ros2(id: u16) -> Option<Ros2Child> {
    Some(Ros2Child { rate_hz: 50.0, ros_domain_id: id, dds_interfaces: Vec::new(), externals: Vec::new() })
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn xy(v: &Value) -> [f64; 2] {
    [f(&v[0]), f(&v[1])]
}

fn t_of(v: &Value) -> u64 {
    v["t"].as_u64().unwrap()
}

#[test]
fn a_cyclone_dds_node_receives_odometry_markers_and_clock_as_recorded() {
    const ID: u16 = 41;
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 3.0;
    let n = sc.robots;
    let r_s = sc.controller.r_s;
    let prep = sc.prepare().unwrap();
    let o = RunOptions { ros2: ros2(ID), ..support::opts(Stepping::Realtime, "ros2-topics") };
    let got_path = o.out.with_extension("ros2.json");
    let mut py = listener(ID, n, &got_path);
    let out = swarm_launch::run(&prep, &o, &NO_STOP).expect("the run");
    assert!(py.wait().unwrap().success(), "the listener failed");
    // the bridge leaves by itself once the world has left: the end of the run, not a death
    let events = std::fs::read_to_string(out.run_dir.join("events.json")).unwrap();
    assert!(!events.contains("process_failed"), "{events}");
    let got: HashMap<String, Vec<Value>> = serde_json::from_str(&std::fs::read_to_string(&got_path).unwrap()).unwrap();
    let rec = Recording::read(&out.run_dir.join("record.mcap"), |_, _| {}).unwrap();
    let truth: HashMap<u64, _> = rec.truth.iter().map(|t| (t.header.sample_time_ns, t)).collect();
    let period = 20_000_000u64;
    let due = rec.truth.iter().filter(|t| t.header.sample_time_ns % period == 0).count();
    assert!(due > 100, "{due} truth samples at multiples of 20 ms recorded");

    // /clock: the run's simulated time at the decimated rate, in order
    let clock: Vec<u64> = got["clock"].iter().map(t_of).collect();
    assert!(clock.len() * 3 > due, "{} of {due} clock messages", clock.len());
    assert!(clock.windows(2).all(|w| w[0] < w[1]), "{clock:?}");
    // (a sample time the recorder missed on a loaded machine — the last ones too — is still a
    // step of the run: bounded by the run's duration, not by the recording)
    let last = (sc.duration_s * 1e9).round() as u64;
    assert!(clock.iter().all(|t| t % period == 0 && *t <= last), "{clock:?}");
    assert!(clock.iter().any(|t| truth.contains_key(t)), "{clock:?}");

    let mut matched = 0;
    for i in 0..n {
        // truth odometry: world frame, robot_<i>, exactly the recorded p and v
        let odom = &got[&format!("odom/{i}")];
        assert!(odom.len() * 3 > due, "robot {i}: {} of {due} odom messages", odom.len());
        for m in odom {
            let t = t_of(m);
            assert_eq!(t % period, 0);
            assert_eq!((m["frame"].as_str(), m["child"].as_str()), (Some("world"), Some(&*format!("robot_{i}"))));
            let q: Vec<f64> = m["q"].as_array().unwrap().iter().map(f).collect();
            assert_eq!((f(&m["z"]), q), (0.0, vec![0.0, 0.0, 0.0, 1.0]));
            if let Some(s) = truth.get(&t) {
                assert_eq!((xy(&m["p"]), xy(&m["v"])), (s.robots[i].p, s.robots[i].v), "robot {i} at {t}");
                matched += 1;
            }
        }
        // the estimate: the recorded odometry p̂, v̂ of that sample time
        let est: HashMap<u64, _> = rec.odometry[i].iter().map(|o| (o.header.sample_time_ns, o)).collect();
        let e = &got[&format!("odom_estimate/{i}")];
        assert!(e.len() * 3 > due, "robot {i}: {} estimates", e.len());
        for m in e {
            if let Some(o) = est.get(&t_of(m)) {
                assert_eq!((xy(&m["p"]), xy(&m["v"])), (o.p_hat, o.v_hat), "robot {i} estimate at {}", t_of(m));
                matched += 1;
            }
        }
        // commands: a_c of the recorded command of that tick
        let cmds: HashMap<u64, _> = rec.commands[i].iter().map(|c| (c.header.sample_time_ns, c)).collect();
        let c = &got[&format!("cmd/{i}")];
        assert!(c.len() * 3 > due, "robot {i}: {} commands", c.len());
        for m in c {
            if let Some(rc) = cmds.get(&t_of(m)) {
                assert_eq!(xy(&m["a"]), rc.a_c, "robot {i}: command at {}", t_of(m));
                matched += 1;
            }
        }
        // neighbours: swarm_msgs/Neighbors, the recorded set
        let nb: HashMap<u64, _> = rec.neighbors[i].iter().map(|x| (x.header.sample_time_ns, x)).collect();
        for m in &got[&format!("neighbors/{i}")] {
            if let Some(x) = nb.get(&t_of(m)) {
                assert_eq!((m["robot"].as_u64(), m["truncated"].as_u64()), (Some(i as u64), Some(x.truncated as u64)));
                let rel = m["rel"].as_array().unwrap();
                assert_eq!(rel.len(), x.count as usize);
                for (k, r) in rel.iter().enumerate() {
                    assert_eq!((xy(&r[0]), xy(&r[1])), (x.rel[k].p, x.rel[k].v));
                }
                matched += 1;
            }
        }
    }
    assert!(matched > 0);

    // /tf: world → robot_<i> at the truth
    for m in &got["tf"] {
        let t = m["t"][0].as_u64().unwrap();
        assert_eq!(m["parent"].as_array().unwrap().len(), n);
        for i in 0..n {
            assert_eq!(m["parent"][i], "world");
            assert_eq!(m["child"][i].as_str(), Some(&*format!("robot_{i}")));
            if let Some(s) = truth.get(&t) {
                assert_eq!(xy(&m["p"][i]), s.robots[i].p);
            }
        }
    }
    assert!(!got["tf"].is_empty());

    // /swarm/robot_states: each robot's active flag of the truth of that time
    let states = &got["robot_states"];
    let mut compared = 0;
    assert!(states.len() * 3 > due, "{} of {due} robot states", states.len());
    for m in states {
        assert_eq!((t_of(m) % period, m["frame"].as_str()), (0, Some("world")));
        let active: Vec<bool> = m["active"].as_array().unwrap().iter().map(|b| b.as_bool().unwrap()).collect();
        assert_eq!(active.len(), n);
        if let Some(s) = truth.get(&t_of(m)) {
            let want: Vec<bool> = s.robots[..n].iter().map(|r| r.active & 1 != 0).collect();
            assert_eq!(active, want, "at {}", t_of(m));
            compared += 1;
        }
    }
    assert!(compared > 0);

    // /swarm/markers: the tube's three lines, each robot a disc of 2 r_s at its true position
    let markers = &got["markers"];
    assert!(markers.len() >= 10, "{} markers messages in 3 s", markers.len());
    for m in markers {
        let t = t_of(m);
        assert_eq!(t % 100_000_000, 0, "markers at 10 Hz");
        let ms = m["markers"].as_array().unwrap();
        let tube: Vec<_> = ms.iter().filter(|x| x["ns"] == "tube").collect();
        assert_eq!(tube.len(), 3);
        assert!(tube.iter().all(|x| x["type"] == 4 && x["points"].as_u64().unwrap() > 10 && x["frame"] == "world"));
        let robots: Vec<_> = ms.iter().filter(|x| x["ns"] == "robots").collect();
        assert_eq!(robots.len(), n);
        for (i, x) in robots.iter().enumerate() {
            assert_eq!((x["type"].as_i64(), x["id"].as_i64()), (Some(3), Some(i as i64)));
            assert_eq!(xy(&x["scale"]), [2.0 * r_s, 2.0 * r_s]);
            assert!(["active", "passed", "colliding", "fallback"].contains(&x["text"].as_str().unwrap()));
            if let Some(s) = truth.get(&t) {
                assert_eq!(xy(&x["p"]), s.robots[i].p);
            }
        }
    }

    // the bridge's counts per topic: every due clock sample went out, nothing failed
    let stats: Value =
        serde_json::from_str(&std::fs::read_to_string(out.run_dir.join("stats/ros2.json")).unwrap()).unwrap();
    assert_eq!(stats["ros_domain_id"], ID);
    let published = |topic: &str| stats["topics"][topic]["published"].as_u64().unwrap_or(0);
    assert!(published("/clock") as usize >= due * 9 / 10, "{stats}");
    assert!(published("/clock") as usize >= clock.len());
    assert_eq!(published("/swarm/robot_0/odom"), published("/clock"));
    for (topic, c) in stats["topics"].as_object().unwrap() {
        assert_eq!(c["failed"], 0, "{topic}: {c}");
    }
    // its own CPU over the run (getrusage of its process, every thread): what swarm bench --ros2
    // reports beside the swarm's; some, and no more than over its whole life
    let (cpu, life) = (f(&stats["loop_cpu_s"]), f(&stats["cpu_s"]));
    assert!(cpu > 0.0 && cpu <= life, "{stats}");
    assert!(out.run_dir.join("logs/ros2.log").is_file());
    assert_clean(&o.domain);
}

#[test]
fn ros2_flags_need_ros2_and_bad_values_are_refused_in_one_line() {
    for (args, want) in [
        (&["run", "--ros2-rate", "10"][..], "need --ros2"),
        (&["run", "--ros2", "--ros2-rate", "0"][..], "--ros2-rate 0"),
        (&["run", "--ros2", "--ros-domain-id", "233"][..], "out of range"),
        (&["run", "--ros2", "--dds-interface", "eth0"][..], "--dds-interface \"eth0\""),
    ] {
        let o = support::swarm(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

fn externals(id: u16, ext: &[&str]) -> Option<Ros2Child> {
    Some(Ros2Child { externals: ext.iter().map(|s| s.to_string()).collect(), ..ros2(id).unwrap() })
}

/// The Cyclone DDS sensor node for robot `robot` (`extra`: its test flags), once ready.
fn sensor(id: u16, robots: usize, robot: usize, r_d: f64, extra: &[&str]) -> Child {
    let mut args = vec![id.to_string(), robots.to_string(), robot.to_string(), r_d.to_string()];
    args.extend(extra.iter().map(|s| s.to_string()));
    support::ros2::node("ros2_sensor.py", &args)
}

fn ros2_stats(run_dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(run_dir.join("stats/ros2.json")).expect("stats/ros2.json")).unwrap()
}

/// The scenario with robot 0's neighbours from a ROS 2 node: paper-sim for `duration_s`.
fn sensor_scenario(duration_s: f64) -> Scenario {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = duration_s;
    sc.timing.lockstep_input_timeout_s = 60.0; // a loaded machine may delay Python by seconds
    sc
}

/// (b) The node is started only once the bridge runs, as a user would after `swarm run`: the
/// bridge opens robot 0's iceoryx2 publisher (which the launcher waits for) only when DDS
/// discovery shows the node with its readers, so the node hears tick 0 (before: the run
/// started at once and tick 0's odometry went out before the node was discovered: it never
/// answered, the tick waited 60 s and robot 0 braked). The WHOLE run, until every robot has
/// passed (paper-sim at 70 s ends at 53.5 s): the node reads who is active from
/// `/swarm/robot_states` (before: the odometry alone, exact only until the first robot passed,
/// so the test stopped at 4 s). Once robot 0 has passed, the world no longer waits for its agent,
/// which may lag behind the node's ticks and, when the world ends, get the node's last ones with
/// no new odometry: its agent idles through them (before, it judged them and reported its
/// odometry silent with holding ticks near the end).
#[test]
fn a_cyclone_dds_sensor_node_started_after_the_bridge_gives_the_simulations_run_in_lockstep() {
    const ID: u16 = 42;
    let sc = sensor_scenario(70.0);
    let (reference, _) = swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap();
    // the reference run: robots pass one after another, the last well before the duration
    let all_passed = reference.all_passed_at_s.expect("every robot passes in swarm sim");
    assert_eq!(reference.passed, sc.robots);
    assert!(all_passed < 65.0, "{all_passed}");
    let mut ext = sc.clone();
    ext.set_source(swarm_runtime::ipc::RobotTopic::Neighbors, 0, swarm_runtime::model::scenario::Source::External);
    let prep = ext.prepare().unwrap();
    let o = RunOptions {
        record: false,
        ros2: externals(ID, &["neighbors:0"]),
        // the node starts only after the bridge, and a loaded machine may take long to start
        // Python and to discover it: not what this test is about
        external_timeout: std::time::Duration::from_secs(300),
        ..support::opts(Stepping::Lockstep, "ros2-ls")
    };
    support::python_with_ros2_peer(); // the venv made before the run, not while it waits
    let log = o.out.join("logs/ros2.log");
    let (robots, r_d) = (sc.robots, sc.controller.r_d);
    let late = std::thread::spawn(move || {
        // the bridge's first line is written once its DDS participant exists
        let until = std::time::Instant::now() + std::time::Duration::from_secs(300);
        while !std::fs::read_to_string(&log).is_ok_and(|t| t.contains("robots to ROS 2 domain")) {
            assert!(std::time::Instant::now() < until, "the ROS 2 bridge never started");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        sensor(ID, robots, 0, r_d, &[])
    });
    let out = swarm_launch::run(&prep, &o, &NO_STOP);
    let mut node = late.join().expect("the sensor node started");
    let _ = node.kill();
    let err = stderr_of(&mut node);
    let out = out.unwrap_or_else(|e| panic!("{e}\nsensor: {err}"));
    let a0 = support::child_stats(&out.run_dir, "robot_agent-0");
    let s = ros2_stats(&out.run_dir);
    assert_eq!(
        out.summary.trajectory_digest, reference.trajectory_digest,
        "the ROS 2 node's run differs from swarm sim\nsensor: {err}\nagent 0: {}\nbridge: {s}",
        a0["node"]
    );
    assert_eq!((out.summary.passed, out.summary.all_passed_at_s), (sc.robots, Some(all_passed)));
    assert!(out.input_report.is_empty(), "{:?}", out.input_report);
    assert_eq!(a0["node"]["neighbors"]["rejected"], 0.0, "{a0}");
    assert_eq!(a0["node"]["fallback_brake_ticks"], 0.0, "{a0}");
    let sub = &s["substitutes"][0];
    assert_eq!(sub["topic"], "/swarm/robot_0/neighbors_in");
    // one per tick while robot 0 is active: its agent waits for them (the barrier); after it
    // has passed, the world no longer waits for robot 0's inputs, so the bridge's last ticks
    // may not be forwarded before the run ends (seen: 2 of 2675 in CI)
    let robot0_passed = reference.progress[0].passed_at_s.expect("robot 0 passes in swarm sim");
    let ticks = (robot0_passed / 0.02) as u64;
    assert!(sub["forwarded"].as_u64().unwrap() >= ticks, "{ticks} ticks: {s}");
    assert!(s["topics"]["/swarm/robot_states"]["published"].as_u64().unwrap() >= ticks, "{s}");
    assert_eq!(sub["rejected"], serde_json::json!({}), "{s}");
    assert_clean(&o.domain);
}

#[test]
fn a_cyclone_dds_controller_node_drives_robot_1_in_realtime() {
    const ID: u16 = 43;
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 3.0;
    sc.set_source(swarm_runtime::ipc::RobotTopic::Command, 1, swarm_runtime::model::scenario::Source::External);
    let prep = sc.prepare().unwrap();
    let o = RunOptions { ros2: externals(ID, &["command:1"]), ..support::opts(Stepping::Realtime, "ros2-ctl") };
    let mut node = support::ros2::node("ros2_controller.py", &[ID.to_string(), "1".into()]);
    let out = swarm_launch::run(&prep, &o, &NO_STOP);
    let st = node.wait().unwrap();
    let err = stderr_of(&mut node);
    let out = out.unwrap_or_else(|e| panic!("{e}\ncontroller: {err}"));
    assert!(st.success(), "{err}");
    // no agent for robot 1: the world applied the ROS 2 node's commands, as recorded
    assert!(!out.run_dir.join("logs/robot_agent-1.log").exists());
    let w = support::child_stats(&out.run_dir, "world");
    let applied = w["node"]["commands_from"][1].as_f64().unwrap();
    assert!(applied >= 50.0, "{applied} commands of robot 1 applied: {w}");
    let s = ros2_stats(&out.run_dir);
    let forwarded = s["substitutes"][0]["forwarded"].as_u64().unwrap();
    assert!(forwarded as f64 >= applied, "{s}");
    let rec = Recording::read(&out.run_dir.join("record.mcap"), |_, _| {}).unwrap();
    let cmds = &rec.commands[1];
    assert!(cmds.len() >= 50, "{} commands of robot 1 recorded", cmds.len());
    // each one the node's: a = K (V - v̂) of the estimate of its tick, stamped with that tick
    let est: HashMap<u64, _> = rec.odometry[1].iter().map(|o| (o.header.sample_time_ns, o)).collect();
    let mut checked = 0;
    for c in cmds {
        assert_eq!(c.header.sample_time_ns % 20_000_000, 0);
        if let Some(e) = est.get(&c.header.sample_time_ns) {
            assert_eq!(c.a_c, [2.0 * (0.5 - e.v_hat[0]), -2.0 * e.v_hat[1]]);
            checked += 1;
        }
    }
    assert!(checked > 0);
    assert_clean(&o.domain);
}

#[test]
fn bad_ros2_input_is_rejected_and_counted_and_the_bridge_runs_on() {
    const ID: u16 = 44;
    let mut sc = sensor_scenario(5.0);
    sc.set_source(swarm_runtime::ipc::RobotTopic::Neighbors, 0, swarm_runtime::model::scenario::Source::External);
    let prep = sc.prepare().unwrap();
    let o = RunOptions {
        record: false,
        ros2: externals(ID, &["neighbors:0"]),
        ..support::opts(Stepping::Realtime, "ros2-bad")
    };
    // the admitted node sends NaN, stamps 1 s ahead, a wrong robot and 33 neighbours among good
    // samples, then dies after 100; a second node publishes on the same topic all along
    let r_d = sc.controller.r_d.to_string();
    let mut node = sensor(ID, sc.robots, 0, sc.controller.r_d, &["--mode", "mixed", "--stop-after", "100"]);
    let run = std::thread::spawn(move || swarm_launch::run(&prep, &o, &NO_STOP).map(|out| (out, o)));
    // the second node starts once the first has published (so the first is the one admitted),
    // not after a fixed time: on a loaded machine the first may not have started by then
    let first = support::ros2::line_of(&mut node);
    assert_eq!(first, "published the first", "the first node did not publish");
    let mut second = sensor(ID, sc.robots, 0, sc.controller.r_d, &[]);
    let (out, o) = run.join().unwrap().expect("the run goes on");
    let _ = second.kill();
    let _ = node.wait();
    let s = ros2_stats(&out.run_dir);
    let sub = &s["substitutes"][0];
    let rejected = |why: &str| sub["rejected"][why].as_u64().unwrap_or(0);
    assert!(rejected("second_publisher") >= 1, "{s}");
    assert_eq!(sub["lost"], true, "the dead node's stream is lost: {s}");
    // what the contract carries, the agent rejects as it rejects any outside sample
    let a0 = support::child_stats(&out.run_dir, "robot_agent-0");
    let n = &a0["node"]["neighbors"];
    for why in ["rejected_nonfinite", "rejected_ahead", "rejected_wrong_source", "rejected_over_capacity"] {
        assert!(n[why].as_f64().unwrap_or(0.0) >= 1.0, "{why}: {n}");
    }
    assert!(a0["node"]["fallback_brake_ticks"].as_f64().unwrap() > 0.0, "{a0}");
    assert!(n["silent"].as_f64().unwrap() >= 1.0, "the stream went silent once the node died: {n}");
    // the bridge ran to the end of the run and published throughout
    assert!(s["topics"]["/clock"]["published"].as_u64().unwrap() >= 200, "{s}");
    let _ = r_d;
    assert_clean(&o.domain);
}

#[test]
fn export_rosbag2_is_read_back_by_rosbags_and_mcap_ros2() {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 1.0;
    let prep = sc.prepare().unwrap();
    let o = support::opts(Stepping::Lockstep, "ros2-bag");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap();
    let bag = out.run_dir.join("bag");
    let _ = std::fs::remove_dir_all(&bag);
    let e = support::swarm(&["export", "--rosbag2", out.run_dir.to_str().unwrap(), bag.to_str().unwrap()]);
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    let again = support::swarm(&["export", "--rosbag2", out.run_dir.to_str().unwrap(), bag.to_str().unwrap()]);
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("exists already"));
    let json = out.run_dir.join("bag.json");
    let r = Command::new(support::python_with_ros2_peer())
        .arg(support::ros2::script("read_bag.py"))
        .arg(&bag)
        .arg(support::repo().join("ros2/swarm_msgs/msg"))
        .arg(&json)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let got: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(got["profile"], "ros2");
    let rec = Recording::read(&out.run_dir.join("record.mcap"), |_, _| {}).unwrap();
    let n = sc.robots;
    let ticks = rec.truth.iter().filter(|t| t.header.sample_time_ns % 20_000_000 == 0).count() as u64;
    let topics = got["topics"].as_object().unwrap();
    assert_eq!(topics.len(), 4 * n + 4, "{:?}", topics.keys().collect::<Vec<_>>());
    let types = [
        ("/clock", "rosgraph_msgs/msg/Clock"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/swarm/markers", "visualization_msgs/msg/MarkerArray"),
        ("/swarm/robot_0/odom", "nav_msgs/msg/Odometry"),
        ("/swarm/robot_0/odom_estimate", "nav_msgs/msg/Odometry"),
        ("/swarm/robot_0/cmd", "geometry_msgs/msg/AccelStamped"),
        ("/swarm/robot_0/neighbors", "swarm_msgs/msg/Neighbors"),
        ("/swarm/robot_states", "swarm_msgs/msg/RobotStates"),
    ];
    for (t, ty) in types {
        assert_eq!(topics[t]["type"], ty, "{t}");
        // every message decoded again by mcap-ros2-support from the bag's own ros2msg schema
        let m = &got["mcap_ros2"][t];
        assert_eq!(
            (m["schema"].as_str(), m["encoding"].as_str(), m["message_encoding"].as_str()),
            (Some(ty), Some("ros2msg"), Some("cdr"))
        );
        assert_eq!(m["count"], topics[t]["count"], "{t}");
        assert_eq!(
            m["messages"],
            topics[t]["messages"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| {
                    let mut x = x.clone();
                    x.as_object_mut().unwrap().remove("log_time");
                    x
                })
                .collect::<Vec<_>>()
                .into_iter()
                .collect::<Value>(),
            "{t}: rosbags and mcap-ros2 read different values"
        );
    }
    assert_eq!(topics["/clock"]["count"], ticks);
    assert_eq!(topics["/tf"]["depth"], 100);
    let truth: HashMap<u64, _> = rec.truth.iter().map(|t| (t.header.sample_time_ns, t)).collect();
    // /swarm/robot_states, as live: each robot's active flag of the truth of that time
    let states = topics["/swarm/robot_states"]["messages"].as_array().unwrap();
    assert_eq!((states.len() as u64, &topics["/swarm/robot_states"]["depth"]), (ticks, &serde_json::json!(5)));
    for m in states {
        let want: Vec<bool> = truth[&t_of(m)].robots[..n].iter().map(|r| r.active & 1 != 0).collect();
        let active: Vec<bool> = m["active"].as_array().unwrap().iter().map(|b| b.as_bool().unwrap()).collect();
        assert_eq!((active, m["frame"].as_str()), (want, Some("world")), "at {}", t_of(m));
    }
    for i in 0..n {
        let odom = topics[&format!("/swarm/robot_{i}/odom")]["messages"].as_array().unwrap();
        assert_eq!(odom.len() as u64, ticks);
        for m in odom {
            let s = truth[&t_of(m)];
            assert_eq!((xy(&m["p"]), xy(&m["v"])), (s.robots[i].p, s.robots[i].v));
        }
        let cmds = topics[&format!("/swarm/robot_{i}/cmd")]["messages"].as_array().unwrap();
        assert_eq!(cmds.len(), rec.commands[i].len());
        for (m, c) in cmds.iter().zip(&rec.commands[i]) {
            assert_eq!((t_of(m), xy(&m["a"])), (c.header.sample_time_ns, c.a_c));
        }
        let nb = topics[&format!("/swarm/robot_{i}/neighbors")]["messages"].as_array().unwrap();
        let recorded = rec.neighbors[i].iter().filter(|x| x.header.sample_time_ns % 20_000_000 == 0).count();
        assert_eq!(nb.len(), recorded);
    }
    let markers = topics["/swarm/markers"]["messages"].as_array().unwrap();
    assert!(markers.iter().all(|m| m["n"] == 3 + n as u64 && m["ns"] == serde_json::json!(["robots", "tube"])));
    // a bag's log times are the run's dates: start + the sample time
    let clock = topics["/clock"]["messages"].as_array().unwrap();
    let d = clock[1]["log_time"].as_u64().unwrap() - clock[0]["log_time"].as_u64().unwrap();
    assert_eq!(d, t_of(&clock[1]) - t_of(&clock[0]));
    assert!(bag.join("metadata.yaml").is_file());
    assert_clean(&o.domain);
}
