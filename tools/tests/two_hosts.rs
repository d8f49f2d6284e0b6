//! Two "hosts" on one machine: two network namespaces joined by a veth pair (addresses only in
//! those namespaces), each process also in a private mount namespace with its own tmpfs on
//! `/dev/shm` and `/tmp/iceoryx2`, so no shared memory can pass between the hosts. World,
//! sensor and two robots' agents on host A, the other robots' agents on host B, joined by the
//! Zenoh bridges. Needs root (`ip netns`, `unshare`, `mount`); skipped with a message otherwise.
//! The namespaces are removed whatever happens.

mod support;

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use support::*;

/// The two namespaces; removed on drop.
struct Hosts {
    a: String,
    b: String,
    addr_b: String,
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in [&self.a, &self.b] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output().expect("ip runs");
    assert!(o.status.success(), "ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
}

/// Two namespaces `k`: A 10.213.k.1/30, B 10.213.k.2/30; `None` (test skipped) without root.
fn hosts(k: u8) -> Option<Hosts> {
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("two_hosts: SKIPPED: needs root for network and mount namespaces (ip netns, unshare)");
        return None;
    }
    require_tool("ip");
    require_tool("unshare");
    let tag = format!("{}{k}", std::process::id() % 100_000);
    let h = Hosts { a: format!("swa{tag}"), b: format!("swb{tag}"), addr_b: format!("10.213.{k}.2") };
    let (va, vb) = (format!("va{tag}"), format!("vb{tag}"));
    ip(&["netns", "add", &h.a]);
    ip(&["netns", "add", &h.b]);
    ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
    ip(&["link", "set", &va, "netns", &h.a]);
    ip(&["link", "set", &vb, "netns", &h.b]);
    ip(&["-n", &h.a, "addr", "add", &format!("10.213.{k}.1/30"), "dev", &va]);
    ip(&["-n", &h.b, "addr", "add", &format!("10.213.{k}.2/30"), "dev", &vb]);
    for (ns, v) in [(&h.a, &va), (&h.b, &vb)] {
        ip(&["-n", ns, "link", "set", v, "up"]);
        ip(&["-n", ns, "link", "set", "lo", "up"]);
    }
    Some(h)
}

/// `swarm args…` on host `ns`, with its own `/dev/shm` and `/tmp/iceoryx2`.
fn on_host(ns: &str, args: &[&str], out: &Path) -> Child {
    let script = "mount -t tmpfs swarm-shm /dev/shm && mkdir -p /tmp/iceoryx2 && \
                  mount -t tmpfs swarm-ipc /tmp/iceoryx2 && exec \"$@\"";
    Command::new("ip")
        .args(["netns", "exec", ns, "unshare", "--mount", "--propagation", "private", "sh", "-c", script, "sh"])
        .arg(env!("CARGO_BIN_EXE_swarm"))
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Waits for a child, killing it (and failing) after `limit` (a hang guard, not a timing check).
fn wait_child(mut c: Child, limit: Duration, what: &str) -> Output {
    let t = Instant::now();
    while c.try_wait().unwrap().is_none() {
        if t.elapsed() > limit {
            let _ = c.kill();
            let o = c.wait_with_output().unwrap();
            panic!("{what} did not end within {limit:?}; stderr:\n{}", text(&o.stderr));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    c.wait_with_output().unwrap()
}

/// A split run across the hosts: `swarm agents` for robots 0-1 on B, `swarm run` on A.
struct Split {
    world: Child,
    agents: Child,
    run_a: std::path::PathBuf,
}

fn split(h: &Hosts, tag: &str, mode: &str, duration: &str) -> Split {
    let _ = bin_dir();
    let d = domain(tag);
    let ep = format!("tcp/{}:7447", h.addr_b);
    let (run_a, run_b) = (run_dir(&format!("{tag}-a")), run_dir(&format!("{tag}-b")));
    let common = ["--duration", duration, "--mode", mode, "--domain", &d];
    let mut args = vec!["agents", "paper-sim", "--robots", "0-1", "--count", "4", "--listen", &ep];
    args.extend(common);
    let agents = on_host(&h.b, &args, &run_b);
    let mut args = vec!["run", "paper-sim", "--robots", "4", "--remote-agents", "0-1", "--connect", &ep, "--json"];
    args.extend(common);
    if mode == "realtime" {
        // a realtime recorder on a loaded machine may lose a few samples: not this test's subject
        args.push("--allow-loss");
    }
    let world = on_host(&h.a, &args, &run_a);
    Split { world, agents, run_a }
}

fn finish(s: Split) -> (Output, Output, std::path::PathBuf) {
    let w = wait_child(s.world, Duration::from_secs(300), "the world host's run");
    let a = wait_child(s.agents, Duration::from_secs(60), "swarm agents");
    assert!(w.status.success(), "world host failed:\n{}", text(&w.stderr));
    assert!(a.status.success(), "agents host failed:\n{}", text(&a.stderr));
    (w, a, s.run_a)
}

#[test]
fn lockstep_across_two_hosts_equals_the_simulation() {
    let Some(h) = hosts(1) else { return };
    let (w, a, run_a) = finish(split(&h, "2h-lock", "lockstep", "3"));
    let summary: serde_json::Value = serde_json::from_slice(&w.stdout).unwrap();
    let sim = swarm(&["sim", "paper-sim", "--robots", "4", "--duration", "3", "--json"]);
    let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    assert_eq!(summary["trajectory_digest"], sim["trajectory_digest"], "lockstep across hosts differs from sim");
    assert!(text(&a.stdout).contains("the world host's run ended"), "{}", text(&a.stdout));
    let report = json(&run_a.join("bridge.json"));
    assert!(report["received"].as_array().unwrap().iter().all(|r| r[1].as_u64().unwrap() > 0), "{report}");
}

#[test]
fn realtime_across_two_hosts_delivers_the_remote_commands() {
    let Some(h) = hosts(2) else { return };
    let (_w, _a, run_a) = finish(split(&h, "2h-rt", "realtime", "3"));
    let report = json(&run_a.join("bridge.json"));
    for r in report["received"].as_array().unwrap() {
        assert!(r[1].as_u64().unwrap() > 0, "no command arrived on {}: {report}", r[0]);
    }
    assert!(report["hop_count"].as_u64().unwrap() > 0, "{report}");
    let world = child_stats(&run_a, "world");
    let from = &world["node"]["commands_from"];
    for i in 0..2 {
        assert!(from[i].as_u64().unwrap_or(0) > 0, "robot {i}'s remote commands never reached the world: {world}");
    }
}

/// The children of process `pid` (from /proc).
fn children(pid: u32) -> Vec<u32> {
    let p = format!("/proc/{pid}/task/{pid}/children");
    std::fs::read_to_string(p).unwrap_or_default().split_whitespace().filter_map(|s| s.parse().ok()).collect()
}

fn cmdline(pid: u32) -> String {
    std::fs::read(format!("/proc/{pid}/cmdline")).map(|b| text(&b).replace('\0', " ")).unwrap_or_default()
}

#[test]
fn killing_the_agents_bridge_puts_those_robots_on_the_fallback() {
    let Some(h) = hosts(3) else { return };
    let s = split(&h, "2h-kill", "realtime", "8");
    // the agents host is running once its agents got the start time
    let run_b_log = |p: u32| children(p).into_iter().find(|&c| cmdline(c).contains(" bridge "));
    let t = Instant::now();
    let run_json = s.run_a.join("run.json");
    loop {
        let running = std::fs::read_to_string(&run_json).is_ok_and(|t| t.contains("\"running\""));
        if running {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "the world host never started");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(1));
    let bridge = run_b_log(s.agents.id()).expect("the agents host's bridge process");
    // SAFETY: kill(2) on a process this test started (through swarm agents).
    unsafe { libc::kill(bridge as i32, libc::SIGKILL) };
    let (_w, a, run_a) = finish(s);
    assert!(text(&a.stderr).contains("the bridge was killed by signal 9"), "{}", text(&a.stderr));
    let events = std::fs::read_to_string(run_a.join("events.json")).unwrap();
    let ev: serde_json::Value = serde_json::from_str(&events).unwrap();
    for i in 0..2 {
        let fell_back = ev.as_array().unwrap().iter().any(|e| e["robot"] == i && e["event"] == "fallback");
        assert!(fell_back, "robot {i} was not put on the fallback: {events}");
    }
}
