//! The `swarm` command as a user runs it: determinism, JSON fields, bad input.

mod support;

use support::{set_toml_line as replace_line, swarm};

fn tmp(name: &str) -> std::path::PathBuf {
    support::temp_dir("cli").join(name)
}

#[test]
fn sim_json_has_exactly_the_summary_fields() {
    let out = swarm(&["sim", "--duration", "2", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
    keys.sort();
    let mut want = vec![
        "scenario",
        "controller",
        "seed",
        "robots",
        "duration_s",
        "mode",
        "dt_all_integral",
        "dt_all_min",
        "min_separation_m",
        "collisions",
        "boundary_violation_fraction",
        "passed",
        "all_passed_at_s",
        "median_progress_m",
        "median_progress_fraction",
        "mean_speed_along_tube_mps",
        "progress",
        "trajectory_digest",
    ];
    want.sort();
    assert_eq!(keys, want);
    assert_eq!(v["mode"], "sim");
    assert_eq!(v["scenario"], "paper-sim");
}

#[test]
fn same_seed_same_trace_and_digest_other_seed_other_digest() {
    let (a, b) = (tmp("a.csv"), tmp("b.csv"));
    let run = |seed: &str, trace: &std::path::Path| {
        let out = swarm(&["sim", "--duration", "3", "--seed", seed, "--json", "--trace", trace.to_str().unwrap()]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["trajectory_digest"].as_str().unwrap().to_string()
    };
    let da = run("5", &a);
    let db = run("5", &b);
    assert_eq!(da, db);
    let ta = std::fs::read(&a).unwrap();
    assert_eq!(ta, std::fs::read(&b).unwrap(), "traces differ for the same seed");
    let header = String::from_utf8_lossy(&ta).lines().next().unwrap().to_string();
    for col in ["t", "robot", "px", "py", "vx", "vy", "px_hat", "py_hat", "vx_hat", "vy_hat", "vcx", "vcy", "ax", "ay"]
    {
        assert!(header.split(',').any(|c| c == col), "trace lacks column {col}");
    }
    // 3 s, 20 ms control period, 6 robots, plus the header
    assert_eq!(String::from_utf8_lossy(&ta).lines().count(), 150 * 6 + 1);
    assert_ne!(da, run("6", &a));
}

/// Writes `paper-sim` with one edit applied to its TOML text and validates it.
fn validate_edited(edit: impl Fn(String) -> String) -> (bool, String) {
    let shown = swarm(&["scenario", "show"]);
    assert!(shown.status.success());
    let text = edit(String::from_utf8(shown.stdout).unwrap());
    let path = tmp(&format!("edited-{}.toml", rand_name(&text)));
    std::fs::write(&path, text).unwrap();
    let out = swarm(&["scenario", "validate", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    (out.status.success(), stderr)
}

fn rand_name(s: &str) -> u64 {
    s.bytes().fold(1469598103934665603u64, |h, b| (h ^ b as u64).wrapping_mul(1099511628211))
}

#[test]
fn shown_scenario_validates_unchanged() {
    let (ok, err) = validate_edited(|t| t);
    assert!(ok, "{err}");
}

/// A scenario edit: the TOML text in, the edited text out.
type Edit = Box<dyn Fn(String) -> String>;

#[test]
fn bad_scenarios_fail_naming_the_field() {
    let cases: Vec<(&str, Edit, &str)> = vec![
        ("r_a <= r_s", Box::new(|t| replace_line(t, "r_a", "0.1")), "controller.r_a"),
        ("r_d <= r_c", Box::new(|t| replace_line(t, "r_d", "0.5")), "controller.r_d"),
        ("negative radius", Box::new(|t| replace_line(t, "r_s", "-0.2")), "controller.r_s"),
        ("zero period", Box::new(|t| replace_line(t, "control_period_s", "0.0")), "timing.control_period_s"),
        (
            "period not a multiple",
            Box::new(|t| replace_line(t, "control_period_s", "0.0205")),
            "timing.control_period_s",
        ),
        ("NaN", Box::new(|t| replace_line(t, "v_m", "nan")), "controller.v_m"),
        ("infinite", Box::new(|t| replace_line(t, "k_v", "inf")), "controller.k_v"),
        ("unknown key", Box::new(|t| t.replace("v_m =", "v_max = 1.0\nv_m =")), "v_max"),
        ("overlapping starts", Box::new(|t| replace_line(t, "spacing_m", "0.3")), "overlap"),
        ("start outside the tube", Box::new(|t| replace_line(t, "spacing_m", "0.9")), "outside the tube"),
        ("half-width above curvature radius", Box::new(|t| replace_line(t, "half_width", "6.0")), "tube.half_width"),
    ];
    for (what, edit, needle) in cases {
        let (ok, err) = validate_edited(edit);
        assert!(!ok, "{what}: accepted");
        assert!(err.contains(needle), "{what}: message does not name `{needle}`: {err}");
    }
}

#[test]
fn unreadable_file_and_unknown_name_fail_cleanly() {
    let out = swarm(&["scenario", "validate", "/nonexistent/dir/x.toml"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot read scenario file"), "{err}");
    let out = swarm(&["sim", "no-such-scenario"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("built-in"));
}

/// The exit code of `o` and its stderr.
fn code_and_err(o: &std::process::Output) -> (Option<i32>, String) {
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn an_unusable_expect_gate_exits_2_before_anything_starts_and_a_failed_one_exits_1() {
    let domain = support::domain("expect-gate");
    let bad = [
        ("", "no expectation given"),
        (",", "no expectation given"),
        ("passed", "is not FIELD OP NUMBER"),
        ("passed=6", "is not FIELD OP NUMBER"),
        ("passed=<6", "is not FIELD OP NUMBER"),
        ("passed===6", "is not a number"),
        ("passed==six", "is not a number"),
        ("passed==nan", "not a finite number"),
        ("end_to_end.p99_us<inf", "not a finite number"),
        ("passed==6,robot==2", "no field `robot`"),
        ("end_to_end<5", "not a number"),
    ];
    for (sub, extra) in [("run", &["--mode", "lockstep"][..]), ("soak", &["--every", "1"][..])] {
        for (expect, want) in bad {
            let out = support::run_dir("expect-gate");
            let o = support::swarm_command()
                .args([sub, "--robots", "2", "--duration", "1", "--domain", &domain, "--expect", expect, "--out"])
                .arg(&out)
                .args(extra)
                .output()
                .unwrap();
            let (code, err) = code_and_err(&o);
            assert_eq!(code, Some(2), "swarm {sub} --expect {expect:?}: {err}");
            assert!(err.contains(want) && err.contains("--expect"), "swarm {sub} --expect {expect:?}: {err}");
            assert!(!err.contains("panicked"), "{err}");
            assert!(!out.exists(), "swarm {sub} made its run directory before refusing --expect {expect:?}");
        }
    }
    support::assert_clean(&domain);

    // a usable gate that fails: exit 1, after the run, naming the expectation
    let out = support::run_dir("expect-gate-fail");
    let o = support::swarm_command()
        .args(["run", "--robots", "2", "--duration", "1", "--mode", "lockstep", "--no-record", "--domain", &domain])
        .args(["--expect", "robots==2,collisions==0,passed>2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let (code, err) = code_and_err(&o);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("1 expectation(s) failed: FAIL passed > 2"), "{err}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("ok   robots == 2") && stdout.contains("ok   collisions == 0"), "{stdout}");
    assert!(out.join("summary.json").is_file());
}

#[test]
fn the_exit_status_table_is_the_same_in_help_and_in_use_md() {
    let o = swarm(&["--help"]);
    let help = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success() && help.contains("Exit status:"), "{help}");
    let in_help: Vec<String> = help
        .split("Exit status:")
        .nth(1)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_whitespace().next().filter(|w| w.parse::<u8>().is_ok()).map(str::to_string))
        .collect();
    let doc = std::fs::read_to_string(support::repo().join("docs/USE.md")).unwrap();
    let table = doc.split("## Exit status").nth(1).expect("docs/USE.md has an `## Exit status` section");
    let in_doc: Vec<String> = table
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .filter_map(|l| l.split('|').nth(1).map(|c| c.trim().to_string()).filter(|c| c.parse::<u8>().is_ok()))
        .collect();
    assert_eq!(in_help, ["0", "1", "2", "3", "4", "130"]);
    assert_eq!(in_doc, in_help, "docs/USE.md's exit status table differs from `swarm --help`");
    assert!(help.contains("unusable `--expect` gate"), "{help}");
}

#[test]
fn after_a_signal_the_verdict_says_the_run_was_stopped() {
    let domain = support::domain("stopped");
    let out = support::run_dir("stopped");
    let mut run = support::swarm_command()
        .args(["run", "--robots", "2", "--duration", "120", "--no-record", "--domain", &domain, "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    support::wait_until_stepping(&out, &mut run);
    support::kill(run.id(), libc::SIGTERM);
    let o = run.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("The run was stopped by a signal after ") && text.contains("of the 120.0 s planned"),
        "{text}"
    );
    assert!(!text.contains("expected here") && !text.contains("by design"), "{text}");
    support::assert_clean(&domain);
}

#[test]
fn a_partial_scenario_and_its_run_are_named_after_its_file() {
    let dir = support::fresh_dir("partial-name");
    let file = dir.join("my-narrow.toml");
    std::fs::write(&file, "base = \"paper-sim\"\nrobots = 2\nduration_s = 1.0\n").unwrap();
    let shown = swarm(&["scenario", "show", file.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&shown.stdout);
    assert!(shown.status.success() && text.contains("name = \"my-narrow\""), "{text}");
    let domain = support::domain("partial-name");
    let o = support::swarm_command()
        .current_dir(&dir)
        .args(["run", file.to_str().unwrap(), "--mode", "lockstep", "--no-record", "--json", "--domain", &domain])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["scenario"], "my-narrow");
    let runs: Vec<String> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    assert!(runs[0].starts_with("my-narrow-robust-lockstep-"), "{runs:?}");
    // a name the file gives is kept
    std::fs::write(&file, "base = \"paper-sim\"\nname = \"chosen\"\n").unwrap();
    let shown = swarm(&["scenario", "show", file.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&shown.stdout).contains("name = \"chosen\""));
}
