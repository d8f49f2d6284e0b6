//! `swarm bridge` on one host: bad endpoints, an unreachable peer, a peer of another contract,
//! a service a local process already owns, bytes and wake-ups forwarded unchanged between two
//! domains, and a split run on loopback bit-identical to `swarm sim`.

mod support;

use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::service::port_factory::PortFactory;
use support::*;
use swarm_bridge::hello::Hello;
use swarm_bridge::zenoh::{self, Wait};
use swarm_runtime::ipc;
use swarm_runtime::wire::msg::Command as Cmd;

fn failed_with(o: &Output, want: &[&str]) {
    let e = stderr(o);
    assert!(!o.status.success(), "should fail: {e}");
    for w in want {
        assert!(e.contains(w), "stderr lacks `{w}`:\n{e}");
    }
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn bad_endpoints_are_refused_by_name() {
    for (ep, why) in [
        ("127.0.0.1:7447", "no protocol"),
        ("tcp/127.0.0.1:notaport", "port `notaport`"),
        ("udp/h:1", "protocol `udp`"),
    ] {
        let o = swarm(&["bridge", "--connect", ep, "--export", "command:0"]);
        failed_with(&o, &[&format!("endpoint `{ep}`"), why]);
    }
    let o = swarm(&["bridge", "--listen", "tcp/127.0.0.1:1", "--export", "speed:0"]);
    failed_with(&o, &["unknown stream `speed`"]);
    let o = swarm(&["run", "--connect", "tcp/127.0.0.1:7447"]);
    failed_with(&o, &["give --remote-agents ROBOTS too"]);
    let o = swarm(&["run", "--remote-agents", "0-99", "--connect", "tcp/127.0.0.1:7447"]);
    failed_with(&o, &["--remote-agents", "out of range"]);
}

#[test]
fn an_unreachable_peer_is_reported_after_the_timeout() {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let d = domain("unreach");
    let o = swarm(&["bridge", "--domain", &d, "--connect", &ep, "--peer-timeout", "1", "--export", "command:0"]);
    failed_with(&o, &["no peer bridge", &ep]);
    assert_clean(&d);
}

#[test]
fn a_peer_of_another_contract_is_refused() {
    let port = free_port();
    let d = domain("contract");
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"peer\"").unwrap();
    cfg.insert_json5("scouting/multicast/enabled", "false").unwrap();
    cfg.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
    let session = zenoh::open(cfg).wait().unwrap();
    let key = format!("swarm/{d}/@bridge/other");
    let k2 = key.clone();
    let _q = session
        .declare_queryable(&key)
        .callback(move |q| {
            let h = Hello {
                contract: "deadbeef".into(),
                version: "0.0.9".into(),
                zid: "other".into(),
                live: vec![],
                now_ns: 1,
                run: None,
                started: false,
            };
            q.reply(k2.clone(), serde_json::to_vec(&h).unwrap()).wait().unwrap();
        })
        .wait()
        .unwrap();
    let ep = format!("tcp/127.0.0.1:{port}");
    let o = swarm(&["bridge", "--domain", &d, "--connect", &ep, "--peer-timeout", "20", "--export", "command:0"]);
    failed_with(&o, &["refusing peer bridge other (swarm 0.0.9)", "contract hash is deadbeef", "same swarm build"]);
    assert_clean(&d);
}

#[test]
fn a_service_with_a_local_publisher_is_not_imported() {
    let d = domain("owner");
    let node = ipc::create_node(&ipc::domain_config(&d).unwrap(), "test-owner").unwrap();
    let _p = ipc::command_publisher(&node, 0).unwrap();
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let o = swarm(&["bridge", "--domain", &d, "--listen", &ep, "--import", "command:0"]);
    failed_with(&o, &["refusing to forward `swarm/robot/0/command` into domain", "already publishes"]);
    drop((_p, node));
    ipc::remove_domain_files(&d).unwrap();
    assert_clean(&d);
}

/// Two domains joined by two bridges over loopback: every command sample arrives with its bytes
/// unchanged, in order, and wakes the listener.
#[test]
fn samples_cross_unchanged_with_their_wakeups() {
    let (d1, d2, key) = (domain("fwd-a"), domain("fwd-b"), domain("fwd-k"));
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let node1 = ipc::create_node(&ipc::domain_config(&d1).unwrap(), "test-pub").unwrap();
    let publ = ipc::command_publisher(&node1, 0).unwrap();
    let out = swarm_bridge(&["--domain", &d1, "--zenoh-domain", &key, "--listen", &ep, "--export", "command:0"]);
    let inn = swarm_bridge(&["--domain", &d2, "--zenoh-domain", &key, "--connect", &ep, "--import", "command:0"]);
    let node2 = ipc::create_node(&ipc::domain_config(&d2).unwrap(), "test-sub").unwrap();
    // the importing bridge takes the publisher slot once the peer reports the live publisher
    let t = Instant::now();
    while ipc::open_command(&node2, 0).unwrap().dynamic_config().number_of_publishers() == 0 {
        assert!(t.elapsed() < Duration::from_secs(60), "the bridge never published in {d2}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let sub = ipc::command_subscriber(&node2, 0).unwrap();
    let (mut sent, mut got) = (Vec::new(), Vec::new());
    for k in 0..20u64 {
        let mut c = Cmd { a_c: [k as f64, -0.5], odom_seq: k * 3, ..Default::default() };
        c.header.sample_time_ns = k * 100_000_000;
        c.header.seq = k;
        c.header.publish_time_ns = ipc::monotonic_ns();
        c.header.source = 0;
        publ.publish_raw(c).unwrap();
        sent.push(c);
        // one at a time: the services keep the latest 16 (safe overflow), a burst could lose some
        let t = Instant::now();
        while got.len() < sent.len() {
            assert!(t.elapsed() < Duration::from_secs(60), "got {} of {} samples", got.len(), sent.len());
            // a wake-up comes with every sample (publish_raw notifies)
            if sub.wait(Duration::from_millis(100)).unwrap() {
                sub.drain(|c| got.push(*c)).unwrap();
            }
        }
    }
    // the importing bridge moves a command's publish stamp onto its own clock (docs/MODEL.md
    // §5.1, across hosts): one host, one clock, so it stays within the offset estimate's error
    for (g, s) in got.iter().zip(&sent) {
        let moved = g.header.publish_time_ns.abs_diff(s.header.publish_time_ns);
        assert!(moved < 50_000_000, "publish stamp moved by {moved} ns on one host");
    }
    let unstamped = |v: &[Cmd]| {
        v.iter()
            .flat_map(|c| {
                let mut c = *c;
                c.header.publish_time_ns = 0;
                swarm_runtime::wire::schema::as_bytes(&c).to_vec()
            })
            .collect::<Vec<u8>>()
    };
    assert_eq!(unstamped(&got), unstamped(&sent), "bytes other than the publish stamp changed on the way");
    drop((sub, publ));
    let (o1, o2) = (stop_bridge(out), stop_bridge(inn));
    assert!(o1.status.success() && o2.status.success(), "{}\n{}", stderr(&o1), stderr(&o2));
    assert!(stderr(&o2).contains("received 20"), "{}", stderr(&o2));
    drop((node1, node2));
    for d in [&d1, &d2] {
        ipc::remove_domain_files(d).unwrap();
        assert_clean(d);
    }
}

/// `swarm run --remote-agents` and `swarm agents` on loopback (two iceoryx2 domains, one key
/// domain): lockstep equals `swarm sim`; the agents host stops when the run ends.
#[test]
fn a_split_run_on_loopback_equals_the_simulation() {
    // the process binaries are built before the agents host waits for its peer (its 30 s peer
    // timeout would not outlast a build on a loaded machine)
    let r = split_lockstep_run("split", &["paper-sim", "--robots", "4"], &[]);
    let (summary, run_w) = (r.summary(), &r.run_w);
    let sim = swarm(&["sim", "paper-sim", "--robots", "4", "--duration", "2", "--json"]);
    let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    assert_eq!(summary["trajectory_digest"], sim["trajectory_digest"], "split lockstep differs from the simulation");
    assert!(String::from_utf8_lossy(&r.agents.stdout).contains("the world host's run ended"));
    let report = json(&run_w.join("bridge.json"));
    assert!(report["received"].as_array().unwrap().iter().all(|r| r[1].as_u64().unwrap() > 0), "{report}");
    assert_clean(&r.dw);
    assert_clean(&r.da);
}

/// The two hosts of a split run must run the same scenario: a world host of 3 robots and an
/// agents host of 4 are refused at connect: both hosts exit non-zero, and the refusal names the
/// scenario fingerprints (before, the run went on with mismatched swarms).
#[test]
fn a_split_run_of_two_scenarios_is_refused_at_connect() {
    let _ = bin_dir();
    let (dw, da, key) = (domain("mis-w"), domain("mis-a"), domain("mis-k"));
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let (run_w, run_a) = (run_dir("mis-w"), run_dir("mis-a"));
    let common = ["--duration", "2", "--mode", "lockstep", "--zenoh-domain", &key, "--peer-timeout", "20"];
    let spawn = |args: &[&str], out: &std::path::Path| swarm_piped(args, &common, out);
    let agents =
        spawn(&["agents", "paper-sim", "--robots", "0-1", "--count", "4", "--domain", &da, "--listen", &ep], &run_a);
    let world = spawn(
        &[
            "run",
            "paper-sim",
            "--robots",
            "3",
            "--domain",
            &dw,
            "--remote-agents",
            "0-1",
            "--connect",
            &ep,
            "--no-record",
        ],
        &run_w,
    );
    let world = wait_child(world, Duration::from_secs(300), "the world host's run");
    let agents = wait_child(agents, Duration::from_secs(60), "swarm agents");
    let mut told = 0;
    for (o, log) in [(&world, run_w.join("logs/bridge.log")), (&agents, run_a.join("logs/bridge.log"))] {
        assert!(!o.status.success(), "a host ran a mismatched split run:\n{}", stderr(o));
        assert!(!stderr(o).contains("panicked"), "{}", stderr(o));
        let log = std::fs::read_to_string(&log).unwrap_or_default();
        told += format!("{}{log}", stderr(o)).contains("its run is not this one (scenario fingerprint") as usize;
    }
    // the bridge that queried first refuses; the other is told too unless its peer was gone
    // before its next query (the refusing bridge answers for 1.5 s more)
    assert!(told >= 1, "no host named the fingerprint refusal:\n{}\n{}", stderr(&world), stderr(&agents));
    assert_clean(&dw);
    assert_clean(&da);
}

/// A monitor already in the agents host's domain (any node that is not a run's process: `swarm
/// hz`, `swarm echo`) does not make `swarm agents` refuse the domain as in use, and its files are
/// left to it at the end; it gets `swarm/run/info` there too (the run's parameters, the start on
/// this host's clock); the split run still equals the simulation.
#[test]
fn a_monitor_in_the_agents_domain_does_not_block_swarm_agents_and_gets_the_run_info() {
    let da = domain("mon-a"); // the agents host's domain of split_lockstep_run("mon", …)
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let monitor = {
        let (da, done) = (da.clone(), done.clone());
        std::thread::spawn(move || {
            let node = ipc::create_node(&ipc::domain_config(&da).unwrap(), "monitor").unwrap();
            let sub = ipc::run_info_subscriber(&node).unwrap();
            ready_tx.send(()).unwrap();
            let mut got = None;
            while !done.load(std::sync::atomic::Ordering::SeqCst) {
                got = sub.latest().unwrap().or(got);
                std::thread::sleep(Duration::from_millis(10));
            }
            got
        })
    };
    ready_rx.recv().unwrap();
    let r = split_lockstep_run("mon", &["paper-sim", "--robots", "4"], &[]);
    done.store(true, std::sync::atomic::Ordering::SeqCst);
    let info = monitor.join().unwrap().expect("no swarm/run/info on the agents host");
    assert_eq!(r.da, da);
    let agents_err = stderr(&r.agents);
    assert!(agents_err.contains("monitor (pid"), "the files under the monitor are left with a warning:\n{agents_err}");
    assert_eq!((info.robots, info.mode, info.dt_ns), (4, swarm_runtime::wire::msg::RUN_MODE_LOCKSTEP, 1_000_000));
    assert_eq!(info.total_steps, 2000, "{info:?}"); // 2 s of 1 ms steps
                                                    // one machine: the start converted to this host's clock is the world host's, within the
                                                    // offset estimate's uncertainty (far below a millisecond on loopback)
    let t0_w = json(&r.run_w.join("run.json"))["t0_ns"].as_u64().unwrap();
    assert!(info.t0_ns.abs_diff(t0_w) < 50_000_000, "agents' t0 {} vs world's {t0_w}", info.t0_ns);
    let sim = swarm(&["sim", "paper-sim", "--robots", "4", "--duration", "2", "--json"]);
    let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    assert_eq!(r.summary()["trajectory_digest"], sim["trajectory_digest"]);
    ipc::remove_domain_files(&da).unwrap();
    assert_clean(&r.dw);
    assert_clean(&r.da);
}

/// An outside Zenoh client in Python (PyPI `eclipse-zenoh`) subscribes to the bridged truth and
/// decodes it with the published ctypes layouts (`python/swarm_client/msgs.py`), messages of
/// several samples too: the truth goes out in bursts of three, only the last one waking the
/// listeners (as a lock-step world publishes), so the bridge drains a burst in one wake-up.
#[test]
fn a_python_zenoh_client_decodes_the_bridged_truth() {
    let py = python_with_zenoh();
    let d = domain("py");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let node = ipc::create_node(&ipc::domain_config(&d).unwrap(), "test-world").unwrap();
    let publ = ipc::truth_publisher(&node).unwrap();
    let out = swarm_bridge(&["--domain", &d, "--listen", &ep, "--export", "truth", "--peer-timeout", "0"]);
    let client = Command::new(py)
        .arg(repo().join("examples/python/zenoh_truth.py"))
        .args(["--connect", &ep, "--domain", &d, "--count", "9", "--wait", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // publish until the client has its samples (it may join late: Zenoh has no history here)
    let mut k = 0u64;
    let t = Instant::now();
    let mut client = Some(client);
    while client.as_mut().unwrap().try_wait().unwrap().is_none() {
        assert!(t.elapsed() < Duration::from_secs(120), "the Python client got nothing");
        let mut truth = swarm_runtime::wire::msg::Truth { count: 3, ..Default::default() };
        truth.header.sample_time_ns = k * 1_000_000;
        for i in 0..3 {
            truth.robots[i].p = [i as f64 + 0.25, -(k as f64)];
        }
        publ.publish_with(truth, k % 3 == 2).unwrap();
        if k % 3 == 2 {
            std::thread::sleep(Duration::from_millis(20));
        }
        k += 1;
    }
    let o = client.take().unwrap().wait_with_output().unwrap();
    assert!(o.status.success(), "python client failed:\n{}", stderr(&o));
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 9);
    for (j, v) in lines.iter().enumerate() {
        let seq = v["seq"].as_u64().unwrap();
        assert_eq!(v["count"], 3);
        assert_eq!(v["sample_time_ns"].as_u64().unwrap(), seq * 1_000_000, "{v}");
        assert_eq!(v["p"][2][0].as_f64().unwrap(), 2.25, "{v}");
        assert_eq!(v["p"][1][1].as_f64().unwrap(), -(seq as f64), "{v}");
        assert_eq!(v["source"].as_u64().unwrap(), u32::MAX as u64);
        // every sample, in order, once; a wake-up only where the publisher woke
        if j > 0 {
            assert_eq!(seq, lines[j - 1]["seq"].as_u64().unwrap() + 1, "{v}");
        }
        if v["notify"] == true {
            assert_eq!(seq % 3, 2, "{v}");
        }
    }
    // a burst's wake-up drains it whole: one message of several samples
    assert!(lines.iter().any(|v| v["samples"].as_u64().unwrap() > 1), "no multi-sample message: {lines:?}");
    assert!(lines.iter().any(|v| v["notify"] == true), "{lines:?}");
    drop(publ);
    let o = stop_bridge(out);
    assert!(o.status.success(), "{}", stderr(&o));
    drop(node);
    ipc::remove_domain_files(&d).unwrap();
    assert_clean(&d);
}

#[test]
fn bench_remote_measures_every_bridged_hop() {
    // the bridges keep only the newest command per tick: a bench sending commands of one tick
    // measured no bridged sample and printed a 0 µs hop (fixed; it now fails instead)
    bin_dir();
    let dir = run_dir("bench-remote");
    let domain = support::domain("br");
    let o = swarm(&[
        "bench",
        "--remote",
        "--lockstep-duration",
        "0.5",
        "--domain",
        &domain,
        "--out",
        dir.to_str().expect("utf-8 path"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("bench_remote.json")).expect("bench_remote.json"))
            .expect("json");
    for hop in ["shm", "zenoh", "bridged", "bridged_tls"] {
        let n = v[hop]["samples"].as_u64().expect("samples");
        assert!(n >= 1000, "{hop}: {n} of 2000 samples");
        assert!(v[hop]["p50_us"].as_f64().expect("p50") > 0.0, "{hop}");
    }
    assert!(v["lockstep_realtime_factor"].as_f64().expect("factor") > 0.0);
    assert!(v["lockstep_tls_realtime_factor"].as_f64().expect("factor") > 0.0);
}
