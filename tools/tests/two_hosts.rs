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

use support::netns::{on_host, veth_hosts, Hosts};
use support::*;

/// Two namespaces `k`: A 10.213.k.1/30, B 10.213.k.2/30; `None` (test skipped) without root.
fn hosts(k: u8) -> Option<Hosts> {
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("two_hosts: SKIPPED: needs root for network and mount namespaces (ip netns, unshare)");
        return None;
    }
    require_tool("ip");
    require_tool("unshare");
    Some(veth_hosts("sw", 213, k))
}

/// Host B's CLOCK_MONOTONIC runs this far ahead of host A's (a time namespace), as two
/// machines' clocks differ by their boot times.
const B_AHEAD_S: i64 = 1000;

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A split run across the hosts: `swarm agents` for robots 0-1 on B, `swarm run` on A.
struct Split {
    world: Child,
    agents: Child,
    run_a: std::path::PathBuf,
}

/// How a split run is set up: mode, simulated duration, more arguments for both hosts (the
/// same on both: the scenario fingerprint must match), and who listens.
struct Spec<'a> {
    tag: &'a str,
    mode: &'a str,
    duration: &'a str,
    both: &'a [&'a str],
    /// The agents host is a Zenoh client connecting to the world host (which listens); by
    /// default the agents host listens and the world host connects (peers).
    agents_client: bool,
    /// Mutual TLS over QUIC with the certificates of `swarm certs DIR --host world --host agents` (else
    /// plain tcp with --insecure: the namespaces' addresses are not loopback).
    tls: Option<&'a Path>,
}

impl Spec<'_> {
    fn endpoint(&self, h: &Hosts) -> String {
        let proto = if self.tls.is_some() { "quic" } else { "tcp" };
        format!("{proto}/{}:7447", if self.agents_client { &h.addr_a } else { &h.addr_b })
    }

    /// The trust flags of host `me` (its peer is the other).
    fn trust(&self, me: &str, peer: &str) -> Vec<String> {
        let Some(dir) = self.tls else { return vec!["--insecure".into()] };
        let f = |n: &str| dir.join(n).display().to_string();
        ["--tls-cert", &f(&format!("{me}.pem")), "--tls-key", &f(&format!("{me}.key")), "--tls-ca", &f("ca.pem")]
            .into_iter()
            .map(String::from)
            .chain(["--peer-name".into(), peer.into()])
            .collect()
    }

    fn common(&self) -> Vec<String> {
        let d = domain(self.tag);
        let mut v: Vec<String> =
            ["--duration", self.duration, "--mode", self.mode, "--domain", &d].map(String::from).into();
        v.extend(self.both.iter().map(|s| s.to_string()));
        v
    }

    /// `swarm agents` on host B, its run directory `out`.
    fn agents(&self, h: &Hosts, out: &Path) -> Child {
        let _ = bin_dir();
        let ep = self.endpoint(h);
        let mut args = vec!["agents", "paper-sim", "--robots", "0-1", "--count", "4"];
        let zenoh = if self.agents_client {
            ["--zenoh-mode", "client", "--connect"]
        } else {
            ["--zenoh-mode", "peer", "--listen"]
        };
        args.extend(zenoh);
        args.push(&ep);
        let trust = self.trust("agents", "world");
        args.extend(trust.iter().map(String::as_str));
        let common = self.common();
        args.extend(common.iter().map(String::as_str));
        on_host(&h.b, B_AHEAD_S, &args, out)
    }

    /// `swarm run --remote-agents 0-1` on host A.
    fn world(&self, h: &Hosts, out: &Path) -> Child {
        let ep = self.endpoint(h);
        // no recording: a realtime recorder on a loaded machine may lose samples (exit 4), beside
        // the point here
        let mut args = vec!["run", "paper-sim", "--robots", "4", "--remote-agents", "0-1", "--json", "--no-record"];
        args.extend([if self.agents_client { "--listen" } else { "--connect" }, &ep]);
        let trust = self.trust("world", "agents");
        args.extend(trust.iter().map(String::as_str));
        let common = self.common();
        args.extend(common.iter().map(String::as_str));
        on_host(&h.a, 0, &args, out)
    }
}

fn split(h: &Hosts, tag: &str, mode: &str, duration: &str) -> Split {
    split_with(h, &Spec { tag, mode, duration, both: &[], agents_client: false, tls: None })
}

fn split_with(h: &Hosts, spec: &Spec) -> Split {
    let (run_a, run_b) = (run_dir(&format!("{}-a", spec.tag)), run_dir(&format!("{}-b", spec.tag)));
    let agents = spec.agents(h, &run_b);
    let world = spec.world(h, &run_a);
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
    wait_started(&s, &agents_stderr);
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

/// Waits until both hosts started: the world host's `run.json` says `running`, and the agents
/// host started its agents (it learns the start from its bridge, after the world host: a kill
/// before that fails the start instead, a different failure).
fn wait_started(s: &Split, agents_stderr: &Lines) {
    wait_world_started(s);
    agents_stderr.wait_for("swarm agents: started", "the agents host starting its agents");
}

/// Waits until the world host's `run.json` says `running` (its start went out, 50 ms ahead).
fn wait_world_started(s: &Split) {
    let run_json = s.run_a.join("run.json");
    wait_for("the world host's start", Duration::from_secs(120), || {
        std::fs::read_to_string(&run_json).is_ok_and(|t| t.contains("\"running\"")).then_some(())
    });
}

/// Both hosts started, the world frozen (SIGSTOP) from its start on, so whatever the test does
/// next comes mid-run however fast lock-step runs. Returns the world's pid (SIGCONT it).
fn started_and_frozen(s: &Split, agents_stderr: &Lines) -> u32 {
    wait_world_started(s);
    let world = world_process(s);
    signal(world, libc::SIGSTOP);
    agents_stderr.wait_for("swarm agents: started", "the agents host starting its agents");
    world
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

    /// Waits (at most 120 s) for a line that contains `needle`.
    fn wait_for(&self, needle: &str, what: &str) {
        let t = Instant::now();
        loop {
            match self.lines.recv_timeout(Duration::from_millis(100)) {
                Ok(l) if l.contains(needle) => return,
                Ok(_) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    assert!(t.elapsed() < Duration::from_secs(120), "waited 120 s for {what} (`{needle}`)")
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    panic!("the output ended before {what} (`{needle}`):\n{}", self.all())
                }
            }
        }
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

/// The pid of the child of `parent` whose command line contains every one of `needles`.
fn child_with(parent: u32, needles: &[&str]) -> u32 {
    let found = children(parent).into_iter().find(|&c| {
        let line = cmdline(c);
        needles.iter().all(|n| line.contains(n))
    });
    found.unwrap_or_else(|| panic!("no child of {parent} runs {needles:?}"))
}

/// The world process of the world host's run (a child of `swarm run`).
fn world_process(s: &Split) -> u32 {
    child_with(s.world.id(), &["/world "])
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a process this test started (itself or through a launcher).
    unsafe { libc::kill(pid as i32, sig) };
}

/// Gone: no such process any more, or a zombie nobody has reaped yet.
fn gone(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(st) => st.rsplit_once(')').is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')),
    }
}

/// A lock-step wait long enough to fail the test (its 300 s bound) if the world ever waits
/// for a remote robot whose agent is gone: the news must reach it, not the deadline.
const NO_DEADLINE: &[&str] = &["--set", "watchdog.lockstep_wait_s=3600"];

fn detail_of(ev: &serde_json::Value, robot: usize, kind: &str) -> Option<String> {
    ev.as_array().unwrap().iter().find(|e| e["robot"] == robot && e["event"] == kind).map(|e| e["detail"].to_string())
}

/// One remote agent dies (SIGKILL) mid-run: `swarm agents` tells the world host at once through
/// the bridges — `agent_died` (not `agent_unresponsive` after `lockstep_wait_s`, which is an
/// hour here), the robot on its fallback, lock-step going on — and `swarm agents` itself lives
/// on (no SIGPIPE writing to the dead agent's pipe, exit 141 before), prints its outcome and
/// ends with status 0 when the world host's run ends.
#[test]
fn a_dead_remote_agent_is_reported_at_once_and_swarm_agents_ends_cleanly() {
    let Some(h) = hosts(5) else { return };
    let spec = Spec {
        tag: "2h-agentdie",
        mode: "lockstep",
        duration: "40",
        both: NO_DEADLINE,
        agents_client: false,
        tls: None,
    };
    let mut s = split_with(&h, &spec);
    let agents_stderr = read_lines(s.agents.stderr.take().expect("piped stderr"));
    // the world frozen while the agent dies: the death always comes mid-run
    let world = started_and_frozen(&s, &agents_stderr);
    signal(child_with(s.agents.id(), &["robot_agent", "--robot 0 "]), libc::SIGKILL);
    signal(world, libc::SIGCONT);
    let w = wait_child(s.world, Duration::from_secs(300), "the world host's run");
    let a = wait_child(s.agents, Duration::from_secs(120), "swarm agents");
    let (a_out, a_err) = (text(&a.stdout), agents_stderr.all());
    assert!(w.status.success(), "the world host's run must finish:\n{}", text(&w.stderr));
    assert_eq!(a.status.code(), Some(0), "swarm agents must end normally ({:?}):\n{a_err}\n{a_out}", a.status);
    assert!(
        a_out.contains("the world host's run ended") && a_out.contains("robot_agent-0 was killed by signal 9"),
        "{a_out}"
    );
    assert!(a_err.contains("robot_agent-0 was killed by signal 9 during the run"), "{a_err}");
    for (who, e) in [("world", text(&w.stderr)), ("agents", a_err.clone())] {
        assert!(!e.contains("could not remove every file") && !e.contains("panicked"), "{who}: {e}");
    }
    let ev = json(&s.run_a.join("events.json"));
    let died =
        detail_of(&ev, 0, "agent_died").unwrap_or_else(|| panic!("robot 0's death never reached the world: {ev}"));
    assert!(died.contains("on the agents host"), "{died}");
    assert!(has_event(&ev, 0, "fallback"), "robot 0 was not put on the fallback: {ev}");
    assert!(!has_event(&ev, 0, "agent_unresponsive"), "the world waited for robot 0: {ev}");
    assert!(!has_event(&ev, 1, "agent_died"), "robot 1's agent lives: {ev}");
}

/// `swarm agents` killed with SIGKILL: every child of it dies too (the bridge included:
/// `PR_SET_PDEATHSIG`), the bridge tells the world host on its way out, which puts those robots
/// on the fallback at once; a `swarm agents` started again while the run goes on is refused
/// with a clear message (a split run cannot be rejoined), and the world host's run finishes.
#[test]
fn killing_swarm_agents_kills_its_children_and_a_restarted_one_is_refused() {
    let Some(h) = hosts(6) else { return };
    let spec = Spec {
        tag: "2h-agentskill",
        mode: "lockstep",
        duration: "40",
        both: NO_DEADLINE,
        agents_client: false,
        tls: None,
    };
    let mut s = split_with(&h, &spec);
    let agents_stderr = read_lines(s.agents.stderr.take().expect("piped stderr"));
    let world_stderr = read_lines(s.world.stderr.take().expect("piped stderr"));
    // the world frozen meanwhile: the run cannot end before the restart is tried
    let world = started_and_frozen(&s, &agents_stderr);
    let kids = children(s.agents.id());
    assert_eq!(kids.len(), 3, "two agents and the bridge: {kids:?}");
    signal(s.agents.id(), libc::SIGKILL);
    let killed = wait_child(s.agents, Duration::from_secs(60), "the killed swarm agents");
    assert_eq!(std::os::unix::process::ExitStatusExt::signal(&killed.status), Some(libc::SIGKILL));
    wait_for("every child of the killed swarm agents to die", Duration::from_secs(60), || {
        kids.iter().all(|&k| gone(k)).then_some(())
    });
    world_stderr.wait_for("the agents host left the run", "the world host being told");
    // the same `swarm agents` again, into a new directory
    let again = spec.agents(&h, &run_dir("2h-agentskill-b2"));
    let again = wait_child(again, Duration::from_secs(120), "the restarted swarm agents");
    let again_err = text(&again.stderr);
    assert_eq!(again.status.code(), Some(1), "the restarted swarm agents must be refused:\n{again_err}");
    assert!(again_err.contains("has already started") && again_err.contains("cannot rejoin"), "{again_err}");
    assert!(!again_err.contains("panicked"), "{again_err}");
    signal(world, libc::SIGCONT);
    let w = wait_child(s.world, Duration::from_secs(300), "the world host's run");
    let w_err = world_stderr.all();
    assert!(w.status.success(), "the world host's run must finish:\n{w_err}");
    let ev = json(&s.run_a.join("events.json"));
    for i in 0..2 {
        let died = detail_of(&ev, i, "agent_died").unwrap_or_else(|| panic!("robot {i}: {ev}"));
        assert!(died.contains("left the run"), "{died}");
        assert!(has_event(&ev, i, "fallback"), "robot {i} was not put on the fallback: {ev}");
        assert!(!has_event(&ev, i, "agent_unresponsive"), "the world waited for robot {i}: {ev}");
    }
}

/// A Zenoh client gives up at once when nothing listens yet; the agents host's bridge in client
/// mode retries until `--peer-timeout` instead, so `swarm agents` may start before the world
/// host listens. The run is then the simulation's, bit for bit.
#[test]
fn client_mode_agents_host_waits_for_the_world_host_to_listen() {
    let Some(h) = hosts(7) else { return };
    // (a generous peer timeout: the world host starts only once the agents host retries)
    let both = &["--peer-timeout", "120"];
    let spec = Spec { tag: "2h-client", mode: "lockstep", duration: "3", both, agents_client: true, tls: None };
    let (run_a, run_b) = (run_dir("2h-client-a"), run_dir("2h-client-b"));
    let agents = spec.agents(&h, &run_b);
    let log = run_b.join("logs/bridge.log");
    wait_for("the agents host's bridge retrying", Duration::from_secs(120), || {
        std::fs::read_to_string(&log).ok().filter(|t| t.contains("retrying until the peer timeout")).map(|_| ())
    });
    let world = spec.world(&h, &run_a);
    let (w, a, _) = finish(Split { world, agents, run_a });
    let summary: serde_json::Value = serde_json::from_slice(&w.stdout).unwrap();
    let sim = swarm(&["sim", "paper-sim", "--robots", "4", "--duration", "3", "--json"]);
    let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    assert_eq!(summary["trajectory_digest"], sim["trajectory_digest"], "lockstep across hosts differs from sim");
    assert!(text(&a.stdout).contains("the world host's run ended"), "{}", text(&a.stdout));
}

/// What a stranger does ([`stranger_client`], run in a namespace by [`stranger`]).
const STRANGER_ENV: &str = "SWARM_TEST_STRANGER";

/// A stranger on host `ns`: a stock Zenoh client (the bridge's own `zenoh` crate) that connects
/// to `endpoint` (with `tls`: (cert, key, ca) of a certificate the lab CA signed, else none)
/// and, once connected, forges what a robot's agent and the bridges send, until killed.
fn stranger(ns: &str, endpoint: &str, domain: &str, tls: Option<(&Path, &Path, &Path)>) -> Child {
    let tls = tls.map(|(c, k, a)| [c, k, a].map(|p| p.display().to_string()).to_vec()).unwrap_or_default();
    let job = serde_json::json!({ "endpoint": endpoint, "domain": domain, "tls": tls });
    Command::new("ip")
        .args(["netns", "exec", ns])
        .arg(std::env::current_exe().unwrap())
        .args(["stranger_client", "--exact", "--ignored", "--nocapture"])
        .env(STRANGER_ENV, job.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The stranger's body (run only by [`stranger`], through the environment).
#[test]
#[ignore = "run by the trust tests inside a namespace"]
fn stranger_client() {
    use swarm_bridge::zenoh::{self, Wait};
    let Ok(job) = std::env::var(STRANGER_ENV) else { return };
    let job: serde_json::Value = serde_json::from_str(&job).unwrap();
    let (ep, d) = (job["endpoint"].as_str().unwrap(), job["domain"].as_str().unwrap());
    let mut cfg = zenoh::Config::default();
    let set = |cfg: &mut zenoh::Config, k: &str, v: String| cfg.insert_json5(k, &v).unwrap();
    set(&mut cfg, "mode", "\"client\"".into());
    set(&mut cfg, "connect/endpoints", serde_json::json!([ep]).to_string());
    set(&mut cfg, "scouting/multicast/enabled", "false".into());
    if let Some(t) = job["tls"].as_array().filter(|t| t.len() == 3) {
        let tls = "transport/link/tls";
        set(&mut cfg, &format!("{tls}/root_ca_certificate"), t[2].to_string());
        set(&mut cfg, &format!("{tls}/connect_certificate"), t[0].to_string());
        set(&mut cfg, &format!("{tls}/connect_private_key"), t[1].to_string());
        set(&mut cfg, &format!("{tls}/verify_name_on_connect"), "false".into());
    }
    let session = loop {
        match zenoh::open(cfg.clone()).wait() {
            Ok(s) => break s,
            Err(e) => println!("STRANGER no session: {e}"),
        }
        std::thread::sleep(Duration::from_millis(300));
    };
    println!("STRANGER connected");
    let heard = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    // what the agents host imports (the stranger puts none of these itself)
    let subs: Vec<_> = [format!("swarm/{d}/robot/*/neighbors"), format!("swarm/{d}/world/**")]
        .into_iter()
        .map(|k| {
            let h = heard.clone();
            session
                .declare_subscriber(k)
                .callback(move |_| {
                    h.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                })
                .wait()
                .unwrap()
        })
        .collect();
    let cmd_len = std::mem::size_of::<swarm_runtime::wire::msg::Command>();
    let odo_len = std::mem::size_of::<swarm_runtime::wire::msg::Odometry>();
    for k in 1u64..=1_000_000 {
        // forged commands (a huge a_c where the first field after the header would be) and
        // odometry, with a valid attachment whose send stamp always advances
        let mut att = vec![1u8];
        att.extend((u64::MAX / 2 + k).to_le_bytes());
        for i in 0..2 {
            let mut c = vec![0u8; cmd_len];
            c[cmd_len / 2..cmd_len / 2 + 8].copy_from_slice(&900f64.to_le_bytes());
            let _ = session.put(format!("swarm/{d}/robot/{i}/command"), c).attachment(att.clone()).wait();
            let _ =
                session.put(format!("swarm/{d}/robot/{i}/odometry"), vec![7u8; odo_len]).attachment(att.clone()).wait();
            let _ = session.put(format!("swarm/{d}/robot/{i}/command"), vec![1u8]).attachment(att.clone()).wait();
        }
        for ev in [r#"{"Stop":{"from":"x"}}"#, r#"{"Start":{"t0_ns":1,"from":"x"}}"#, "garbage"] {
            let _ = session.put(format!("swarm/{d}/@run"), ev).wait();
        }
        let replies = session.get(format!("swarm/{d}/@bridge/*")).timeout(Duration::from_millis(50)).wait().unwrap();
        let answers = std::iter::from_fn(|| replies.recv().ok()).filter(|r| r.result().is_ok()).count();
        if k % 20 == 0 || answers > 0 {
            println!("STRANGER heard {} answers {answers}", heard.load(std::sync::atomic::Ordering::Relaxed));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(subs);
}

/// The stranger's output once killed.
fn stranger_output(mut c: Child) -> String {
    let _ = c.kill();
    let o = c.wait_with_output().unwrap();
    format!("{}{}", text(&o.stdout), text(&o.stderr))
}

/// With mutual TLS (over QUIC, the documented transport: zenoh's `tls/` link can stall a
/// lock-step run under load, docs/SECURITY.md) and each bridge pinned to its peer's certificate
/// name, a lock-step split run is the simulation bit for bit while three strangers try their
/// worst: one without a certificate (never connects), one over plain tcp (never connects), one with a certificate
/// the lab CA signed for another name (whether it connects or not, it hears nothing, gets no
/// hello, and its forged commands, odometry, hellos, Start and Stop change nothing).
#[test]
fn mtls_split_run_equals_the_simulation_whatever_strangers_send() {
    let Some(h) = hosts(8) else { return };
    let certs = fresh_dir("2h-mtls-certs");
    let c = swarm(&["certs", certs.to_str().unwrap(), "--host", "world", "--host", "agents", "--host", "stranger"]);
    assert!(c.status.success(), "{}", text(&c.stderr));
    let f = |n: &str| certs.join(n);
    let mode = std::fs::metadata(f("agents.key")).unwrap().permissions();
    assert_eq!(std::os::unix::fs::PermissionsExt::mode(&mode) & 0o777, 0o600);
    let spec =
        Spec { tag: "2h-mtls", mode: "lockstep", duration: "30", both: &[], agents_client: false, tls: Some(&certs) };
    let d = domain(spec.tag);
    let ep = spec.endpoint(&h);
    let strangers = [
        stranger(&h.a, &ep, &d, None),
        stranger(&h.a, &ep, &d, Some((&f("stranger.pem"), &f("stranger.key"), &f("ca.pem")))),
        stranger(&h.a, &ep.replace("quic/", "tcp/"), &d, None),
    ];
    let s = split_with(&h, &spec);
    let (w, a, run_a) = finish(s);
    let outs: Vec<String> = strangers.into_iter().map(stranger_output).collect();
    assert!(!outs[0].contains("STRANGER connected"), "a stranger without a certificate connected:\n{}", outs[0]);
    assert!(!outs[2].contains("STRANGER connected"), "a plain tcp stranger connected:\n{}", outs[2]);
    for line in outs[1].lines().filter(|l| l.starts_with("STRANGER heard")) {
        assert_eq!(line, "STRANGER heard 0 answers 0", "the stranger read the run:\n{}", outs[1]);
    }
    let summary: serde_json::Value = serde_json::from_slice(&w.stdout).unwrap();
    let sim = swarm(&["sim", "paper-sim", "--robots", "4", "--duration", "30", "--json"]);
    let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let why = || {
        let ev = std::fs::read_to_string(run_a.join("events.json")).unwrap_or_default();
        let br = std::fs::read_to_string(run_a.join("bridge.json")).unwrap_or_default();
        let run_b = run_a.to_string_lossy().replace("2h-mtls-a", "2h-mtls-b");
        let br_b = std::fs::read_to_string(Path::new(&run_b).join("bridge.json")).unwrap_or_default();
        let world = std::fs::read_to_string(run_a.join("stats/world.json")).unwrap_or_default();
        let br = format!("{br}\nagents host bridge: {br_b}\nworld.json: {world}");
        format!("events: {ev}\nbridge: {br}\nworld stderr: {}\nagents stderr: {}", text(&w.stderr), text(&a.stderr))
    };
    assert_eq!(summary["trajectory_digest"], sim["trajectory_digest"], "a stranger changed the run:\n{}", why());
    assert!(text(&a.stdout).contains("the world host's run ended"), "{}", text(&a.stdout));
    assert!(run_a.join("bridge.json").exists(), "no bridge.json:\n{}", why());
    let report = json(&run_a.join("bridge.json"));
    assert!(report["peer"].is_string(), "the world host's bridge pinned no peer: {report}");
}

/// Without a certificate, key and CA a tls endpoint is refused; plain tcp off the host is
/// refused without --insecure; each refusal names the fix (before any process starts).
#[test]
fn untrusted_endpoints_are_refused_with_the_fix() {
    let o = swarm(&["agents", "paper-sim", "--robots", "0", "--count", "2", "--listen", "tls/10.0.0.1:7447"]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("--tls-cert FILE --tls-key FILE --tls-ca FILE"), "{}", text(&o.stderr));
    let o = swarm(&["run", "paper-sim", "--remote-agents", "0", "--connect", "tcp/10.0.0.1:7447"]);
    assert!(!o.status.success());
    let e = text(&o.stderr);
    assert!(e.contains("use quic/10.0.0.1:7447") && e.contains("--insecure"), "{e}");
    let o = swarm(&["run", "paper-sim", "--tls-ca", "x.pem"]);
    assert!(!o.status.success() && text(&o.stderr).contains("give --remote-agents ROBOTS too"), "{}", text(&o.stderr));
}
