//! A bridge against bad input on loopback (no namespaces needed): malformed payloads, bad
//! attachments, replays, floods and garbage run events are dropped and counted per key while
//! the valid samples are forwarded and the bridge lives on; a bridge that only connects
//! listens on no socket. (The namespace tests with mutual TLS and strangers are in
//! two_hosts.rs.)

mod support;

use std::time::Duration;

use support::*;
use swarm_bridge::forward::attachment;
use swarm_bridge::zenoh::{self, Wait};

fn client(ep: &str) -> zenoh::Session {
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"client\"").unwrap();
    cfg.insert_json5("scouting/multicast/enabled", "false").unwrap();
    cfg.insert_json5("connect/endpoints", &format!("[\"{ep}\"]")).unwrap();
    wait_for("the bridge to listen", Duration::from_secs(30), || zenoh::open(cfg.clone()).wait().ok())
}

#[test]
fn malformed_replayed_and_flooded_input_is_dropped_counted_and_the_bridge_goes_on() {
    let d = domain("trust-bad");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let report = temp_file("trust-bad.json");
    let r = report.to_str().unwrap();
    let bridge =
        swarm_bridge(&["--domain", &d, "--listen", &ep, "--import", "command:0", "--peer-timeout", "0", "--report", r]);
    let s = client(&ep);
    let key = format!("swarm/{d}/robot/0/command");
    // wait until the bridge's subscriber is known to the client (a valid sample counts)
    let len = std::mem::size_of::<swarm_runtime::wire::msg::Command>();
    let put = |bytes: Vec<u8>, att: Option<Vec<u8>>| {
        let p = s.put(key.clone(), bytes);
        match att {
            Some(a) => p.attachment(a).wait().unwrap(),
            None => p.wait().unwrap(),
        }
    };
    let good = |t: u64| Some(attachment(false, t).to_vec());
    std::thread::sleep(Duration::from_millis(1500));
    put(vec![0; len], good(10)); // valid
    put(vec![0; 1], good(11)); // 1 byte
    put(vec![0; len + 1], good(12)); // a sample and a byte
    put(vec![0; len], None); // no attachment
    put(vec![0; len], Some(vec![1, 2, 3])); // not an attachment
    put(vec![0; len], good(10)); // a replay
    put(vec![0; len * 65], good(13)); // a flood in one message
                                      // valid: the next control tick's command (the importing bridge keeps one command per tick)
    let mut next = vec![0; len];
    next[8..16].copy_from_slice(&20_000_000u64.to_le_bytes());
    put(next, good(14));
    for ev in ["garbage", "{\"Stop\":{\"from\":\"x\"}}"] {
        s.put(format!("swarm/{d}/@run"), ev).wait().unwrap();
    }
    std::thread::sleep(Duration::from_millis(1000));
    let o = stop_bridge(bridge);
    let e = stderr(&o);
    assert!(o.status.success(), "the bridge ended on bad input:\n{e}");
    assert!(!e.contains("panicked"), "{e}");
    let j = json(&report);
    assert_eq!(j["received"][0][1], 2, "the valid samples were not all forwarded: {j}");
    let dropped = &j["dropped"][&key];
    for (why, n) in [("partial sample", 2), ("bad attachment", 2), ("replay", 1), ("flood", 1)] {
        assert_eq!(dropped[why], n, "{why}: {j}");
    }
    assert_eq!(j["dropped"][format!("swarm/{d}/@run")]["not a run event"], 1, "{j}");
    // printed once per key, not once per message
    assert_eq!(e.matches(&format!("dropped a message on {key}")).count(), 1, "{e}");
    drop(s);
    assert_clean(&d);
}

/// The listening TCP sockets of process `pid` (its socket inodes in LISTEN state).
fn listening_sockets(pid: u32) -> usize {
    let inodes: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|rd| {
            rd.flatten()
                .filter_map(|e| std::fs::read_link(e.path()).ok())
                .filter_map(|l| l.to_str()?.strip_prefix("socket:[")?.strip_suffix(']').map(String::from))
                .collect()
        })
        .unwrap_or_default();
    ["/proc/net/tcp", "/proc/net/tcp6"]
        .iter()
        .flat_map(|f| {
            std::fs::read_to_string(f).unwrap_or_default().lines().skip(1).map(String::from).collect::<Vec<_>>()
        })
        .filter(|l| {
            let c: Vec<&str> = l.split_whitespace().collect();
            c.len() > 9 && c[3] == "0A" && inodes.iter().any(|i| i == c[9])
        })
        .count()
}

#[test]
fn a_bridge_that_only_connects_listens_nowhere() {
    let d = domain("trust-nolisten");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let bridge = swarm_bridge(&["--domain", &d, "--connect", &ep, "--export", "command:0", "--peer-timeout", "0"]);
    std::thread::sleep(Duration::from_millis(2000));
    let n = listening_sockets(bridge.id());
    let o = stop_bridge(bridge);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(n, 0, "a connector-only bridge listens on {n} socket(s)");
    assert_clean(&d);
}
