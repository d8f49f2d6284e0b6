//! Two "hosts" on one machine: two network namespaces joined by a veth pair (addresses only in
//! those namespaces), each process also in a private mount namespace with its own tmpfs on
//! `/dev/shm` (where the iceoryx2 root directories live too), so no shared memory can pass between the hosts. World,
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

/// Host B's CLOCK_MONOTONIC runs this far ahead of host A's (a time namespace), as two
/// machines' clocks differ by their boot times.
const B_AHEAD_S: u64 = 1000;

/// `swarm args…` on host `ns`, with its own `/dev/shm` (and iceoryx2 roots), its CLOCK_MONOTONIC
/// `ahead_s` ahead of this machine's.
fn on_host(ns: &str, ahead_s: u64, args: &[&str], out: &Path) -> Child {
    let script = "mount -t tmpfs swarm-shm /dev/shm && exec \"$@\"";
    let ahead = ahead_s.to_string();
    Command::new("ip")
        .args(["netns", "exec", ns, "unshare", "--mount", "--propagation", "private"])
        .args(["--time", "--monotonic", &ahead, "sh", "-c", script, "sh"])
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
    let agents = on_host(&h.b, B_AHEAD_S, &args, &run_b);
    // no recording: a realtime recorder on a loaded machine may lose samples (exit 4), beside
    // the point here
    let mut args =
        vec!["run", "paper-sim", "--robots", "4", "--remote-agents", "0-1", "--connect", &ep, "--json", "--no-record"];
    args.extend(common);
    let world = on_host(&h.a, 0, &args, &run_a);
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
    clocks_are_converted(&run_a);
}

/// Host B's command stamps are converted with the estimated offset: the estimate brackets the
/// true offset (NTP bound: the peer read its clock between our send and receive), every
/// converted command comes after the inputs it used (± the uncertainty), and the figures that
/// cross hosts are no longer off by the clocks' difference.
fn clocks_are_converted(run_a: &Path) {
    let lat = json(&run_a.join("latency.json"));
    let clocks = lat["clocks"].as_array().expect("latency.json clocks");
    assert_eq!(clocks.len(), 1, "{lat}");
    let c = &clocks[0];
    assert_eq!(c["robots"], serde_json::json!([0, 1]), "{c}");
    assert_eq!(c["figures"], serde_json::json!(["sensor_to_command", "command_to_actuation"]));
    let (offset, u) = (c["offset_ns"].as_i64().unwrap(), c["uncertainty_ns"].as_i64().unwrap());
    let truth = (B_AHEAD_S * 1_000_000_000) as i64;
    assert!((offset - truth).abs() <= u, "offset {offset} ± {u} ns does not bracket {truth}");
    assert_eq!(c["inconsistent"], 0, "{c}");
    let robots = lat["robots"].as_array().unwrap();
    let applied: u64 = (0..2).map(|i| robots[i]["sensor_to_command"]["count"].as_u64().unwrap()).sum();
    assert!(applied > 0 && c["commands"].as_u64().unwrap() == applied, "{c}");
    for (i, r) in robots.iter().enumerate() {
        let max = r["sensor_to_command"]["max_us"].as_f64().unwrap();
        assert!(max < B_AHEAD_S as f64 * 1e6 / 2.0, "robot {i}: sensor_to_command max {max} µs is unconverted");
    }
    let report = swarm(&["report", run_a.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&report.stdout);
    // the printed offset is the estimate (e.g. +999999.937 ms), within its uncertainty
    let shown = format!("(robots 0,1): offset {:+.3} ms ± {:.1} µs", offset as f64 * 1e-6, u as f64 * 1e-3);
    assert!(text.contains(&shown) && text.contains("s→c, c→a ±"), "{shown}:\n{text}");
}

/// The children of process `pid` (from /proc).
fn children(pid: u32) -> Vec<u32> {
    let p = format!("/proc/{pid}/task/{pid}/children");
    std::fs::read_to_string(p).unwrap_or_default().split_whitespace().filter_map(|s| s.parse().ok()).collect()
}

fn cmdline(pid: u32) -> String {
    std::fs::read(format!("/proc/{pid}/cmdline")).map(|b| text(&b).replace('\0', " ")).unwrap_or_default()
}

/// Starts a split run, kills the agents host's bridge mid-run, and waits for both hosts: the world host finishes (status 0), the agents host fails
/// naming its bridge. Returns the world host's run directory and its events.
fn kill_the_agents_bridge(h: &Hosts, tag: &str, mode: &str, duration: &str) -> (Output, String, serde_json::Value) {
    let mut s = split(h, tag, mode, duration);
    let agents_stderr = read_lines(s.agents.stderr.take().expect("piped stderr"));
    let t = Instant::now();
    let run_json = s.run_a.join("run.json");
    while !std::fs::read_to_string(&run_json).is_ok_and(|t| t.contains("\"running\"")) {
        assert!(t.elapsed() < Duration::from_secs(120), "the world host never started");
        std::thread::sleep(Duration::from_millis(50));
    }
    // the agents host learns the start from its bridge, after the world host: a bridge killed
    // before that fails the start instead (a different failure), so wait for its agents to start
    loop {
        match agents_stderr.lines.recv_timeout(Duration::from_millis(100)) {
            Ok(l) if l.starts_with("swarm agents: started") => break,
            Ok(_) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                assert!(t.elapsed() < Duration::from_secs(120), "the agents host never started its agents")
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                panic!("swarm agents ended before its agents started:\n{}", agents_stderr.all())
            }
        }
    }
    // Lock-step runs as fast as the machine allows and ends once every robot passed: the world
    // is frozen (SIGSTOP) while the bridge is killed, so the kill always comes mid-run however
    // fast the run is; it goes on (SIGCONT) once the bridge is gone. Realtime runs for its
    // duration of wall time: a second into it is mid-run.
    let world = (mode == "lockstep").then(|| {
        let w = children(s.world.id()).into_iter().find(|&c| cmdline(c).contains("/world "));
        let w = w.expect("the world host's world process");
        // SAFETY: kill(2) on a process this test started (through swarm run).
        unsafe { libc::kill(w as i32, libc::SIGSTOP) };
        w
    });
    if world.is_none() {
        std::thread::sleep(Duration::from_secs(1));
    }
    let bridge = children(s.agents.id()).into_iter().find(|&c| cmdline(c).contains(" bridge "));
    let bridge = bridge.expect("the agents host's bridge process");
    // SAFETY: kill(2) on a process this test started (through swarm agents).
    unsafe { libc::kill(bridge as i32, libc::SIGKILL) };
    if let Some(w) = world {
        // SAFETY: as above.
        unsafe { libc::kill(w as i32, libc::SIGCONT) };
    }
    let w = wait_child(s.world, Duration::from_secs(300), "the world host's run");
    let a = wait_child(s.agents, Duration::from_secs(120), "swarm agents");
    let a_err = agents_stderr.all();
    assert!(w.status.success(), "the world host's run must finish:\n{}", text(&w.stderr));
    assert_eq!(a.status.code(), Some(1), "the agents host must fail:\n{a_err}");
    assert!(
        a_err.contains("the bridge was killed by signal 9 during the run") && a_err.contains("fallback"),
        "{a_err}"
    );
    for (who, e) in [("world", text(&w.stderr)), ("agents", a_err.clone())] {
        assert!(!e.contains("could not remove every file") && !e.contains("panicked"), "{who}: {e}");
    }
    let we = text(&w.stderr);
    assert!(we.contains("the bridge exited with status 1 during the run"), "{we}");
    let log = std::fs::read_to_string(s.run_a.join("logs/bridge.log")).unwrap();
    assert!(log.contains("stopped answering"), "the world host's bridge must name the lost peer:\n{log}");
    let ev = json(&s.run_a.join("events.json"));
    (w, a_err, ev)
}

/// A child's output read line by line as it comes: each line on `lines`, all of it by `all`.
struct Lines {
    lines: std::sync::mpsc::Receiver<String>,
    reader: std::cell::RefCell<Option<std::thread::JoinHandle<String>>>,
}

impl Lines {
    /// Everything read, once the pipe closed (the child ended).
    fn all(&self) -> String {
        self.reader.borrow_mut().take().map(|r| r.join().unwrap()).unwrap_or_default()
    }
}

fn read_lines(pipe: impl std::io::Read + Send + 'static) -> Lines {
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufRead::lines(std::io::BufReader::new(pipe)).map_while(Result::ok) {
            all.push_str(&line);
            all.push('\n');
            let _ = tx.send(line);
        }
        all
    });
    Lines { lines: rx, reader: std::cell::RefCell::new(Some(reader)) }
}

fn has_event(ev: &serde_json::Value, robot: usize, kind: &str) -> bool {
    ev.as_array().unwrap().iter().any(|e| e["robot"] == robot && e["event"] == kind)
}

#[test]
fn killing_the_agents_bridge_puts_those_robots_on_the_fallback() {
    let Some(h) = hosts(3) else { return };
    let (_w, _a, ev) = kill_the_agents_bridge(&h, "2h-kill", "realtime", "12");
    for i in 0..2 {
        assert!(has_event(&ev, i, "fallback"), "robot {i} was not put on the fallback: {ev}");
        assert!(has_event(&ev, i, "agent_died"), "robot {i}'s agent was not reported gone: {ev}");
    }
    for i in 2..4 {
        assert!(!has_event(&ev, i, "agent_died"), "robot {i} is local: {ev}");
    }
}

/// In lockstep the world waits for every agent's command: with the agents host's bridge gone,
/// the world host's bridge notices its silent peer, ends, and the launcher tells the world
/// those agents died, so it stops waiting for them and the run finishes (no hang).
#[test]
fn killing_the_agents_bridge_in_lockstep_ends_the_wait_for_those_robots() {
    let Some(h) = hosts(4) else { return };
    let (w, _a, ev) = kill_the_agents_bridge(&h, "2h-killls", "lockstep", "60");
    for i in 0..2 {
        let died = ev.as_array().unwrap().iter().any(|e| {
            e["robot"] == i && e["event"] == "agent_died" && e["detail"].as_str().unwrap().contains("bridge is gone")
        });
        assert!(died, "robot {i}: {ev}");
    }
    let summary: serde_json::Value = serde_json::from_slice(&w.stdout).unwrap();
    assert_eq!(summary["mode"], "lockstep", "{summary}");
}
