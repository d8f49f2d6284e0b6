//! `swarm bench --ros2`: what the ROS 2 bridge (`swarm ros2`, docs/ROS2.md) costs, each figure
//! beside its floor in the same run, on this machine's loopback, with Eclipse Cyclone DDS (PyPI
//! `cyclonedds`, the DDS under ROS 2's `rmw_cyclonedds_cpp`) as the ROS 2 side:
//!
//! 1. the one-way hop of a command iceoryx2 → bridge → DDS → a Cyclone DDS subscriber, beside a
//!    bare Cyclone DDS publisher → subscriber hop (p50/p99; aim: bridged p50 ≤ 1.5× bare);
//! 2. lock-step `paper-sim` with robot 0's neighbours from a Cyclone DDS sensor node (the tests'
//!    `ros2_sensor.py`), × real time (aim ≥ 10), beside the same run without ROS 2 and `swarm sim`;
//! 3. realtime `paper-sim` with 10 robots with `--ros2` beside the same run without: the world's
//!    deadline misses and the swarm's loop CPU (aim: within 1.1×), and the bridge's own CPU.
//!
//! The Python peers are the tests' scripts (`tools/tests/ros2/`), compiled in and written to
//! `<out>/peers/`; the interpreter is `SWARM_ROS2_PYTHON`, else the tests' venv
//! `target/py-ros2` beside the binaries, else `python3` — it must import `cyclonedds`.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use serde::Serialize;
use swarm_launch::{Ros2Child, RunOptions};
use swarm_runtime::ipc;
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::model::Stepping;
use swarm_runtime::report::latency::Histogram;
use swarm_runtime::wire::msg::Command as Cmd;

use super::bench::{bench_run_options, hop_table, Hop};
use super::{floor, report};

const PEERS: [(&str, &str); 4] = [
    ("ros2_types.py", include_str!("../../tools/tests/ros2/ros2_types.py")),
    ("ros2_node.py", include_str!("../../tools/tests/ros2/ros2_node.py")),
    ("ros2_sensor.py", include_str!("../../tools/tests/ros2/ros2_sensor.py")),
    ("ros2_hop.py", include_str!("../../tools/tests/ros2/ros2_hop.py")),
];

/// The robots of the realtime comparison.
pub const REALTIME_ROBOTS: usize = 10;

/// What `swarm bench --ros2` is told.
#[derive(Debug, Clone)]
pub struct Ros2BenchOptions {
    pub out: PathBuf,
    /// Prefix of the iceoryx2 domains.
    pub domain: String,
    pub bin_dir: PathBuf,
    /// The ROS 2 (DDS) domain id of every measurement.
    pub ros_domain_id: u16,
    /// Samples per hop measurement (one per 2 ms).
    pub samples: usize,
    /// Simulated seconds of the lock-step runs (default: paper-sim's).
    pub lockstep_duration_s: Option<f64>,
    /// Seconds of each realtime run.
    pub realtime_duration_s: f64,
    /// Record the realtime runs.
    pub record: bool,
}

/// Lock-step `paper-sim` with robot 0's neighbours from a Cyclone DDS node, and its floors.
#[derive(Debug, Clone, Serialize)]
pub struct LockstepRos2 {
    pub simulated_s: f64,
    /// The world's loop wall time with the ROS 2 node (s) and × real time (aim ≥ 10).
    pub wall_s: f64,
    pub realtime_factor: f64,
    /// The run's trajectory digest equals `swarm sim`'s.
    pub digest_equal: bool,
    /// Floor: the same lock-step run without ROS 2 (world loop wall, × real time).
    pub without_ros2_wall_s: f64,
    pub without_ros2_realtime_factor: f64,
    /// Floor: `swarm sim` (in-process), × real time.
    pub sim_realtime_factor: f64,
}

/// One realtime run's figures.
#[derive(Debug, Clone, Serialize)]
pub struct RealtimeRos2Row {
    pub simulated_s: f64,
    pub world_deadline_misses: u64,
    /// Loop CPU of the swarm's processes (world, sensor, agents, recorder; not the bridge), s.
    pub loop_cpu_s: f64,
    /// The bridge's own CPU over the run (s; user + system of its process, every thread, from
    /// the start to its end: `loop_cpu_s` of its `stats/ros2.json`); none without it.
    pub bridge_cpu_s: Option<f64>,
    pub load_average: f64,
}

/// The figures of `swarm bench --ros2` (`bench.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Ros2Bench {
    pub ros_domain_id: u16,
    /// Floor: a bare Cyclone DDS publisher → subscriber hop.
    pub dds: Hop,
    /// iceoryx2 → bridge → DDS → Cyclone DDS subscriber.
    pub bridged: Hop,
    /// bridged p50 / dds p50 (aim ≤ 1.5).
    pub bridged_over_dds_p50: f64,
    pub lockstep: LockstepRos2,
    pub realtime_robots: usize,
    /// Floor: the realtime run without `--ros2`.
    pub realtime_without: RealtimeRos2Row,
    pub realtime_with: RealtimeRos2Row,
    /// with / without (aim ≤ 1.1 each; misses: (with + 1) / (without + 1)).
    pub world_misses_ratio: f64,
    pub loop_cpu_ratio: f64,
    pub load_average: f64,
}

/// The Python interpreter of the peers, checked to import `cyclonedds`.
pub fn python(bin_dir: &Path) -> anyhow::Result<PathBuf> {
    let venv = bin_dir.join("../py-ros2/bin/python");
    let py = match std::env::var_os("SWARM_ROS2_PYTHON") {
        Some(p) => PathBuf::from(p),
        None if venv.is_file() => venv,
        None => PathBuf::from("python3"),
    };
    let ok = Command::new(&py)
        .args(["-c", "import cyclonedds.domain"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        bail!(
            "swarm bench --ros2 needs a Python with the PyPI package cyclonedds (11.0.1) and {} has none: \
             set SWARM_ROS2_PYTHON to one (the tests make target/py-ros2: cargo test --release -p swarm-tools --test ros2)",
            py.display()
        );
    }
    Ok(py)
}

struct Peers {
    python: PathBuf,
    dir: PathBuf,
    ros_domain_id: u16,
}

impl Peers {
    fn spawn(&self, script: &str, args: &[String]) -> anyhow::Result<(Child, mpsc::Receiver<String>)> {
        let mut c = Command::new(&self.python)
            .arg(self.dir.join(script))
            .arg(self.ros_domain_id.to_string())
            .args(args)
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("cannot start {} {script}", self.python.display()))?;
        let lines = lines_of(c.stdout.take().expect("piped"));
        Ok((c, lines))
    }
}

/// The child's stdout lines, as they come (at most 1 MiB each).
fn lines_of(out: ChildStdout) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut r = BufReader::new(out);
        loop {
            let mut line = String::new();
            match (&mut r).take(1 << 20).read_line(&mut line) {
                Ok(0) | Err(_) => return,
                Ok(_) => {
                    if tx.send(line.trim_end().to_string()).is_err() {
                        return;
                    }
                }
            }
        }
    });
    rx
}

fn expect_line(rx: &mpsc::Receiver<String>, want: &str, limit: Duration, what: &str) -> anyhow::Result<()> {
    let until = Instant::now() + limit;
    loop {
        let left = until.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(l) if l == want => return Ok(()),
            Ok(_) => {}
            Err(_) => bail!("{what}: no `{want}` within {} s", limit.as_secs()),
        }
    }
}

/// The `STAMP ARRIVAL` lines a `ros2_hop.py sub` prints before `done`.
fn hop_lines(rx: &mpsc::Receiver<String>, limit: Duration) -> anyhow::Result<Vec<(u64, u64)>> {
    let until = Instant::now() + limit;
    let mut v = Vec::new();
    loop {
        let l = rx
            .recv_timeout(until.saturating_duration_since(Instant::now()))
            .map_err(|_| anyhow!("the Cyclone DDS subscriber did not finish within {} s", limit.as_secs()))?;
        if l == "done" {
            return Ok(v);
        }
        let mut it = l.split_whitespace().map(str::parse::<u64>);
        if let (Some(Ok(s)), Some(Ok(t)), None) = (it.next(), it.next(), it.next()) {
            v.push((s, t));
        }
    }
}

fn end(mut c: Child) {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let _ = c.wait();
}

const PEER_LIMIT: Duration = Duration::from_secs(120);

/// A bare Cyclone DDS hop: `ros2_hop.py pub` → `ros2_hop.py sub`.
fn dds_hop(p: &Peers, n: usize) -> anyhow::Result<Histogram> {
    let topic = "/swarm/bench/hop".to_string();
    let (sub, rx) = p.spawn("ros2_hop.py", &["sub".into(), topic.clone()])?;
    expect_line(&rx, "ready", PEER_LIMIT, "the Cyclone DDS subscriber")?;
    let (publ, prx) = p.spawn("ros2_hop.py", &["pub".into(), topic, "--count".into(), n.to_string()])?;
    let got = hop_lines(&rx, PEER_LIMIT + Duration::from_secs_f64(n as f64 * 0.01));
    let _ = expect_line(&prx, &format!("sent {n}"), Duration::from_secs(5), "the publisher");
    end(publ);
    end(sub);
    let mut h = Histogram::new();
    for (sent, arrived) in got? {
        h.record_ns(arrived.saturating_sub(sent));
    }
    Ok(h)
}

/// iceoryx2 → `swarm ros2` → DDS → `ros2_hop.py sub`: robot 0's command topic.
fn bridged_hop(o: &Ros2BenchOptions, p: &Peers, n: usize) -> anyhow::Result<Histogram> {
    let domain = format!("{}-r2h", o.domain);
    let (sub, rx) = p.spawn("ros2_hop.py", &["sub".into(), "/swarm/robot_0/cmd".into()])?;
    let log = std::fs::File::create(o.out.join("hop-bridge.log")).context("cannot create hop-bridge.log")?;
    let bridge = Command::new(o.bin_dir.join("swarm"))
        .args(["ros2", "--ros-domain-id", &o.ros_domain_id.to_string()])
        .args(["--scenario", "paper-sim", "--domain", &domain, "--standalone", "--run-dir"])
        .arg(o.out.join("hop")) // its stats/ros2.json there, not in the working directory
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .context("cannot start swarm ros2")?;
    let result = (|| -> anyhow::Result<Histogram> {
        expect_line(&rx, "ready", PEER_LIMIT, "the Cyclone DDS subscriber")?;
        let node = ipc::create_node(&ipc::domain_config(&domain)?, "bench-ros2")?;
        let publ = ipc::command_publisher(&node, 0)?;
        // until the subscriber hears one (the bridge up, DDS discovery done), then the samples
        let until = Instant::now() + PEER_LIMIT;
        let mut k = 0u64;
        let send = |k: u64| -> anyhow::Result<u64> {
            let mut c = Cmd::default();
            c.header.sample_time_ns = k * 1_000_000;
            let t = ipc::monotonic_ns();
            publ.publish(c)?;
            Ok(t)
        };
        let mut first = false;
        while !first {
            if Instant::now() > until {
                bail!(
                    "the bridged command never reached the Cyclone DDS subscriber (see {})",
                    o.out.join("hop-bridge.log").display()
                );
            }
            send(k)?;
            k += 1;
            first = matches!(rx.recv_timeout(Duration::from_millis(20)), Ok(l) if l == "first");
        }
        for _ in 0..50 {
            send(k)?; // warm-up
            k += 1;
            std::thread::sleep(Duration::from_millis(2));
        }
        let mut sent = HashMap::new();
        for _ in 0..n {
            sent.insert(k * 1_000_000, send(k)?);
            k += 1;
            std::thread::sleep(Duration::from_millis(2));
        }
        let mut h = Histogram::new();
        for (stamp, arrived) in hop_lines(&rx, PEER_LIMIT)? {
            if let Some(t) = sent.get(&stamp) {
                h.record_ns(arrived.saturating_sub(*t));
            }
        }
        Ok(h)
    })();
    end(bridge);
    end(sub);
    floor::clean(&domain);
    result
}

fn opts(o: &Ros2BenchOptions, mode: Stepping, tag: &str, ros2: Option<Ros2Child>, record: bool) -> RunOptions {
    RunOptions {
        // DDS discovery of the Python node is part of the wait for outside publishers
        external_timeout: Duration::from_secs(120),
        ros2,
        ..bench_run_options(&o.out, &o.domain, &o.bin_dir, mode, tag, record)
    }
}

fn ros2_child(o: &Ros2BenchOptions, externals: &[&str]) -> Option<Ros2Child> {
    Some(Ros2Child {
        rate_hz: 50.0,
        ros_domain_id: o.ros_domain_id,
        dds_interfaces: Vec::new(),
        externals: externals.iter().map(|s| s.to_string()).collect(),
    })
}

/// The world's loop wall time of a finished run (s), else the launcher's.
fn world_wall(run_dir: &Path, fallback: f64) -> f64 {
    report::load(run_dir)
        .ok()
        .and_then(|r| r.processes.iter().find(|p| p.name == "world").map(|w| w.wall_s))
        .unwrap_or(fallback)
}

fn lockstep(o: &Ros2BenchOptions, p: &Peers, stop: &AtomicBool) -> anyhow::Result<LockstepRos2> {
    let mut sc = Scenario::paper_sim();
    if let Some(d) = o.lockstep_duration_s {
        sc.duration_s = d;
    }
    sc.timing.lockstep_input_timeout_s = 60.0; // a loaded machine may delay Python by seconds
    let prep = sc.prepare()?;
    let t = Instant::now();
    let (reference, _) = swarm_sim::run(&prep, None, false)?;
    let sim_wall = t.elapsed().as_secs_f64();
    let plain = opts(o, Stepping::Lockstep, "ls", None, false);
    let t = Instant::now();
    let out = swarm_launch::run(&prep, &plain, stop)?;
    let without_wall = world_wall(&out.run_dir, t.elapsed().as_secs_f64());

    let mut ext = sc.clone();
    ext.set_source(swarm_runtime::ipc::RobotTopic::Neighbors, 0, Source::External);
    let prep = ext.prepare()?;
    let args = [sc.robots.to_string(), "0".into(), sc.controller.r_d.to_string()];
    let (node, rx) = p.spawn("ros2_sensor.py", &args)?;
    expect_line(&rx, "ready", PEER_LIMIT, "the Cyclone DDS sensor node")?;
    let with = opts(o, Stepping::Lockstep, "ls-ros2", ros2_child(o, &["neighbors:0"]), false);
    let t = Instant::now();
    let run = swarm_launch::run(&prep, &with, stop);
    let fallback = t.elapsed().as_secs_f64();
    end(node);
    let run = run?;
    let wall = world_wall(&run.run_dir, fallback);
    let simulated_s = run.summary.duration_s;
    let x = |w: f64| simulated_s / w.max(1e-9);
    Ok(LockstepRos2 {
        simulated_s,
        wall_s: wall,
        realtime_factor: x(wall),
        digest_equal: run.summary.trajectory_digest == reference.trajectory_digest,
        without_ros2_wall_s: without_wall,
        without_ros2_realtime_factor: x(without_wall),
        sim_realtime_factor: reference.duration_s / sim_wall.max(1e-9),
    })
}

fn realtime(o: &Ros2BenchOptions, with_ros2: bool, stop: &AtomicBool) -> anyhow::Result<RealtimeRos2Row> {
    let prep = super::bench::bench_scenario(REALTIME_ROBOTS, o.realtime_duration_s)?;
    let tag = if with_ros2 { "rt-ros2" } else { "rt" };
    let ro = opts(o, Stepping::Realtime, tag, if with_ros2 { ros2_child(o, &[]) } else { None }, o.record);
    let load_average = floor::load_average();
    let out = swarm_launch::run(&prep, &ro, stop)?;
    let run = report::load(&out.run_dir)?;
    let lat = run.latency.ok_or_else(|| anyhow!("{}: no latency.json", out.run_dir.display()))?;
    let swarm = run.processes.iter().filter(|p| p.name != swarm_launch::ROS2);
    let bridge_cpu_s = if with_ros2 { Some(bridge_cpu(&out.run_dir)?) } else { None };
    Ok(RealtimeRos2Row {
        simulated_s: out.summary.duration_s,
        world_deadline_misses: lat.deadline_misses.get("world").copied().unwrap_or(0),
        loop_cpu_s: swarm.map(|p| p.node.loop_cpu_s()).sum(),
        bridge_cpu_s,
        load_average,
    })
}

/// The bridge's CPU over a run (`loop_cpu_s` of the run's `stats/ros2.json`, which the bridge
/// writes at its end; its process is not among the swarm's statistics).
fn bridge_cpu(run_dir: &Path) -> anyhow::Result<f64> {
    let path = run_dir.join("stats").join(format!("{}.json", swarm_launch::ROS2));
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("no statistics of the ROS 2 bridge: cannot read {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    v["loop_cpu_s"]
        .as_f64()
        .filter(|c| c.is_finite() && *c >= 0.0)
        .ok_or_else(|| anyhow!("{} has no loop_cpu_s (a bridge older than this bench?)", path.display()))
}

/// Runs the three measurements and writes `<out>/bench.json`.
pub fn run(o: &Ros2BenchOptions, stop: &AtomicBool) -> anyhow::Result<Ros2Bench> {
    if o.samples == 0 || !(o.realtime_duration_s.is_finite() && o.realtime_duration_s > 0.0) {
        bail!("swarm bench --ros2: give at least one sample and a realtime duration above 0 s");
    }
    let python = python(&o.bin_dir)?;
    let dir = o.out.join("peers");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for (name, text) in PEERS {
        std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {}", dir.join(name).display()))?;
    }
    let p = Peers { python, dir, ros_domain_id: o.ros_domain_id };
    let load_average = floor::load_average();
    eprintln!("swarm bench --ros2: a bare Cyclone DDS hop, {} samples …", o.samples);
    let dds = Hop::of(&dds_hop(&p, o.samples)?);
    eprintln!("swarm bench --ros2: iceoryx2 → bridge → DDS → Cyclone DDS, {} samples …", o.samples);
    let bridged = Hop::of(&bridged_hop(o, &p, o.samples)?);
    eprintln!("swarm bench --ros2: lock-step, robot 0's neighbours from a Cyclone DDS node …");
    let lockstep = lockstep(o, &p, stop)?;
    eprintln!("swarm bench --ros2: realtime, {REALTIME_ROBOTS} robots, without and with --ros2 …");
    let realtime_without = realtime(o, false, stop)?;
    let realtime_with = realtime(o, true, stop)?;
    let r = Ros2Bench {
        ros_domain_id: o.ros_domain_id,
        bridged_over_dds_p50: bridged.p50_us / dds.p50_us.max(1e-9),
        dds,
        bridged,
        lockstep,
        realtime_robots: REALTIME_ROBOTS,
        world_misses_ratio: (realtime_with.world_deadline_misses + 1) as f64
            / (realtime_without.world_deadline_misses + 1) as f64,
        loop_cpu_ratio: realtime_with.loop_cpu_s / realtime_without.loop_cpu_s.max(1e-9),
        realtime_without,
        realtime_with,
        load_average,
    };
    let path = o.out.join("bench.json");
    std::fs::write(&path, serde_json::to_string_pretty(&r)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(r)
}

/// The table `swarm bench --ros2` prints.
pub fn table(r: &Ros2Bench) -> String {
    let mut s = hop_table(
        "one-way hop of a command (µs)",
        &[("floor: Cyclone DDS → Cyclone DDS", &r.dds), ("iceoryx2 → bridge → DDS → Cyclone DDS", &r.bridged)],
    );
    s += &format!("  bridged / bare DDS p50: {:.2}× (aim ≤ 1.5)\n", r.bridged_over_dds_p50);
    let l = &r.lockstep;
    s += &format!(
        "  lock-step, robot 0's neighbours from a Cyclone DDS node: {:.1} simulated s in {:.2} s = {:.1}× real time (aim ≥ 10), digest {} swarm sim\n",
        l.simulated_s,
        l.wall_s,
        l.realtime_factor,
        if l.digest_equal { "=" } else { "≠" }
    );
    s += &format!(
        "    floors: without ROS 2 {:.1}× ({:.2} s), swarm sim {:.0}×\n",
        l.without_ros2_realtime_factor, l.without_ros2_wall_s, l.sim_realtime_factor
    );
    let (a, b) = (&r.realtime_without, &r.realtime_with);
    let cpu = |c: Option<f64>| c.map_or("—".to_string(), |c| format!("{c:.3}"));
    let mut t = crate::table::new([
        format!("realtime, {} robots, {:.1} s", r.realtime_robots, a.simulated_s),
        "without".into(),
        "with --ros2".into(),
        "ratio (aim ≤ 1.1)".into(),
    ]);
    t.add_row([
        "world deadline misses".to_string(),
        a.world_deadline_misses.to_string(),
        b.world_deadline_misses.to_string(),
        format!("{:.2}", r.world_misses_ratio),
    ]);
    t.add_row([
        "loop CPU of the swarm (s)".to_string(),
        format!("{:.3}", a.loop_cpu_s),
        format!("{:.3}", b.loop_cpu_s),
        format!("{:.2}", r.loop_cpu_ratio),
    ]);
    t.add_row(["the bridge's own CPU (s)".to_string(), cpu(a.bridge_cpu_s), cpu(b.bridge_cpu_s), String::new()]);
    for l in crate::table::render(t, 1..).lines() {
        s += &format!("  {l}\n");
    }
    s += &format!("  load average at the start: {:.2}\n", r.load_average);
    s
}
