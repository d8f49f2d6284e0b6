//! Realtime across two hosts on one clock (issue 22, deliverable 5; docs/MODEL.md §5.1): two
//! network namespaces joined by a veth pair, each process in its own mount namespace with its
//! own `/dev/shm`, the agents host also in a time namespace whose CLOCK_MONOTONIC is 1000 s
//! ahead of, or behind, the world host's. World, sensor and two robots' agents on host A, robots
//! 0-1's agents on host B (`swarm agents`), joined by the Zenoh bridges. The world host's bridge
//! converts the remote commands' publish stamps onto the world host's clock, so per command
//! `end_to_end ≥ sensor_to_command + command_to_actuation` and the converted stamps lie where
//! causality puts them, within the offset estimate's error. Needs root (`ip netns`, `unshare
//! --time`); skipped with a message otherwise. The namespaces are removed whatever happens.

mod support;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use support::netns::{on_host, veth_hosts, Hosts};
use support::*;
use swarm_runtime::report::latency::APPLIED_HEADER;

/// Can this machine give a child a CLOCK_MONOTONIC `offset_s` away from its own?
fn time_namespaces(offset_s: i64) -> Result<(), String> {
    let o = Command::new("unshare")
        .args(["--time", "--monotonic", &offset_s.to_string(), "true"])
        .output()
        .map_err(|e| format!("unshare does not run: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!("unshare --time --monotonic {offset_s}: {}", String::from_utf8_lossy(&o.stderr).trim()))
    }
}

/// Two namespaces `k`: A 10.214.k.1/30, B 10.214.k.2/30; `None` (test skipped) without root
/// or time namespaces.
fn hosts(k: u8, offset_s: i64) -> Option<Hosts> {
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("two_hosts_clock: SKIPPED: needs root for network, mount and time namespaces");
        return None;
    }
    require_tool("ip");
    require_tool("unshare");
    if let Err(why) = time_namespaces(offset_s) {
        eprintln!("two_hosts_clock: SKIPPED: no time namespace with a {offset_s} s offset here ({why})");
        return None;
    }
    Some(veth_hosts("swc", 214, k))
}

/// A realtime split run of `duration` s, the agents host's clock `offset_s` from the world
/// host's; both must finish. Returns the world host's run directory.
fn realtime_split(h: &Hosts, tag: &str, offset_s: i64, duration: &str) -> std::path::PathBuf {
    let _ = bin_dir();
    let (run_a, run_b) = (run_dir(&format!("{tag}-a")), run_dir(&format!("{tag}-b")));
    let d = domain(tag);
    let ep = format!("tcp/{}:7447", h.addr_b);
    let common = ["--duration", duration, "--mode", "realtime", "--domain", &d];
    let mut agents = vec!["agents", "paper-sim", "--robots", "0-1", "--count", "4", "--zenoh-mode", "peer"];
    // (the test network is two namespaces of this machine: plain tcp, said so)
    agents.extend(["--listen", &ep, "--insecure"]);
    agents.extend(common);
    let agents = on_host(&h.b, offset_s, &agents, &run_b);
    let mut world = vec!["run", "paper-sim", "--robots", "4", "--remote-agents", "0-1", "--json", "--no-record"];
    world.extend(["--connect", &ep, "--insecure"]);
    world.extend(common);
    let world = on_host(&h.a, 0, &world, &run_a);
    let w = wait_child(world, Duration::from_secs(300), "the world host's run");
    let a = wait_child(agents, Duration::from_secs(60), "swarm agents");
    assert!(w.status.success(), "world host failed:\n{}", String::from_utf8_lossy(&w.stderr));
    assert!(a.status.success(), "agents host failed:\n{}", String::from_utf8_lossy(&a.stderr));
    run_a
}

/// One row of `applied_commands.csv`, by column name.
struct Row(Vec<u64>);

fn rows(run: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(run.join("applied_commands.csv")).expect("applied_commands.csv");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(APPLIED_HEADER));
    lines.map(|l| Row(l.split(',').map(|x| x.parse().expect("a number")).collect())).collect()
}

impl Row {
    fn get(&self, name: &str) -> u64 {
        let k = APPLIED_HEADER.split(',').position(|c| c == name).expect("a column");
        self.0[k]
    }
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v.get(v.len() / 2).copied().unwrap_or(0)
}

/// The checks of a split run whose agents host's clock is `offset_s` from the world host's.
fn one_clock(k: u8, offset_s: i64) {
    let Some(h) = hosts(k, offset_s) else { return };
    let tag = format!("2hc{k}");
    let run = realtime_split(&h, &tag, offset_s, "3");
    // the bridge's estimate brackets the true offset (the NTP bound)
    let lat = json(&run.join("latency.json"));
    let c = &lat["clocks"].as_array().expect("latency.json clocks")[0];
    let (offset, u) = (c["offset_ns"].as_i64().unwrap(), c["uncertainty_ns"].as_i64().unwrap());
    let truth = offset_s * 1_000_000_000;
    assert!((offset - truth).abs() <= u, "offset {offset} ± {u} ns does not bracket {truth}");
    let rows = rows(&run);
    let remote: Vec<&Row> = rows.iter().filter(|r| r.get("robot") < 2).collect();
    let local = rows.len() - remote.len();
    // 150 control ticks of 20 ms, two robots each side
    assert!(remote.len() >= 200 && local >= 200, "{} remote and {local} local commands applied", remote.len());
    assert_eq!(c["commands"].as_u64(), Some(remote.len() as u64), "{c}");
    // per command, every robot: the figures add up
    for r in &rows {
        let (s2c, c2a, e2e) = (r.get("sensor_to_command_ns"), r.get("command_to_actuation_ns"), r.get("end_to_end_ns"));
        assert!(e2e >= s2c + c2a, "robot {}: end_to_end {e2e} < {s2c} + {c2a} ns", r.get("robot"));
        assert!(
            r.get("applied_ns") >= r.get("command_publish_ns"),
            "robot {} acted before its publish",
            r.get("robot")
        );
    }
    // the remote commands' stamps are on the world host's clock: where causality puts them, to
    // within a few milliseconds (unconverted they would be 1000 s off)
    const SANE_NS: u64 = 20_000_000;
    let mut early_late = 0;
    for r in &remote {
        let stamp = r.get("command_stamp_ns");
        let newest = r.get("odom_publish_ns").max(r.get("nbr_publish_ns"));
        let applied = r.get("applied_ns");
        assert!(
            stamp + SANE_NS >= newest && stamp <= applied + SANE_NS,
            "robot {}: converted stamp {stamp} ns far from its input {newest} and actuation {applied}",
            r.get("robot")
        );
        early_late += (stamp < newest || stamp > applied) as u64;
        // converted, not the 1000 s offset (a bound on the conversion, not on scheduling: a
        // loaded CI machine delayed one command 25.7 ms, more than a control period)
        assert!(r.get("sensor_to_command_ns") < 1_000_000_000, "{}", r.get("sensor_to_command_ns"));
    }
    assert_eq!(c["bounded"].as_u64(), Some(early_late), "{c}");
    // not a stamp bounded into causality as a rule, but a measured one: a controller's output
    // comes after its input by at least its compute time, and acts within the step it came in
    let s2c = median(remote.iter().map(|r| r.get("sensor_to_command_ns")).collect());
    let compute = median(remote.iter().map(|r| r.get("compute_ns")).collect());
    let c2a = median(remote.iter().map(|r| r.get("command_to_actuation_ns")).collect());
    eprintln!(
        "two_hosts_clock: offset {offset_s} s estimated {offset} ± {u} ns; {} remote commands, {early_late} bounded; \
         remote medians: sensor_to_command {s2c} ns, compute {compute} ns, command_to_actuation {c2a} ns",
        remote.len()
    );
    assert!(early_late * 10 <= remote.len() as u64, "{early_late} of {} stamps outside causality", remote.len());
    assert!(s2c >= compute, "sensor_to_command median {s2c} ns below the compute median {compute} ns");
    assert!(c2a < 1_000_000, "command_to_actuation median {c2a} ns: a step late");
    // events.json: simulated time, wall time beside it
    for e in json(&run.join("events.json")).as_array().unwrap() {
        assert!(e["t_s"].is_number(), "{e}");
    }
}

#[test]
fn agents_host_clock_behind_by_1000_s() {
    one_clock(1, -1000);
}

#[test]
fn agents_host_clock_ahead_by_1000_s() {
    one_clock(2, 1000);
}
