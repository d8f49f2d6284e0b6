//! The scenario's `[link]` table: its loss is a pure function decided where a sample is
//! received, so `swarm sim`, a lock-step run on one host and a lock-step split run across a
//! bridge lose the same samples and end bit-identical; the bridges and the receivers count the
//! same losses; bad tables are refused by field.

mod support;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::service::port_factory::PortFactory;
use support::*;
use swarm_runtime::ipc::{self, RobotTopic};
use swarm_runtime::model::faults::FaultCounters;
use swarm_runtime::model::link::{LinkEntry, LinkSpec};
use swarm_runtime::model::scenario::Scenario;

/// Loss 0.1 on robots 0 and 1's neighbours, commands and odometry (the streams that cross the
/// bridge when their agents run on the other host).
fn lossy(seed: u64, loss: f64) -> LinkSpec {
    LinkSpec {
        seed,
        entries: vec![LinkEntry {
            services: vec!["neighbors:0-1".into(), "command:0-1".into(), "odometry:0-1".into()],
            loss,
            delay_s: 0.002,
            jitter_s: 0.001,
            ..Default::default()
        }],
    }
}

/// paper-sim with 4 robots for 2 s and the link table `link`.
fn scenario(link: LinkSpec) -> Scenario {
    let mut sc = Scenario::paper_sim();
    sc.robots = 4;
    sc.duration_s = 2.0;
    sc.link = link;
    sc
}

/// The simulation's digest and fault counters.
fn sim(sc: &Scenario) -> (String, FaultCounters) {
    let prep = sc.prepare().unwrap();
    let (summary, _, report) = swarm_sim::run_report(&prep, None, false).unwrap();
    (summary.trajectory_digest, report.counters)
}

fn write_scenario(sc: &Scenario, tag: &str) -> PathBuf {
    let path = temp_dir(tag).join("scenario.toml");
    std::fs::write(&path, sc.to_toml()).unwrap();
    path
}

fn faults(run_dir: &Path) -> FaultCounters {
    serde_json::from_value(json(&run_dir.join("stats.json"))["faults"].clone()).unwrap()
}

/// Lost samples a bridge's `bridge.json` counts for the services whose key ends in `suffix`.
fn bridge_lost(run_dir: &Path, suffix: &str) -> u64 {
    let r = json(&run_dir.join("bridge.json"));
    let link = r["link"].as_array().unwrap_or_else(|| panic!("no link counts: {r}"));
    link.iter().filter(|c| c["service"].as_str().unwrap().ends_with(suffix)).map(|c| c["lost"].as_u64().unwrap()).sum()
}

#[test]
fn the_simulation_models_link_loss_deterministically() {
    let (clean, none) = sim(&scenario(LinkSpec::default()));
    assert!(none.is_zero(), "{none:?}");
    let (zero, c0) = sim(&scenario(lossy(3, 0.0)));
    assert_eq!(zero, clean, "loss 0 (delay and jitter only) is no table");
    assert!(c0.is_zero());
    let (lossy_a, ca) = sim(&scenario(lossy(3, 0.1)));
    assert_ne!(lossy_a, clean, "the loss changes the run");
    assert!(ca.link_lost_commands > 0 && ca.link_lost_neighbors > 0 && ca.link_lost_odometry > 0, "{ca:?}");
    // 2 robots · 100 ticks per stream at 0.1
    assert!((5..50).contains(&ca.link_lost_neighbors), "{ca:?}");
    let (again, cb) = sim(&scenario(lossy(3, 0.1)));
    assert_eq!((again, cb), (lossy_a.clone(), ca), "same seed, same run");
    let (other, _) = sim(&scenario(lossy(4, 0.1)));
    assert_ne!(other, lossy_a, "another seed loses other samples");
}

#[test]
fn bad_link_tables_are_refused_by_field() {
    let mut sc = scenario(lossy(1, 1.5));
    let path = write_scenario(&sc, "link-bad");
    let o = swarm(&["scenario", "validate", path.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("link.entry[0].loss") && !stderr(&o).contains("panicked"), "{}", stderr(&o));
    sc.link = lossy(1, 0.1);
    sc.link.entries[0].services.push("command:9".into());
    let path = write_scenario(&sc, "link-bad-robot");
    let o = swarm(&["sim", path.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("link.entry[0].services") && e.contains("robot 9 is out of range"), "{e}");
    // the same table format for a bridge's --link
    let file = temp_dir("link-bad-file").join("link.toml");
    std::fs::write(&file, "[link]\n[[link.entry]]\nservices = [\"command:0\"]\njitter_s = -1\n").unwrap();
    let o =
        swarm(&["bridge", "--listen", "tcp/127.0.0.1:1", "--export", "command:0", "--link", file.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("link.entry[0].jitter_s"), "{}", stderr(&o));
    let o = swarm(&["agents", "--robots", "0", "--listen", "tcp/127.0.0.1:1", "--link", file.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("link.entry[0].jitter_s") && !stderr(&o).contains("panicked"), "{}", stderr(&o));
}

/// On one host the table is part of the model too: lock-step equals `swarm sim`, and the
/// losses show in the report: the agents' stale ticks, the world's lost commands and, for robot
/// 3 whose commands are mostly lost, the watchdog's fallback.
#[test]
fn lockstep_on_one_host_equals_the_simulation_under_link_loss() {
    let mut link = lossy(5, 0.1);
    link.entries.push(LinkEntry { services: vec!["command:3".into()], loss: 0.9, ..Default::default() });
    let sc = scenario(link);
    let (digest, want) = sim(&sc);
    assert!(want.fallbacks > 0 && want.fallback_steps > 0, "robot 3's watchdog: {want:?}");
    let path = write_scenario(&sc, "link-one");
    let (d, out) = (domain("link-one"), run_dir("link-one"));
    let o = swarm_command()
        .args(["run", path.to_str().unwrap(), "--mode", "lockstep", "--domain", &d, "--no-record", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["trajectory_digest"], digest.as_str(), "lockstep under loss differs from the simulation");
    assert_eq!(faults(&out), want, "the run counts what the simulation counts");
    let world = child_stats(&out, "world");
    let per_robot: Vec<u64> =
        world["node"]["commands_link_lost"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(per_robot.iter().sum::<u64>(), want.link_lost_commands, "{per_robot:?}");
    assert!(per_robot[3] > per_robot[0] && per_robot[2] == 0, "{per_robot:?}");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("robot 3: ") && text.contains("command(s) lost on the link"), "{text}");
    assert!(text.contains("neighbors sample(s) lost on the link"), "{text}");
    assert!(text.contains("link_lost_commands") && text.contains("fallbacks"), "{text}");
    assert_clean(&d);
}

/// A split run on loopback (`swarm run --remote-agents 0-1` with the table in its scenario,
/// `swarm agents` given the same table with `--link`): lock-step equals `swarm sim` of the same
/// scenario; the agents, the world and both bridges count the very losses the simulation has.
#[test]
fn a_lockstep_split_run_under_link_loss_equals_the_simulation() {
    let _ = bin_dir();
    let sc = scenario(lossy(9, 0.1));
    let (digest, want) = sim(&sc);
    assert!(want.link_lost_commands > 0 && want.link_lost_neighbors > 0, "{want:?}");
    let path = write_scenario(&sc, "link-split");
    let link = ["--link", path.to_str().unwrap()];
    let r = split_lockstep_run("link", &[path.to_str().unwrap()], &link);
    let (summary, run_w, run_a) = (r.summary(), r.run_w.clone(), r.run_a.clone());
    assert_eq!(summary["trajectory_digest"], digest.as_str(), "split lockstep under loss differs from the simulation");
    // the world host: the world's lost commands; the agents host: the agents' lost neighbours
    assert_eq!(faults(&run_w).link_lost_commands, want.link_lost_commands);
    let lost_nbr: u64 = (0..2)
        .map(|i| {
            let s = child_stats(&run_a, &format!("robot_agent-{i}"));
            assert_eq!(s["faults"]["link_lost_neighbors"], s["node"]["neighbors"]["link_lost"], "{s}");
            s["faults"]["link_lost_neighbors"].as_u64().unwrap()
        })
        .sum();
    assert_eq!(lost_nbr, want.link_lost_neighbors);
    // each bridge counted what it sent as lost: the same samples
    assert_eq!(bridge_lost(&run_a, "/command"), want.link_lost_commands);
    assert_eq!(bridge_lost(&run_w, "/neighbors"), want.link_lost_neighbors);
    assert!(bridge_lost(&run_w, "/odometry") > 0);
    assert_clean(&r.dw);
    assert_clean(&r.da);
}

/// Realtime (a stand-alone bridge): the samples the loss function picks are not delivered,
/// their wake-ups are; the bridge counts them.
#[test]
fn a_realtime_bridge_does_not_deliver_the_lost_samples() {
    let (d1, d2, key) = (domain("rt-a"), domain("rt-b"), domain("rt-k"));
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let table = temp_dir("link-rt").join("link.toml");
    std::fs::write(&table, "[link]\nseed = 11\n[[link.entry]]\nservices = [\"command:0\"]\nloss = 0.4\n").unwrap();
    let report = temp_dir("link-rt").join("bridge.json");
    let node1 = ipc::create_node(&ipc::domain_config(&d1).unwrap(), "test-pub").unwrap();
    let publ = ipc::command_publisher(&node1, 0).unwrap();
    let out = swarm_bridge(&[
        "--domain",
        &d1,
        "--zenoh-domain",
        &key,
        "--listen",
        &ep,
        "--export",
        "command:0",
        "--link",
        table.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    let inn = swarm_bridge(&["--domain", &d2, "--zenoh-domain", &key, "--connect", &ep, "--import", "command:0"]);
    let node2 = ipc::create_node(&ipc::domain_config(&d2).unwrap(), "test-sub").unwrap();
    let t = Instant::now();
    while ipc::open_command(&node2, 0).unwrap().dynamic_config().number_of_publishers() == 0 {
        assert!(t.elapsed() < Duration::from_secs(60), "the bridge never published in {d2}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let sub = ipc::command_subscriber(&node2, 0).unwrap();
    let (n, period) = (30u64, 20_000_000u64);
    let mut got = Vec::new();
    for k in 0..n {
        let mut c = swarm_runtime::wire::msg::Command { a_c: [k as f64, 0.0], ..Default::default() };
        (c.header.sample_time_ns, c.header.seq) = (k * period, k);
        publ.publish_raw(c).unwrap();
        // one at a time: each sample's wake-up comes, with its data or without (lost)
        let t = Instant::now();
        while !sub.wait(Duration::from_millis(100)).unwrap() {
            assert!(t.elapsed() < Duration::from_secs(60), "no wake-up for sample {k}");
        }
        sub.drain(|c| got.push(c.header.sample_time_ns)).unwrap();
    }
    let want: Vec<u64> = (0..n)
        .map(|k| k * period)
        .filter(|&t| !swarm_runtime::model::link::is_lost(11, RobotTopic::Command, 0, t, 0.4))
        .collect();
    assert!(want.len() < n as usize && !want.is_empty());
    assert_eq!(got, want, "delivered exactly the samples the loss function keeps");
    drop((sub, publ));
    let (o1, o2) = (stop_bridge(out), stop_bridge(inn));
    assert!(o1.status.success() && o2.status.success(), "{}\n{}", stderr(&o1), stderr(&o2));
    let r = json(&report);
    assert_eq!(r["link"][0]["lost"].as_u64().unwrap(), n - want.len() as u64, "{r}");
    assert_eq!(r["link"][0]["delivered"].as_u64().unwrap(), want.len() as u64, "{r}");
    drop((node1, node2));
    for d in [&d1, &d2] {
        ipc::remove_domain_files(d).unwrap();
        assert_clean(d);
    }
}
