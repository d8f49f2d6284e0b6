//! The local servers and file readers against hostile input (issue 22): an idle Foxglove
//! connection and half a WebSocket handshake do not keep `swarm run` from exiting; `swarm view`
//! refuses an endless request line, a wrong Host, more connections than it has descriptors, a
//! malformed request, too many headers and methods other than GET/HEAD, and lives on; crafted recordings, huge sweeps and bad `--expect`, domain and tube values are
//! refused with a message naming the fix, within bounded memory (the peak resident size of the
//! process is measured: `wait4`'s ru_maxrss for one that ends, VmHWM for one that serves).

mod support;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

/// Generous bound on the peak resident size of a process refusing bad input.
const RSS_BOUND_KB: u64 = 200 * 1024;
/// Hang guard (not a timing check).
const LIMIT: Duration = Duration::from_secs(120);

fn swarm() -> Command {
    support::swarm_command()
}

/// Runs `cmd` to its end and returns its output and its peak resident size (kB, from wait4).
fn run_measured(mut cmd: Command) -> (Output, u64) {
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("swarm runs");
    let (mut out, mut err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let o = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = out.read_to_end(&mut v);
        v
    });
    let e = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = err.read_to_end(&mut v);
        v
    });
    let (mut status, mut usage) = (0, unsafe { std::mem::zeroed::<libc::rusage>() });
    // SAFETY: wait4 on our own child with valid out-pointers; the Child is not waited on again
    let r = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    assert_eq!(r, child.id() as libc::pid_t, "wait4 failed");
    let status = std::os::unix::process::ExitStatusExt::from_raw(status);
    (Output { status, stdout: o.join().unwrap(), stderr: e.join().unwrap() }, usage.ru_maxrss as u64)
}

/// A failure with a one-line message containing every one of `wants`, no panic.
fn assert_refused(o: &Output, wants: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "should have failed:\n{err}");
    assert!(!err.contains("panicked") && !err.contains("memory allocation"), "{err}");
    for w in wants {
        assert!(err.contains(w), "`{w}` missing from:\n{err}");
    }
}

/// A finished lock-step run directory (record.mcap, scenario.toml) of two robots.
fn recorded_run(tag: &str) -> PathBuf {
    let out = support::run_dir(tag);
    let st = swarm()
        .args(["run", "--robots", "2", "--duration", "1", "--mode", "lockstep", "--domain", &support::domain(tag)])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    out
}

#[test]
fn an_idle_foxglove_connection_and_half_a_handshake_do_not_keep_the_run_from_exiting() {
    let tag = "fox-idle";
    let out = support::run_dir(tag);
    let mut run = swarm()
        .args(["run", "--robots", "2", "--duration", "3", "--no-record", "--foxglove", "127.0.0.1:0"])
        .args(["--domain", &support::domain(tag), "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(run.stderr.take().unwrap());
    let mut line = String::new();
    let port: u16 = loop {
        line.clear();
        assert!(err.read_line(&mut line).unwrap() > 0, "swarm run ended without serving Foxglove");
        if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
            break rest.split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap();
        }
    };
    let rest = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let idle = TcpStream::connect(("127.0.0.1", port)).unwrap();
    let mut half = TcpStream::connect(("127.0.0.1", port)).unwrap();
    half.write_all(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n").unwrap();
    let o = support::wait_child(run, LIMIT, "swarm run with an idle Foxglove client");
    let text = rest.join().unwrap();
    assert!(o.status.success(), "{text}");
    drop((idle, half));
}

/// `swarm view DIR --addr 127.0.0.1:0` started through `sh` with `ulimit -n fds`: the child and
/// the port.
fn start_view(dir: &Path, fds: u32) -> (Child, u16) {
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -n {fds} && exec \"$0\" view \"$1\" --addr 127.0.0.1:0"))
        .arg(env!("CARGO_BIN_EXE_swarm"))
        .arg(dir)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let url = line.split_whitespace().find(|w| w.starts_with("http://")).expect("the view prints its URL");
    let port = url.trim_end_matches('/').rsplit(':').next().unwrap().parse().unwrap();
    (child, port)
}

/// The answer to `request` (status line and body).
fn ask(port: u16, request: &str) -> String {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    answer
}

fn get(port: u16, host: &str) -> String {
    ask(port, &format!("GET / HTTP/1.1\r\nHost: {host}\r\n\r\n"))
}

/// Peak resident size of a running process (kB).
fn vm_hwm_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).expect("VmHWM");
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn the_view_refuses_an_endless_request_line_a_wrong_host_and_a_descriptor_flood_and_lives_on() {
    let dir = recorded_run("view-bounds");
    let (mut view, port) = start_view(&dir, 64);
    let here = format!("127.0.0.1:{port}");
    assert!(get(port, &here).starts_with("HTTP/1.1 200"), "the page is served");

    // an endless request line: at most 8 KB are read, the answer is 431, memory stays bounded
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_write_timeout(Some(Duration::from_secs(10))).unwrap();
    let chunk = vec![b'A'; 1 << 20];
    s.write_all(b"GET /").unwrap();
    let mut sent = 0usize;
    while sent < 256 << 20 {
        match s.write(&chunk) {
            Ok(n) => sent += n,
            Err(_) => break, // the server closed it
        }
    }
    assert!(sent < 256 << 20, "the server read a 256 MB request line without closing it");
    let hwm = vm_hwm_kb(view.id());
    assert!(hwm < RSS_BOUND_KB, "peak resident size {hwm} kB after a {sent}-byte request line");

    // DNS rebinding: a page of another name reaching the port is refused
    let wrong = get(port, &format!("rebind.example:{port}"));
    assert!(wrong.starts_with("HTTP/1.1 421") && wrong.contains(&format!("open http://{here}/")), "{wrong}");
    assert!(get(port, &format!("localhost:{port}")).starts_with("HTTP/1.1 200"));
    assert!(ask(port, "GET / HTTP/1.1\r\n\r\n").starts_with("HTTP/1.1 421"), "no Host is refused");

    // more idle connections than the view has descriptors (ulimit -n 64): refused, not fatal
    let idle: Vec<TcpStream> = (0..300).filter_map(|_| TcpStream::connect(("127.0.0.1", port)).ok()).collect();
    std::thread::sleep(Duration::from_millis(500));
    assert!(view.try_wait().unwrap().is_none(), "the view exited under {} idle connections", idle.len());
    drop(idle);
    let back = support::wait_for("the view to answer again", LIMIT, || {
        let a = get(port, &here);
        a.starts_with("HTTP/1.1 200").then_some(a)
    });
    assert!(back.contains("<canvas"), "{back}");
    let _ = view.kill();
    let _ = view.wait();
}

#[test]
fn the_view_answers_a_malformed_request_400_too_many_headers_431_and_other_methods_405() {
    let dir = recorded_run("view-malformed");
    let (mut view, port) = start_view(&dir, 256);
    let here = format!("127.0.0.1:{port}");
    let bad = ask(port, "NOT HTTP AT ALL\r\n\r\n");
    assert!(bad.starts_with("HTTP/1.1 400"), "{bad}");
    let headers: String = (0..100).map(|i| format!("X-{i}: y\r\n")).collect();
    let many = ask(port, &format!("GET / HTTP/1.1\r\nHost: {here}\r\n{headers}\r\n"));
    assert!(many.starts_with("HTTP/1.1 431"), "{many}");
    let post = ask(port, &format!("POST / HTTP/1.1\r\nHost: {here}\r\nContent-Length: 3\r\n\r\nabc"));
    assert!(post.starts_with("HTTP/1.1 405"), "{post}");
    let missing = ask(port, &format!("GET /nothing HTTP/1.1\r\nHost: {here}\r\n\r\n"));
    assert!(missing.starts_with("HTTP/1.1 404"), "{missing}");
    let scene = ask(port, &format!("GET /scene.json HTTP/1.1\r\nHost: {here}\r\n\r\n"));
    assert!(scene.starts_with("HTTP/1.1 200") && scene.contains("\"r_s\""), "{scene}");
    let head = ask(port, &format!("HEAD / HTTP/1.1\r\nHost: {here}\r\n\r\n"));
    assert!(head.starts_with("HTTP/1.1 200") && !head.contains("<canvas"), "a HEAD answer has no body: {head}");
    assert!(view.try_wait().unwrap().is_none(), "the view lives on");
    let _ = view.kill();
    let _ = view.wait();
}

/// A run directory holding a copy of `from`'s scenario.toml and a record.mcap with one message
/// on `topic` (and, with `robots`, that robot count in the `swarm` metadata).
fn crafted_recording(tag: &str, from: &Path, topic: &str, robots: Option<&str>) -> PathBuf {
    let dir = support::fresh_dir(tag);
    std::fs::copy(from.join("scenario.toml"), dir.join("scenario.toml")).unwrap();
    let file = std::fs::File::create(dir.join("record.mcap")).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).unwrap();
    let schema = w.add_schema("swarm.Odometry", "swarm.flat", b"").unwrap();
    let ch = w.add_channel(schema, topic, "swarm.flat", &Default::default()).unwrap();
    let header = mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: 1, publish_time: 1 };
    w.write_to_known_channel(&header, &[0u8; 64]).unwrap();
    if let Some(r) = robots {
        let metadata = [("robots".to_string(), r.to_string())].into_iter().collect();
        w.write_metadata(&mcap::records::Metadata { name: "swarm".into(), metadata }).unwrap();
    }
    w.finish().unwrap();
    let len = std::fs::metadata(dir.join("record.mcap")).unwrap().len();
    assert!(len < 2048, "a small file ({len} bytes)");
    dir
}

#[test]
fn crafted_recordings_with_impossible_robot_indexes_are_refused_within_bounded_memory() {
    let base = recorded_run("mcap-base");
    let cases = [
        ("mcap-max", "swarm/robot/18446744073709551615/odometry", None, "robot index out of range"),
        ("mcap-huge", "swarm/robot/1000000000/odometry", None, "robot index out of range"),
        ("mcap-over", "swarm/robot/5/odometry", Some("2"), "the recording has 2 robot(s)"),
        ("mcap-count", "swarm/robot/0/odometry", Some("1000000000"), "the metadata says 1000000000 robots"),
    ];
    for (tag, topic, robots, want) in cases {
        let dir = crafted_recording(tag, &base, topic, robots);
        let d = dir.to_str().unwrap();
        let (png, csv) = (dir.join("plot"), dir.join("csv"));
        let mut commands = vec![
            ("plot", vec!["plot", d, "--out", png.to_str().unwrap()]),
            ("view", vec!["view", d, "--addr", "127.0.0.1:0"]),
        ];
        if robots.is_none() {
            // the export reads every channel the generic way, without the metadata
            commands.push(("export", vec!["export", d, "--csv", "--out", csv.to_str().unwrap()]));
        }
        for (what, args) in commands {
            let mut cmd = Command::new(env!("CARGO_BIN_EXE_swarm"));
            cmd.args(&args);
            let (o, rss) = run_measured(cmd);
            assert_refused(&o, &[want]);
            assert!(rss < RSS_BOUND_KB, "swarm {what} on {topic}: peak resident size {rss} kB");
        }
    }
}

#[test]
fn huge_sweeps_are_refused_before_any_allocation() {
    let cases: [(&[&str], &str); 5] = [
        (&["--seeds", "18446744073709551615"], "the sweep has 18446744073709551615 runs"),
        (&["--seed", "18446744073709551615", "--seeds", "2"], "runs past the largest seed"),
        (&["--seeds", "1000000000"], "the sweep has 1000000000 runs"),
        (&["--set", "controller.k2=1:10000:1", "--set", "controller.k3=1:10000:1"], "the sweep has 100000000 runs"),
        (&["--set", "controller.k2=0:1e300:1"], "at most 10000"),
    ];
    for (args, want) in cases {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_swarm"));
        cmd.args(["sweep", "paper-sim", "--robots", "2", "--duration", "1"]).args(args);
        let (o, rss) = run_measured(cmd);
        assert_refused(&o, &[want]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("use "), "the refusal names the fix: {err}");
        assert!(rss < RSS_BOUND_KB, "swarm sweep {args:?}: peak resident size {rss} kB");
    }
}

#[test]
fn empty_or_unknown_expectations_and_dashed_domains_are_refused_before_the_run() {
    for (expect, want) in
        [("", "no expectation given"), (" , ", "no expectation given"), ("passed==6,robot==2", "no field `robot`")]
    {
        let out = support::run_dir("expect-bad");
        let o = swarm()
            .args(["run", "--robots", "2", "--duration", "1", "--expect", expect, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert_refused(&o, &[want]);
        assert!(!out.exists(), "the run started before --expect `{expect}` was refused");
    }
    for domain in ["-x", "--help"] {
        let o =
            swarm().args(["run", "--robots", "2", "--duration", "1", &format!("--domain={domain}")]).output().unwrap();
        assert_refused(&o, &["starts with '-'", "start it with a letter"]);
    }
}

/// paper-sim's scenario with `edit` applied to its `[tube]` table, written to a file.
fn tube_scenario(tag: &str, lines: &str) -> PathBuf {
    let o = support::swarm(&["scenario", "show", "paper-sim"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut out = String::new();
    for l in text.lines() {
        if l.starts_with("half_width") {
            out.push_str(lines);
        } else {
            out.push_str(l);
        }
        out.push('\n');
    }
    let p = support::temp_file(&format!("{tag}.toml"));
    std::fs::write(&p, out).unwrap();
    p
}

#[test]
fn a_profile_narrowing_below_r_s_is_refused_like_a_constant_half_width() {
    let p = tube_scenario("narrow", "half_width_profile = [[0.0, 0.5], [5.0, 0.01], [10.0, 0.5]]\n");
    let o = support::swarm(&["scenario", "validate", p.to_str().unwrap()]);
    assert_refused(&o, &["tube.half_width_profile[1]", "must exceed r_s", "widen that knot or lower controller.r_s"]);
    let p = tube_scenario("narrow-const", "half_width = 0.01\n");
    let o = support::swarm(&["scenario", "validate", p.to_str().unwrap()]);
    assert_refused(&o, &["tube.half_width", "must exceed r_s"]);
}
