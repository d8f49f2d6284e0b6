//! Watching and judging a run: the terminal status line under a pseudo-terminal (and nothing of
//! it in a pipe), `--expect` holding and failing, a Foxglove WebSocket client decoding the live
//! scene, and the Foxglove channels of record.mcap.

mod support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

use foxglove::schemas::SceneUpdate;
use foxglove::Decode;

fn swarm_exe() -> &'static str {
    env!("CARGO_BIN_EXE_swarm")
}

/// `swarm run` arguments of a short test run of `robots` robots in its own domain and directory.
fn run_args(tag: &str, robots: usize, duration: f64, extra: &[&str]) -> (Vec<String>, std::path::PathBuf) {
    support::bin_dir();
    let out = support::run_dir(tag);
    let mut a: Vec<String> = ["run", "paper-sim", "--robots", &robots.to_string(), "--duration", &duration.to_string()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    a.extend(["--domain".into(), support::domain(tag), "--out".into(), out.display().to_string()]);
    a.extend(extra.iter().map(|s| s.to_string()));
    (a, out)
}

#[test]
fn the_status_line_refreshes_on_a_terminal_and_is_absent_in_a_pipe() {
    support::require_tool("script");
    let (args, _) = run_args("status-pty", 3, 3.0, &["--no-record"]);
    let cmd = std::iter::once(swarm_exe().to_string()).chain(args).collect::<Vec<_>>().join(" ");
    // script(1) runs the command under a pseudo-terminal; -e: its exit status
    let o = Command::new("script").args(["-qfec", &cmd, "/dev/null"]).output().expect("script runs");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    // indicatif redraws the line: carriage return, clear the line, the text
    let redraws = text.matches("\r\x1b[2K").count();
    assert!(redraws >= 3, "no refreshing line ({redraws} redraws):\n{text}");
    for want in ["passed ", "median progress ", "/3 ", "collisions ", "min d_t,all ", "world misses "] {
        assert!(text.contains(want), "`{want}` missing:\n{text}");
    }
    assert!(text.contains("t 3.0/3 s"), "the last line shows the end of the run:\n{text}");

    let (args, _) = run_args("status-pipe", 2, 1.0, &["--no-record"]);
    let o = Command::new(swarm_exe()).args(&args).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(!text.contains("\x1b[") && !text.contains("world misses"), "status line in a pipe:\n{text}");
    assert!(text.contains("passed the finishing line"), "the verdict is printed:\n{text}");
}

#[test]
fn expect_holds_fails_and_names_what_is_wrong() {
    let ok = "robots==2,collisions>=0,duration_s<=1.5,faults.agent_deaths==0";
    let (args, _) = run_args("expect-ok", 2, 1.0, &["--mode", "lockstep", "--no-record", "--expect", ok]);
    let o = Command::new(swarm_exe()).args(&args).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("ok   robots == 2") && text.contains("ok   faults.agent_deaths == 0"), "{text}");

    let (args, _) = run_args("expect-fail", 2, 1.0, &["--mode", "lockstep", "--no-record", "--expect", "robots==3"]);
    let o = Command::new(swarm_exe()).args(&args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a failed expectation exits non-zero");
    assert!(err.contains("1 expectation(s) failed: FAIL robots == 3 (is 2)"), "{err}");

    let (args, _) = run_args("expect-field", 2, 1.0, &["--mode", "lockstep", "--no-record", "--expect", "robot==2"]);
    let o = Command::new(swarm_exe()).args(&args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("no field `robot`") && err.contains("collisions"), "{err}");

    let o = support::swarm(&["run", "--expect", "passed=6"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("is not FIELD OP NUMBER"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Reads `stderr` on a thread; sends the Foxglove URL once printed.
fn foxglove_url(stderr: std::process::ChildStderr) -> (String, std::thread::JoinHandle<String>) {
    let (tx, rx) = std::sync::mpsc::channel();
    let h = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(at) = line.find("ws://") {
                let url: String = line[at..].chars().take_while(|c| !c.is_whitespace()).collect();
                let _ = tx.send(url);
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let url = rx.recv_timeout(std::time::Duration::from_secs(120)).expect("swarm prints the Foxglove address");
    (url, h)
}

#[test]
fn a_foxglove_client_decodes_the_live_scene_and_the_recording_has_it() {
    let py = support::python_with_websockets();
    let (args, out) = run_args("foxglove", 3, 6.0, &["--foxglove", "127.0.0.1:0"]);
    let mut child = Command::new(swarm_exe()).args(&args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let (url, err) = foxglove_url(child.stderr.take().unwrap());
    let client = support::repo().join("tools/tests/support/foxglove_client.py");
    let o = Command::new(&py).arg(client).arg(&url).arg("40").output().unwrap();
    let st = child.wait().unwrap();
    let err = err.join().unwrap();
    assert!(o.status.success(), "client: {}", String::from_utf8_lossy(&o.stderr));
    assert!(st.success(), "{err}");
    let scenes: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(scenes.len(), 40);
    // the tube (walls, centre line) comes on its own topic twice a second
    assert_eq!(scenes[39]["tube_lines"].as_u64(), Some(3), "{:?}", scenes[39]);
    for s in &scenes {
        assert_eq!(s["robots"].as_u64(), Some(3), "{s}");
        // log times are anchored at the run's wall-clock start: after 2020, not near 1970
        assert!(s["log_time_ns"].as_u64().unwrap() > 1_600_000_000_000_000_000, "{s}");
    }
    let (a, b) = (&scenes[0]["positions"], &scenes[39]["positions"]);
    assert_ne!(a, b, "the robots move between the first and the last scene");
    recorded_scene_has_robots(&out.join("record.mcap"), 3);
}

/// record.mcap carries the raw contract channels and the Foxglove scene, log times as dates.
fn recorded_scene_has_robots(path: &Path, robots: usize) {
    let buf = std::fs::read(path).unwrap();
    let mut scenes = 0;
    let mut tubes = 0;
    let mut truth_log = 0;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/swarm/scene" => {
                let s = m.channel.schema.as_ref().unwrap();
                assert_eq!((s.name.as_str(), s.encoding.as_str()), ("foxglove.SceneUpdate", "protobuf"));
                let u = SceneUpdate::decode(&m.data[..]).unwrap();
                let n = u.entities.iter().filter(|e| e.id.starts_with("robot/")).count();
                assert_eq!(n, robots);
                scenes += 1;
            }
            "/swarm/tube" => {
                let u = SceneUpdate::decode(&m.data[..]).unwrap();
                assert_eq!(u.entities[0].lines.len(), 3, "walls and centre line");
                tubes += 1;
            }
            "swarm/world/truth" => truth_log = m.log_time,
            _ => {}
        }
    }
    assert!(scenes > 50, "a scene every 40 ms of simulated time: {scenes}");
    assert!(tubes >= 1, "the tube is recorded");
    assert!(truth_log > 1_600_000_000_000_000_000, "raw channels' log times are dates too: {truth_log}");
}

#[test]
fn verbose_prefixes_the_childrens_log_lines_with_their_name() {
    // RUST_LOG reaches the children: the recorder (a `swarm` process) logs at info
    let (args, _) = run_args("verbose", 2, 1.0, &["--mode", "lockstep", "--verbose"]);
    let o = Command::new(swarm_exe()).args(&args).env("RUST_LOG", "info").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let line =
        err.lines().find(|l| l.starts_with("[recorder] ")).unwrap_or_else(|| panic!("no [recorder] line:\n{err}"));
    assert!(line.contains("INFO") && line.contains("recording 2 robots"), "{line}");
    let (args, _) = run_args("quiet", 2, 1.0, &["--mode", "lockstep"]);
    let o = Command::new(swarm_exe()).args(&args).env("RUST_LOG", "info").output().unwrap();
    assert!(!String::from_utf8_lossy(&o.stderr).contains("[recorder]"), "without --verbose no child lines");
}

#[test]
fn bench_shows_the_status_line_of_the_run_going_on() {
    support::require_tool("script");
    support::bin_dir();
    let out = support::run_dir("bench-status");
    let domain = support::domain("bench-status");
    let cmd = format!(
        "{} bench --robots 2 --duration 2 --lockstep-duration 1 --repeats 1 --no-record --out {} --domain {domain}",
        swarm_exe(),
        out.display()
    );
    let o = Command::new("script").args(["-qfec", &cmd, "/dev/null"]).output().expect("script runs");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("rt2 · t ") && text.contains("\r\x1b[2K"), "no status line of the realtime run:\n{text}");
}

/// A monitor (`swarm hz`, `echo`, …) running, its stdout and stderr lines arriving on channels.
struct Monitor {
    child: std::process::Child,
    out: std::sync::mpsc::Receiver<String>,
    err: std::sync::mpsc::Receiver<String>,
}

impl Monitor {
    fn start(args: &[&str]) -> Self {
        let mut child =
            Command::new(swarm_exe()).args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        let lines = |r: Box<dyn std::io::Read + Send>| {
            let (tx, rx) = std::sync::mpsc::channel();
            std::thread::spawn(move || {
                for l in BufReader::new(r).lines().map_while(Result::ok) {
                    let _ = tx.send(l);
                }
            });
            rx
        };
        let out = lines(Box::new(child.stdout.take().unwrap()));
        let err = lines(Box::new(child.stderr.take().unwrap()));
        Monitor { child, out, err }
    }

    /// The next stdout line (within a generous bound: the machine may be loaded).
    fn line(&self) -> String {
        self.out.recv_timeout(std::time::Duration::from_secs(60)).expect("the monitor printed a line")
    }

    /// Waits for the stderr line containing `text`.
    fn said(&self, text: &str) -> String {
        loop {
            let l = self.err.recv_timeout(std::time::Duration::from_secs(60)).expect("the monitor said something");
            if l.contains(text) {
                return l;
            }
        }
    }

    /// Its exit status (waiting for it).
    fn wait(mut self) -> std::process::ExitStatus {
        self.child.wait().unwrap()
    }
}

/// A command of robot 0 as a test publishes it: publish stamps 10 ms apart (the rate the
/// monitors compute comes from these stamps, not from when the test sends).
fn command_at(k: u64) -> swarm_runtime::wire::msg::Command {
    let mut c = swarm_runtime::wire::msg::Command::default();
    c.header.seq = k;
    c.header.sample_time_ns = k * 10_000_000;
    c.header.publish_time_ns = 1_000_000_000 + k * 10_000_000;
    c.a_c = [0.5, -0.5];
    c
}

#[test]
fn hz_waits_for_its_service_reports_silence_and_leaves_with_the_publisher() {
    use swarm_runtime::ipc;
    let domain = support::domain("hz-silence");
    // started before anything exists in the domain: it waits
    let hz = Monitor::start(&["hz", "swarm/robot/0/command", "--until-gone", "--domain", &domain]);
    hz.said("waiting for swarm/robot/0/command");
    let node = ipc::create_node(&ipc::domain_config(&domain).unwrap(), "test-publisher").unwrap();
    let publisher = ipc::command_publisher(&node, 0).unwrap();
    // publish until the first report (the monitor joins once the service is there)
    let mut k = 0;
    let first = loop {
        publisher.publish_raw(command_at(k)).unwrap();
        k += 1;
        std::thread::sleep(std::time::Duration::from_millis(20));
        if let Ok(l) = hz.out.try_recv() {
            break l;
        }
        assert!(k < 3000, "no report from swarm hz while publishing");
    };
    let rate = if first.starts_with("average rate") { first } else { hz.line() };
    assert!(rate.starts_with("average rate: 100.000 Hz"), "{rate}");
    // silent publisher: the reports say so and never repeat the last rate
    let mut silent = hz.line();
    while silent.starts_with("average rate") || silent.starts_with('\t') {
        silent = hz.line();
    }
    assert!(silent.starts_with("no new messages for ") && !silent.contains("no publisher"), "{silent}");
    let next = hz.line();
    assert!(next.starts_with("no new messages for "), "still silent: {next}");
    let secs = |l: &str| l["no new messages for ".len()..].split(' ').next().unwrap().parse::<u64>().unwrap();
    assert!(secs(&next) > secs(&silent), "the silence grows: {silent} / {next}");
    // the publisher leaves: --until-gone ends the monitor, status 0
    drop(publisher);
    drop(node);
    hz.said("the publisher of swarm/robot/0/command left");
    assert!(hz.wait().success());
    support::assert_clean(&domain);
}

#[test]
fn monitors_give_up_after_their_timeout_with_a_clear_message() {
    let domain = support::domain("monitor-timeout");
    for args in [
        &["echo", "swarm/world/truth", "--timeout", "0.3"][..],
        &["hz", "swarm/robot/1/odometry", "--timeout", "0.3"][..],
        &["bw", "swarm/run/info", "--timeout", "0"][..],
    ] {
        let o = Command::new(swarm_exe()).args(args).args(["--domain", &domain]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(&format!("no {} in domain `{domain}` after", args[1])) && err.contains("--timeout"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = Command::new(swarm_exe()).args(["hz", "swarm/world/truth", "--timeout", "soon"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("not a number of seconds"), "{err}");
    support::assert_clean(&domain);
}

#[test]
fn list_names_the_processes_of_each_side_and_echo_decodes_run_info_in_layout_order() {
    use swarm_runtime::ipc;
    use swarm_runtime::wire::msg::RunInfo;
    let domain = support::domain("list-echo");
    let echo = Monitor::start(&["echo", "swarm/run/info", "--json", "--count", "1", "--domain", &domain]);
    echo.said("waiting for swarm/run/info");
    let node = ipc::create_node(&ipc::domain_config(&domain).unwrap(), "test-publisher").unwrap();
    let info = ipc::run_info_publisher(&node).unwrap();
    let cmd = ipc::command_publisher(&node, 0).unwrap();
    let sent = RunInfo {
        t0_ns: 123,
        dt_ns: 1_000_000,
        control_period_ns: 20_000_000,
        total_steps: 60_000,
        r_d: 1.5,
        robots: 6,
        mode: 1,
        ..Default::default()
    };
    info.publish(sent).unwrap();
    // published once, as `swarm run` does: a subscriber that joins later is served its history
    let line = loop {
        info.serve_late_subscribers().unwrap();
        if let Ok(l) = echo.out.recv_timeout(std::time::Duration::from_millis(20)) {
            break l;
        }
    };
    assert!(echo.wait().success());
    let keys = [
        "\"header\":{\"seq\":0,\"sample_time_ns\":0,",
        "\"t0_ns\":123",
        "\"dt_ns\":",
        "\"control_period_ns\":",
        "\"total_steps\":60000",
        "\"r_d\":1.5",
        "\"robots\":6",
        "\"mode\":1",
        "\"service\":\"swarm/run/info\"",
    ];
    let at: Vec<usize> = keys.iter().map(|k| line.find(k).unwrap_or_else(|| panic!("no {k} in {line}"))).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]) && at[0] == 1, "fields in layout order: {line}");
    // a subscriber of robot 0's commands, then the list of who is on each side
    let hz = Monitor::start(&["hz", "swarm/robot/0/command", "--domain", &domain]);
    let me = std::process::id();
    let mut k = 0;
    while hz.out.try_recv().is_err() {
        cmd.publish_raw(command_at(k)).unwrap();
        k += 1;
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert!(k < 3000, "swarm hz never reported");
    }
    let o = support::swarm(&["list", "--json", "--domain", &domain]);
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let row = |name: &str, pattern: &str| {
        rows.as_array().unwrap().iter().find(|r| r["name"] == name && r["pattern"] == pattern).cloned().unwrap()
    };
    let c = row("swarm/robot/0/command", "publish-subscribe");
    assert_eq!(c["publisher_nodes"], serde_json::json!([{"node": "test-publisher", "pid": me}]), "{c}");
    assert_eq!(c["subscriber_nodes"], serde_json::json!([{"node": "swarm-hz", "pid": hz.child.id()}]), "{c}");
    let ev = row("swarm/robot/0/command", "event");
    assert_eq!(ev["subscriber_nodes"][0]["node"], "swarm-hz", "the listener's process: {ev}");
    assert_eq!(row("swarm/run/info", "publish-subscribe")["subscriber_nodes"], serde_json::json!([]), "echo left");
    let o = support::swarm(&["list", "--domain", &domain]);
    let text = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = text.lines().collect();
    let ty = lines[0].find("TYPE").unwrap();
    let cmd_line = lines.iter().find(|l| l.contains("swarm/robot/0/command")).unwrap();
    assert_eq!(cmd_line.find("swarm::Command"), Some(ty), "TYPE column aligned:\n{text}");
    assert_eq!(lines.iter().find(|l| l.contains("swarm/run/info")).unwrap().find("swarm::RunInfo"), Some(ty), "{text}");
    assert!(cmd_line.contains(&format!("test-publisher ({me})")) && cmd_line.contains("swarm-hz ("), "{text}");
    assert!(text.contains("--events shows them"), "{text}");
    drop((info, cmd));
    drop(node);
    // Ctrl-C ends a monitor without --until-gone; it tidies the domain as it goes
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(hz.child.id() as i32, libc::SIGINT) };
    assert!(hz.wait().success());
    support::assert_clean(&domain);
}
