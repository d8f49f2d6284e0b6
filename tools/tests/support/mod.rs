//! Helpers shared by the tests of `tools/tests/`: build the process binaries once, unique
//! domains and directories, launcher options, checks that nothing is left behind, scenario TOML
//! editing, the `swarm` binary, watching a run (its snapshot, its children, its events), and the
//! system tools, Python venvs and the example Python sensor some tests use.
//!
//! System packages (gcc, python3, python3-venv, …) are never installed from here: `scripts/test-deps`
//! installs them, and a test whose tool is missing fails saying so ([`require_tool`]).
#![allow(dead_code)]

pub mod controller;
pub mod netns;
pub mod ros2;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use swarm_hil::Hil;
use swarm_launch::{RunOptions, RunRecord};
use swarm_runtime::ipc::{self, RobotTopic};
use swarm_runtime::model::faults::{FaultEvent, Window};
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;

/// A stop flag that is never raised (for `launcher::run`).
pub static NO_STOP: AtomicBool = AtomicBool::new(false);

/// The repository's root directory.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// The `swarm` binary run with `args`, its output collected.
pub fn swarm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_swarm")).args(args).output().expect("swarm runs")
}

/// Launcher options of a test run in `mode`, in a domain and run directory of its own named
/// after `tag`: generous start-up (60 s ready, 30 s for outside publishers), 2 s stop grace,
/// recording on, no restarts. Tests change single fields with `RunOptions { …, ..opts(m, tag) }`.
pub fn opts(mode: Stepping, tag: &str) -> RunOptions {
    RunOptions {
        mode,
        domain: domain(tag),
        out: run_dir(tag),
        bin_dir: bin_dir(),
        ready_timeout: Duration::from_secs(60),
        stop_grace: Duration::from_secs(2),
        external_timeout: Duration::from_secs(30),
        record: true,
        restarts: 0,
        realtime: Default::default(),
        ros2: None,
    }
}

/// Launcher options of a run that a test stops itself: [`opts`] without recording, 1 s stop
/// grace.
pub fn quiet_opts(mode: Stepping, tag: &str) -> RunOptions {
    RunOptions { stop_grace: Duration::from_secs(1), record: false, ..opts(mode, tag) }
}

/// Polls `cond` every 20 ms; panics (naming `what`) after `limit` — a guard against a hang,
/// not a timing assertion.
pub fn wait_for<T>(what: &str, limit: Duration, mut cond: impl FnMut() -> Option<T>) -> T {
    let t = Instant::now();
    loop {
        if let Some(v) = cond() {
            return v;
        }
        assert!(t.elapsed() < limit, "gave up waiting for {what} after {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Simulated time the world reached so far, from its periodic snapshot.
pub fn simulated_so_far(dir: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("summary.partial.json")).ok()?;
    serde_json::from_str::<Summary>(&text).ok().map(|s| s.duration_s)
}

/// Waits (≤ 120 s) until the run of `child` in `out` steps (the world writes its partial
/// summary every 0.5 s once it does); panics if the run ends first.
pub fn wait_until_stepping(out: &Path, child: &mut Child) {
    let began = Instant::now();
    while !out.join("summary.partial.json").exists() {
        assert!(began.elapsed() < Duration::from_secs(120), "the run never started");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Pid of child `name` (`world`, `recorder`, `robot_agent-3`) as the run's `run.json` lists it.
pub fn child_pid(dir: &Path, name: &str) -> Option<u32> {
    let r = RunRecord::read(dir).ok()?;
    r.children.iter().find(|c| c.name == name).map(|c| c.pid)
}

/// Sends signal `sig` to process `pid`.
pub fn kill(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a pid we looked up.
    unsafe { libc::kill(pid as i32, sig) };
}

/// The run's `events.json`.
pub fn events(dir: &Path) -> Vec<FaultEvent> {
    serde_json::from_value(json(&dir.join("events.json"))).unwrap()
}

/// A lock-step HIL run of `sc` in `domain` whose robot `robot`'s `stream` the test publishes,
/// with the test profile's binaries, launched (every simulated process connected).
pub fn hil(sc: Scenario, stream: RobotTopic, robot: usize, domain: &str) -> Hil {
    Hil::builder(sc).replace(stream, robot).bin_dir(bin_dir()).domain(domain).launch().unwrap()
}

/// A TCP port nobody listens on now, below the ephemeral range (32768-60999 on Linux): a port
/// the kernel handed out and took back (`bind(0)`) can go to any other process's outgoing
/// connection (another test's Zenoh session) before our bridge listens on it.
pub fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let base = std::process::id().wrapping_mul(37);
    loop {
        let port = 20_000 + (base.wrapping_add(NEXT.fetch_add(1, Ordering::Relaxed)) % 12_000) as u16;
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return port;
        }
    }
}

/// A child's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// What [`split_lockstep_run`] leaves: both hosts' outputs, run directories and domains.
pub struct SplitRun {
    pub world: Output,
    pub agents: Output,
    pub run_w: PathBuf,
    pub run_a: PathBuf,
    pub dw: String,
    pub da: String,
}

impl SplitRun {
    /// The world host's summary (`--json`).
    pub fn summary(&self) -> serde_json::Value {
        serde_json::from_slice(&self.world.stdout).unwrap()
    }
}

/// A lock-step split run of 2 simulated seconds on loopback, each host in a domain of its own:
/// `swarm agents paper-sim --robots 0-1 --count 4 --listen EP AGENTS_EXTRA…` and `swarm run
/// WORLD… --remote-agents 0-1 --connect EP --json --no-record`; both must succeed.
pub fn split_lockstep_run(tag: &str, world: &[&str], agents_extra: &[&str]) -> SplitRun {
    let _ = bin_dir(); // before the agents host waits for its peer (building may take minutes)
    let (dw, da, key) = (domain(&format!("{tag}-w")), domain(&format!("{tag}-a")), domain(&format!("{tag}-k")));
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let (run_w, run_a) = (run_dir(&format!("{tag}-w")), run_dir(&format!("{tag}-a")));
    let common = ["--duration", "2", "--mode", "lockstep", "--zenoh-domain", &key];
    let spawn = |args: Vec<&str>, out: &Path| swarm_piped(&args, &common, out);
    let mut a = vec!["agents", "paper-sim", "--robots", "0-1", "--count", "4", "--domain", &da, "--listen", &ep];
    a.extend(agents_extra);
    let agents = spawn(a, &run_a);
    let mut w = vec!["run"];
    w.extend(world);
    w.extend(["--domain", &dw, "--remote-agents", "0-1", "--connect", &ep, "--json", "--no-record"]);
    let world = spawn(w, &run_w);
    let world = wait_child(world, Duration::from_secs(300), "the world host's run");
    let agents = wait_child(agents, Duration::from_secs(60), "swarm agents");
    assert!(world.status.success(), "world host failed:\n{}", stderr(&world));
    assert!(agents.status.success(), "agents host failed:\n{}", stderr(&agents));
    SplitRun { world, agents, run_w, run_a, dw, da }
}

/// `swarm ARGS…` started with its stdout and stderr piped.
fn spawn_swarm<S: AsRef<std::ffi::OsStr>>(args: impl IntoIterator<Item = S>) -> Child {
    Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// `swarm ARGS… COMMON… --out OUT` started with its stdout and stderr piped.
pub fn swarm_piped(args: &[&str], common: &[&str], out: &Path) -> Child {
    let tail = [std::ffi::OsStr::new("--out"), out.as_os_str()];
    spawn_swarm(args.iter().chain(common).map(std::ffi::OsStr::new).chain(tail))
}

/// `swarm bridge ARGS…` started with its stdout and stderr piped.
pub fn swarm_bridge(args: &[&str]) -> Child {
    spawn_swarm(std::iter::once("bridge").chain(args.iter().copied()))
}

/// SIGTERM to a bridge started by [`swarm_bridge`]; its output once it ended (at most 20 s).
pub fn stop_bridge(c: Child) -> Output {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    wait_child(c, Duration::from_secs(20), "a bridge")
}

/// Waits for a child, killing it (and failing) after `limit` (a hang guard, not a timing check).
pub fn wait_child(mut c: Child, limit: Duration, what: &str) -> Output {
    let t = Instant::now();
    while c.try_wait().unwrap().is_none() {
        if t.elapsed() > limit {
            let _ = c.kill();
            let o = c.wait_with_output().unwrap();
            panic!("{what} did not end within {limit:?}; stderr:\n{}", String::from_utf8_lossy(&o.stderr));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    c.wait_with_output().unwrap()
}

/// `sc` with every kind of injected fault: neighbour dropout, delay and noise, robot 1's odometry
/// frozen over 1.0–1.5 s, robot 2's agent stalled over 2.0–2.3 s.
pub fn with_injected_faults(mut sc: Scenario) -> Scenario {
    sc.faults.sensor_dropout = 0.2;
    sc.faults.sensor_delay_s = 0.04;
    sc.faults.neighbor_noise_p_m = 0.02;
    sc.faults.neighbor_noise_v_mps = 0.02;
    sc.faults.odometry_freeze = vec![Window { robot: 1, start_s: 1.0, duration_s: 0.5 }];
    sc.faults.agent_stall = vec![Window { robot: 2, start_s: 2.0, duration_s: 0.3 }];
    sc
}

/// Asserts that no file and no process of `domain` is left.
pub fn assert_clean(domain: &str) {
    let left = ipc::leftover_files(domain);
    assert!(left.is_empty(), "files of domain {domain} left behind: {left:?}");
    let procs = processes_mentioning(&format!("--domain {domain}"));
    assert!(procs.is_empty(), "processes left behind: {procs:?}");
}

/// `text` (scenario TOML) with the first line `key = …` replaced by `key = value`; panics if
/// there is no such line.
pub fn set_toml_line(text: String, key: &str, value: &str) -> String {
    let mut found = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if !found && l.trim_start().starts_with(&format!("{key} =")) {
                found = true;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(found, "no line `{key} =` in the scenario text");
    out.join("\n")
}

/// A JSON file, parsed (panics naming the file).
pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Statistics file `stats/<name>.json` of child `name` (`world`, `robot_agent-3`) of a run.
pub fn child_stats(run_dir: &Path, name: &str) -> serde_json::Value {
    json(&run_dir.join("stats").join(format!("{name}.json")))
}

/// A directory under the system's temporary directory for this test process and `tag`,
/// created if needed (kept while the process lives: several of its tests may share it; removed
/// when it exits, see [`remove_temp_dirs_at_exit`]).
pub fn temp_dir(tag: &str) -> PathBuf {
    remove_temp_dirs_at_exit();
    let d = temp_path(tag);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Once per test process: removes the temporary directories and files that test processes no
/// longer alive left behind (killed, or from before this clean-up existed), and has this
/// process's removed when it exits (`atexit`: after the test harness's last test, passed or
/// failed). Covers [`temp_dir`], [`fresh_dir`], [`run_dir`] and [`temp_file`].
pub fn remove_temp_dirs_at_exit() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        for (path, pid) in temp_entries() {
            // SAFETY: kill(2) with signal 0 only checks whether the process exists.
            if pid != std::process::id() && unsafe { libc::kill(pid as i32, 0) } != 0 {
                remove_entry(&path);
            }
        }
        extern "C" fn remove_own() {
            for (path, pid) in temp_entries() {
                if pid == std::process::id() {
                    remove_entry(&path);
                }
            }
        }
        // SAFETY: registers a plain function without arguments, run by exit(3).
        unsafe { libc::atexit(remove_own) };
    });
}

fn remove_entry(path: &Path) {
    let _ = if path.is_dir() { std::fs::remove_dir_all(path) } else { std::fs::remove_file(path) };
}

/// The test processes' temporary entries (`swarm-tmp-<pid>-<tag>`, `swarm-test-<pid>-<tag>`)
/// with their pids.
fn temp_entries() -> Vec<(PathBuf, u32)> {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else { return Vec::new() };
    entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let rest = name.strip_prefix("swarm-tmp-").or_else(|| name.strip_prefix("swarm-test-"))?;
            let pid = rest.split('-').next()?.parse().ok()?;
            Some((e.path(), pid))
        })
        .collect()
}

/// A file path under the system's temporary directory for this test process and `tag`
/// (removed when the process exits).
pub fn temp_file(tag: &str) -> PathBuf {
    remove_temp_dirs_at_exit();
    std::env::temp_dir().join(format!("swarm-test-{}-{tag}", std::process::id()))
}

/// Like [`temp_dir`], emptied first.
pub fn fresh_dir(tag: &str) -> PathBuf {
    let _ = std::fs::remove_dir_all(temp_path(tag));
    temp_dir(tag)
}

fn temp_path(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("swarm-tmp-{}-{tag}", std::process::id()))
}

/// `swarm` with the process binaries built first (a fresh clone's `cargo test` builds only the
/// test's own crate binaries; `swarm run` needs world, relative_sensor and robot_agent).
pub fn swarm_command() -> std::process::Command {
    bin_dir();
    std::process::Command::new(env!("CARGO_BIN_EXE_swarm"))
}

/// Directory of the process binaries of the profile these tests were built with; builds them
/// first (`cargo test` builds only the binaries of the package under test).
pub fn bin_dir() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test exe");
        // target/<profile>/deps/<test> → target/<profile>
        let dir = exe.parent().and_then(|d| d.parent()).expect("target dir").to_path_buf();
        let release = dir.file_name().is_some_and(|n| n == "release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = std::process::Command::new(cargo);
        cmd.args(["build", "--bins", "-p", "swarm-world", "-p", "swarm-relative-sensor", "-p", "swarm-robot-agent"]);
        if release {
            cmd.arg("--release");
        }
        let st = cmd.status().expect("cargo build runs");
        assert!(st.success(), "building the process binaries failed");
        for b in ["world", "relative_sensor", "robot_agent"] {
            assert!(dir.join(b).is_file(), "{} missing after the build", dir.join(b).display());
        }
        dir
    })
    .clone()
}

/// A domain name unique to this test process and `tag`.
pub fn domain(tag: &str) -> String {
    // short: domain names are limited (ipc::MAX_DOMAIN_LEN) by the Unix socket path length
    let h = tag.bytes().fold(0xcbf29ce484222325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3));
    format!("t{}-{:08x}", std::process::id(), h as u32)
}

/// A fresh run directory (removed when the test process exits).
pub fn run_dir(tag: &str) -> PathBuf {
    remove_temp_dirs_at_exit();
    let d = std::env::temp_dir().join(format!("swarm-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Processes (other than us) whose command line mentions `needle`.
pub fn processes_mentioning(needle: &str) -> Vec<String> {
    let me = std::process::id().to_string();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if !name.chars().all(|c| c.is_ascii_digit()) || name == me {
            continue;
        }
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) {
                out.push(format!("{name}: {cmd}"));
            }
        }
    }
    out
}

/// Panics unless program `name` is on the PATH, telling to run `scripts/test-deps`.
pub fn require_tool(name: &str) {
    let found = std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(name).is_file()));
    assert!(found, "`{name}` is not installed: run scripts/test-deps (it installs what the tests need)");
}

/// A Python venv `target/<name>` with `packages` pip-installed from PyPI, made on first use
/// (`python3 -m venv`). It is ready when the Python code `check` runs without error, or without a
/// check once it is marked `.installed`. Returns its interpreter.
fn python_venv(name: &str, packages: &[&str], check: Option<&str>) -> PathBuf {
    let target = bin_dir().parent().expect("target dir").to_path_buf();
    let venv = target.join(name);
    let py = venv.join("bin").join("python");
    let marker = venv.join(".installed");
    let ready = || match check {
        Some(code) => Command::new(&py).args(["-c", code]).output().is_ok_and(|o| o.status.success()),
        None => marker.is_file(),
    };
    if ready() {
        return py;
    }
    require_tool("python3");
    let st = Command::new("python3").arg("-m").arg("venv").arg(&venv).status().expect("python3 runs");
    assert!(
        st.success(),
        "python3 -m venv {} failed: run scripts/test-deps (it installs python3-venv)",
        venv.display()
    );
    let st = Command::new(&py)
        .args(["-m", "pip", "install", "--disable-pip-version-check", "-q"])
        .args(packages)
        .status()
        .expect("pip runs");
    assert!(st.success(), "pip install {packages:?} failed");
    std::fs::write(&marker, "").unwrap();
    assert!(ready(), "{packages:?} not usable from {} after pip install", py.display());
    py
}

/// A Python interpreter with the `iceoryx2` package at the runtime's exact version, in a venv
/// under `target/` made on first use (`pip install iceoryx2==0.10.0` from PyPI).
pub fn python_with_iceoryx2() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        let version = swarm_runtime::wire::contract::ICEORYX2_VERSION;
        let check = format!("import iceoryx2, importlib.metadata as m; assert m.version('iceoryx2') == '{version}'");
        python_venv(&format!("py-iceoryx2-{version}"), &[&format!("iceoryx2=={version}")], Some(&check))
    })
    .clone()
}

/// The example outside neighbour sensor (`examples/python/neighbor_sensor.py`, on the
/// `swarm-client` package of `python/`, imported from the source tree) for robot `robot` in
/// `domain`, waiting up to 120 s for the world, its stderr to `stderr`.
pub fn python_neighbor_sensor(
    domain: &str,
    robot: usize,
    stderr: impl Into<std::process::Stdio>,
) -> std::process::Child {
    Command::new(python_with_iceoryx2())
        .arg(repo().join("examples/python/neighbor_sensor.py"))
        // r_d from the run (swarm/run/info)
        .args(["--domain", domain, "--robot", &robot.to_string(), "--wait", "120"])
        .env("PYTHONPATH", repo().join("python"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stderr(stderr)
        .spawn()
        .expect("the Python sensor starts")
}

/// A Python interpreter with the `swarm-client` package of `python/` installed (`pip install
/// ./python`, again on every first use in a test process: the source may have changed) over
/// the runtime's exact `iceoryx2`, and `pytest` with `pytest-xdist`, in the venv
/// `target/py-swarm-client`.
pub fn python_with_swarm_client() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        let version = swarm_runtime::wire::contract::ICEORYX2_VERSION;
        let iceoryx2 = format!("iceoryx2=={version}");
        let check = format!(
            "import iceoryx2, pytest, xdist, setuptools, importlib.metadata as m; assert m.version('iceoryx2') == '{version}'"
        );
        let pkgs = [iceoryx2.as_str(), "pytest==9.2.0", "pytest-xdist==3.9.0", "setuptools==80.9.0"];
        let py = python_venv("py-swarm-client", &pkgs, Some(&check));
        // --no-build-isolation: the venv's setuptools builds it (no second download per run)
        let st = Command::new(&py)
            .args(["-m", "pip", "install", "--disable-pip-version-check", "-q", "--no-deps", "--no-build-isolation"])
            .args(["--force-reinstall"])
            .arg(repo().join("python"))
            .status()
            .expect("pip runs");
        assert!(st.success(), "pip install ./python failed");
        py
    })
    .clone()
}

/// A Python interpreter with the PyPI packages `mcap` and `mcap-ros1-support`, in the venv
/// `target/py-mcap` (made once).
pub fn python_with_mcap() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| python_venv("py-mcap", &["mcap==1.6.0", "mcap-ros1-support==0.9.0"], None)).clone()
}

/// A Python interpreter with the PyPI package `eclipse-zenoh` (1.x, the Zenoh the bridge is
/// built on), in the venv `target/py-zenoh` (made once).
pub fn python_with_zenoh() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| python_venv("py-zenoh-1.10.2", &["eclipse-zenoh==1.10.2"], Some("import zenoh"))).clone()
}

/// A Python interpreter with the PyPI package `websockets` (a Foxglove WebSocket test client),
/// in the venv `target/py-websockets` (made once).
pub fn python_with_websockets() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| python_venv("py-websockets", &["websockets==15.0.1"], Some("import websockets"))).clone()
}

/// A Python interpreter with the PyPI packages a ROS 2 peer test uses — `cyclonedds` (Eclipse
/// Cyclone DDS, the DDS under ROS 2's `rmw_cyclonedds_cpp`), `rosbags` (a rosbag2 reader) and
/// `mcap-ros2-support` — in the venv `target/py-ros2` (made once).
pub fn python_with_ros2_peer() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        python_venv(
            "py-ros2",
            &["cyclonedds==11.0.1", "rosbags==0.11.9", "mcap==1.6.0", "mcap-ros2-support==0.6.0"],
            Some("import cyclonedds.domain, rosbags.rosbag2, mcap_ros2.decoder"),
        )
    })
    .clone()
}
