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
