//! ROS 2 in a run split across hosts (docs/ROS2.md, "Split runs"): the ROS 2 bridge runs beside
//! the world (`swarm run --remote-agents … --ros2-external …` on the world host); a ROS 2 node
//! gives the neighbours of a robot whose agent runs on the agents host. The two hosts are two
//! iceoryx2 domains on this machine joined by the Zenoh bridge on loopback (as
//! `swarm bench --remote` does); the ROS 2 node is Eclipse Cyclone DDS (PyPI `cyclonedds`).
//! Own iceoryx2 domains and ROS 2 domain id 46.

mod support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::{assert_clean, NO_STOP};
use swarm_launch::remote::RemoteAgents;
use swarm_launch::{Ros2Child, RunOptions};
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::model::Stepping;

/// Robot 0's agent on the agents host, its neighbours from a Cyclone DDS node that reads the
/// world host's bridge: lock-step digest = `swarm sim`.
#[test]
fn a_ros2_sensor_node_gives_a_remote_robots_neighbours_in_a_split_lockstep_run() {
    const ID: u16 = 46;
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 3.0;
    sc.timing.lockstep_input_timeout_s = 60.0; // a loaded machine may delay Python by seconds
    let (reference, _) = swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap();

    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let world = support::opts(Stepping::Lockstep, "r2split-w");
    let agents_domain = support::domain("r2split-a");
    let key = support::domain("r2split-k");
    let agents_out = support::run_dir("r2split-a");
    let mut agents = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["agents", "paper-sim", "--robots", "0,1", "--mode", "lockstep", "--domain", &agents_domain])
        .args(["--duration", "3", "--set", "timing.lockstep_input_timeout_s=60"])
        .args(["--zenoh-domain", &key, "--listen", &ep])
        .arg("--out")
        .arg(&agents_out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    let args = [ID.to_string(), sc.robots.to_string(), "0".into(), sc.controller.r_d.to_string()];
    let mut node = support::ros2::node("ros2_sensor.py", &args);

    let mut ext = sc.clone();
    ext.set_source(RobotTopic::Neighbors, 0, Source::External);
    let remote = RemoteAgents {
        robots: vec![0, 1],
        bridge_args: ["--zenoh-domain", &key, "--connect", &ep].map(String::from).to_vec(),
        ..Default::default()
    };
    remote.apply(&mut ext);
    let prep = ext.prepare().unwrap();
    let o = RunOptions {
        record: false,
        ros2: Some(Ros2Child {
            rate_hz: 50.0,
            ros_domain_id: ID,
            dds_interfaces: Vec::new(),
            externals: vec!["neighbors:0".into()],
        }),
        ..world
    };
    let out = swarm_launch::run_split(&prep, &o, &remote, &NO_STOP);
    let until = Instant::now() + Duration::from_secs(60);
    while agents.try_wait().unwrap().is_none() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = agents.kill();
    let agents_ok = agents.wait().unwrap().success();
    let mut agents_err = String::new();
    let _ = std::io::Read::read_to_string(agents.stderr.as_mut().unwrap(), &mut agents_err);
    let _ = node.kill();
    let node_err = support::ros2::stderr_of(&mut node);
    let _ = node.wait();
    let out = out.unwrap_or_else(|e| panic!("{e}\nagents host: {agents_err}\nsensor: {node_err}"));
    assert!(agents_ok, "agents host: {agents_err}");
    assert_eq!(
        out.summary.trajectory_digest, reference.trajectory_digest,
        "the split run with the ROS 2 node differs from swarm sim\nagents host: {agents_err}\nsensor: {node_err}"
    );
    // the bridge beside the world was robot 0's neighbours' publisher, one per tick
    let s = support::json(&out.run_dir.join("stats/ros2.json"));
    let sub = &s["substitutes"][0];
    assert_eq!(sub["topic"], "/swarm/robot_0/neighbors_in", "{s}");
    assert!(sub["forwarded"].as_u64().unwrap() >= 150, "{s}");
    assert_eq!(sub["rejected"], serde_json::json!({}), "{s}");
    // and robot 0's agent ran on the agents host, with no fallback
    let a0 = support::child_stats(&agents_out, "robot_agent-0");
    assert_eq!(a0["node"]["fallback_brake_ticks"], 0.0, "{a0}");
    assert!(!out.run_dir.join("logs/robot_agent-0.log").exists());
    assert_clean(&o.domain);
    assert_clean(&agents_domain);
}

/// What is not supported is refused in one line naming the layout that is.
#[test]
fn ros2_on_the_agents_host_and_a_ros2_controller_for_a_remote_robot_are_refused() {
    let o = support::swarm(&["agents", "paper-sim", "--robots", "0", "--ros2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("not taken on the agents host") && err.contains("swarm run --remote-agents"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let o = support::swarm(&["agents", "paper-sim", "--robots", "0", "--ros2-external", "neighbors:0"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("beside the world"));

    let o = support::swarm(&[
        "run",
        "--remote-agents",
        "0-1",
        "--connect",
        "tcp/127.0.0.1:9",
        "--ros2-external",
        "command:1",
        "--domain",
        &support::domain("r2split-refuse"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("--ros2-external command:1: robot 1's agent runs on the agents host"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
