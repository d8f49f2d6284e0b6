//! Bad input never panics: a table of malformed scenario files and command lines for every
//! sub-command of `swarm` and every process binary. Each must exit non-zero with a message
//! naming what is wrong, and leave no process or file of its domain behind.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use support::set_toml_line as set;
use swarm_runtime::ipc;
use swarm_runtime::model::faults::Window;
use swarm_runtime::model::scenario::Scenario;

fn tmp_dir() -> PathBuf {
    support::temp_dir("hardening")
}

/// The default scenario's TOML with `edit` applied, written to a file named after `tag`.
fn scenario_file(tag: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let p = tmp_dir().join(format!("{tag}.toml"));
    put(&p, edit(Scenario::paper_sim().to_toml()).as_bytes());
    p
}

/// Writes `bytes` to `p` whole at once (a temporary file renamed): the tests of this file run
/// in parallel and write the same files, so a reader must never see one half written.
fn put(p: &Path, bytes: &[u8]) {
    let t = p.with_extension(format!("{:?}.tmp", std::thread::current().id()));
    std::fs::write(&t, bytes).unwrap();
    std::fs::rename(&t, p).unwrap();
}

/// The default scenario with a field changed on the struct, written as TOML.
fn struct_file(tag: &str, edit: impl Fn(&mut Scenario)) -> PathBuf {
    let mut sc = Scenario::paper_sim();
    edit(&mut sc);
    let p = tmp_dir().join(format!("{tag}.toml"));
    put(&p, sc.to_toml().as_bytes());
    p
}

fn raw_file(tag: &str, bytes: &[u8]) -> PathBuf {
    let p = tmp_dir().join(format!("{tag}.toml"));
    put(&p, bytes);
    p
}

/// The bad scenario files, each with what the message must mention.
fn bad_scenarios() -> Vec<(PathBuf, &'static str)> {
    vec![
        (raw_file("empty", b""), "missing field"),
        (raw_file("garbage", b"this is not TOML {{{"), "line 1"),
        (raw_file("binary", &[0xff, 0xfe, 0x00, 0x12, 0x80]), "cannot read scenario file"),
        (scenario_file("robots-negative", |t| set(t, "robots", "-1")), "robots"),
        (scenario_file("robots-text", |t| set(t, "robots", "\"six\"")), "robots"),
        (scenario_file("robots-huge", |t| set(t, "robots", "1000000")), "robots"),
        (scenario_file("seed-negative", |t| set(t, "seed", "-3")), "seed"),
        (scenario_file("duration-huge", |t| set(t, "duration_s", "1e300")), "duration_s"),
        (scenario_file("dt-tiny", |t| set(t, "physics_dt_s", "1e-9")), "timing.physics_dt_s"),
        (scenario_file("no-timing", |t| t.replace("[timing]", "[timing_x]")), "timing"),
        (scenario_file("no-waypoints", |t| set(t, "waypoints", "[]")), "tube"),
        (scenario_file("one-waypoint", |t| set(t, "waypoints", "[[0.0, 0.0]]")), "tube"),
        (scenario_file("same-waypoints", |t| set(t, "waypoints", "[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]")), "tube"),
        (
            scenario_file("both-widths", |t| {
                t.replace("half_width = 1.0", "half_width = 1.0\nhalf_width_profile = [[0.0, 1.0], [5.0, 1.0]]")
            }),
            "tube",
        ),
        (
            scenario_file("profile-one-knot", |t| t.replace("half_width = 1.0", "half_width_profile = [[0.0, -1.0]]")),
            "half_width_profile",
        ),
        (scenario_file("layout-unknown", |t| set(t, "layout", "\"circle\"")), "circle"),
        (scenario_file("cols-zero", |t| set(t, "cols", "0")), "start.cols"),
        (struct_file("faults-dropout", |s| s.faults.sensor_dropout = 2.0), "faults.sensor_dropout"),
        (struct_file("faults-delay", |s| s.faults.sensor_delay_s = 0.03), "faults.sensor_delay_s"),
        (struct_file("faults-noise", |s| s.faults.neighbor_noise_p_m = -0.1), "faults.neighbor_noise_p_m"),
        (scenario_file("faults-unknown", |t| t.replace("[faults]", "[faults]\ndropout = 0.1")), "dropout"),
        (
            struct_file("faults-freeze-robot", |s| {
                s.faults.odometry_freeze = vec![Window { robot: 99, start_s: 1.0, duration_s: 1.0 }]
            }),
            "faults.odometry_freeze[0].robot",
        ),
        (
            struct_file("faults-stall-start", |s| {
                s.faults.agent_stall = vec![Window { robot: 1, start_s: -1.0, duration_s: 1.0 }]
            }),
            "faults.agent_stall[0].start_s",
        ),
        (
            struct_file("faults-stall-length", |s| {
                s.faults.agent_stall = vec![Window { robot: 1, start_s: 1.0, duration_s: 0.0 }]
            }),
            "faults.agent_stall[0].duration_s",
        ),
        (
            scenario_file("faults-window-key", |t| {
                t.replace("agent_stall = []", "agent_stall = [{ robot = 1, begin_s = 1.0, duration_s = 1.0 }]")
            }),
            "begin_s",
        ),
        (struct_file("watchdog-zero", |s| s.watchdog.command_timeout_periods = 0), "watchdog.command_timeout_periods"),
        (struct_file("watchdog-wait", |s| s.watchdog.lockstep_wait_s = 0.0), "watchdog.lockstep_wait_s"),
        (
            scenario_file("watchdog-fallback", |t| t.replace("fallback = \"brake\"", "fallback = \"explode\"")),
            "explode",
        ),
    ]
}

fn check(program: &Path, args: &[String], needle: &str) {
    let out = Command::new(program).args(args).env("RUST_BACKTRACE", "1").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let name = program.file_name().unwrap().to_string_lossy();
    assert!(!out.status.success(), "{name} {args:?}: accepted (stdout: {})", String::from_utf8_lossy(&out.stdout));
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{name} {args:?}: panic:\n{err}");
    assert!(err.contains(needle), "{name} {args:?}: message does not mention `{needle}`:\n{err}");
    assert!(!err.trim().is_empty());
}

fn args(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn path(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

#[test]
fn swarm_rejects_bad_scenario_files_in_every_sub_command() {
    let swarm = Path::new(env!("CARGO_BIN_EXE_swarm"));
    let domain = support::domain("hard-swarm");
    let out = path(&tmp_dir().join("run-out"));
    for (file, needle) in bad_scenarios() {
        let f = path(&file);
        for cmd in [
            args(&["scenario", "validate", &f]),
            args(&["scenario", "show", &f]),
            args(&["sim", &f]),
            args(&["compare", &f, "--seeds", "1"]),
            args(&["run", &f, "--domain", &domain, "--out", &out]),
            args(&["soak", &f, "--domain", &domain, "--out", &out]),
        ] {
            if cmd[0] == "soak" && needle == "duration_s" {
                continue; // the soak sets the duration itself
            }
            check(swarm, &cmd, needle);
        }
    }
    assert!(ipc::leftover_files(&domain).is_empty());
}

#[test]
fn swarm_rejects_bad_command_lines() {
    let swarm = Path::new(env!("CARGO_BIN_EXE_swarm"));
    let d = support::domain("hard-cli");
    let long = "x".repeat(40);
    let cases: Vec<(Vec<String>, &str)> = vec![
        (args(&[]), "Usage"),
        (args(&["fly"]), "unrecognized subcommand"),
        (args(&["run", "--mode", "fast"]), "--mode"),
        (args(&["run", "--robots", "abc"]), "--robots"),
        (args(&["run", "--robots", "0", "--domain", &d]), "robots"),
        (args(&["run", "--robots", "1025", "--domain", &d]), "robots"),
        (args(&["run", "--domain", "bad/name"]), "domain"),
        (args(&["run", "--domain", &long]), "domain"),
        (args(&["run", "--domain", ""]), "domain"),
        (args(&["run", "--max-restarts", "many"]), "--max-restarts"),
        (
            args(&["run", "--duration", "5", "--domain", &d, "--out", "/proc/no/such/dir"]),
            "cannot create run directory",
        ),
        (args(&["sim", "--duration=-1"]), "duration_s"),
        (args(&["sim", "--duration", "nan"]), "duration_s"),
        (args(&["sim", "--duration", "inf"]), "duration_s"),
        (args(&["sim", "--seed=-3"]), "--seed"),
        (args(&["sim", "--seed", "18446744073709551615"]), "seed"),
        (args(&["sim", "--controller", "fancy"]), "--controller"),
        (args(&["sim", "--trace", "/proc/no/such/dir/x.csv"]), "cannot create trace file"),
        (args(&["sim", "no-such-scenario"]), "built-in"),
        (args(&["compare", "--seeds", "0"]), "--seeds"),
        (args(&["compare", "--seeds=-1"]), "--seeds"),
        (args(&["scenario", "validate", "/nonexistent/x.toml"]), "cannot read scenario file"),
        (args(&["scenario", "show", "--seed", "18446744073709551615"]), "seed"),
        (args(&["scenario", "frobnicate"]), "unrecognized subcommand"),
        (args(&["soak", "--every", "0", "--domain", &d]), "--every"),
        (args(&["soak", "--every=-2", "--domain", &d]), "--every"),
        (args(&["soak", "--duration=-5", "--domain", &d]), "duration_s"),
        (args(&["soak", "--domain", "a b"]), "domain"),
    ];
    for (a, needle) in cases {
        check(swarm, &a, needle);
    }
    assert!(ipc::leftover_files(&d).is_empty());
    assert!(support::processes_mentioning(&format!("--domain {d}")).is_empty());
}

#[test]
fn process_binaries_reject_bad_arguments_and_scenarios() {
    let bins = support::bin_dir();
    let d = support::domain("hard-bin");
    let bad = bad_scenarios();
    for (program, robot) in [("world", None), ("relative_sensor", None), ("robot_agent", Some("1"))] {
        let exe = bins.join(program);
        let with_robot = |mut v: Vec<String>| {
            if let Some(r) = robot {
                v.extend(args(&["--robot", r]));
            }
            v
        };
        let mut cases: Vec<(Vec<String>, String)> = vec![
            (args(&[]), "--scenario is required".into()),
            (with_robot(args(&["--scenario"])), "--scenario needs a value".into()),
            (with_robot(args(&["--scenario", "paper-sim", "--mode", "fast"])), "realtime or lockstep".into()),
            (with_robot(args(&["--scenario", "paper-sim", "--bogus"])), "unknown argument `--bogus`".into()),
            (with_robot(args(&["--scenario", "nosuch"])), "built-in".into()),
            (with_robot(args(&["--scenario", "/nonexistent/x.toml"])), "cannot read scenario file".into()),
            (with_robot(args(&["--scenario", "paper-sim", "--domain", "bad/x", "--standalone"])), "domain".into()),
            (with_robot(args(&["--scenario", "paper-sim", "--domain", "", "--standalone"])), "domain".into()),
        ];
        for (f, needle) in &bad {
            cases.push((
                with_robot(args(&["--scenario", &path(f), "--domain", &d, "--standalone"])),
                needle.to_string(),
            ));
        }
        if robot.is_some() {
            cases.push((args(&["--scenario", "paper-sim"]), "--robot is required".into()));
            for r in ["-1", "x", "1e3", "99999999999999999999999"] {
                cases.push((args(&["--scenario", "paper-sim", "--robot", r]), "robot index".into()));
            }
            cases.push((
                args(&["--scenario", "paper-sim", "--robot", "6", "--domain", &d, "--standalone"]),
                "out of range".into(),
            ));
        }
        for (a, needle) in cases {
            check(&exe, &a, &needle);
        }
        // --help is not an error
        let out = Command::new(&exe).arg("--help").output().unwrap();
        assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("usage"), "{program} --help");
    }
    assert!(ipc::leftover_files(&d).is_empty(), "{:?}", ipc::leftover_files(&d));
    assert!(support::processes_mentioning(&format!("--domain {d}")).is_empty());
}

#[test]
fn a_scenario_with_faults_validates_shows_and_round_trips() {
    let swarm = env!("CARGO_BIN_EXE_swarm");
    let f = struct_file("faults-ok", |s| {
        s.watchdog.command_timeout_periods = 3;
        s.watchdog.fallback = swarm_runtime::model::faults::Fallback::Coast;
        s.faults.sensor_dropout = 0.1;
        s.faults.sensor_delay_s = 0.04;
        s.faults.agent_stall = vec![Window { robot: 1, start_s: 0.5, duration_s: 0.2 }];
    });
    let out = Command::new(swarm).args(["scenario", "validate", &path(&f)]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let shown = Command::new(swarm).args(["scenario", "show", &path(&f)]).output().unwrap();
    let back = Scenario::from_toml_str(&String::from_utf8_lossy(&shown.stdout), "shown").unwrap();
    assert_eq!(back.faults.agent_stall.len(), 1);
    assert_eq!(back.watchdog.command_timeout_periods, 3);
    // `swarm sim` reports what the faults did
    let out = Command::new(swarm).args(["sim", &path(&f), "--duration", "2"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(text.contains("neighbor_samples_dropped") && text.contains("agent_stalled"), "{text}");
    // the default scenario has both tables, all off
    let plain = Scenario::paper_sim().to_toml();
    assert!(plain.contains("[faults]") && plain.contains("[watchdog]"), "{plain}");
}
