//! A controller of one's own as the agent (`examples/my_controller/`, `swarm run --agent-bin`),
//! and the `--expect` gate as JUnit XML (`swarm run --junit`). Real processes, one domain each.

mod support;

use std::path::PathBuf;
use std::process::Command;

use support::{assert_clean, NO_STOP};
use swarm_runtime::model::scenario::{AgentSpec, ControllerKind, Scenario};
use swarm_runtime::model::Stepping;

/// The template's agent binary, built with the test's profile.
fn my_controller_bin() -> PathBuf {
    let dir = support::bin_dir();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--bins", "-p", "swarm-my-controller"]);
    if dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    assert!(cmd.status().expect("cargo build runs").success(), "building examples/my_controller failed");
    let bin = dir.join("my_controller");
    assert!(bin.is_file(), "{} missing after the build", bin.display());
    bin
}

#[test]
fn the_templates_copy_of_original_gives_the_built_in_digest_in_lockstep() {
    let mut sc = Scenario::paper_sim();
    sc.controller.kind = ControllerKind::Original;
    sc.duration_s = 6.0;
    let (reference, _) = swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap();
    sc.agent = AgentSpec { bin: Some(my_controller_bin().to_string_lossy().into_owned()) };
    let prep = sc.prepare().unwrap();
    let o = support::quiet_opts(Stepping::Lockstep, "my-ctrl");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap();
    assert_eq!(
        out.summary.trajectory_digest, reference.trajectory_digest,
        "my_controller's run differs from swarm sim's"
    );
    assert!(out.input_report.is_empty(), "{:?}", out.input_report);
    // every robot ran the template's binary (its law names itself in the agent's log), with the
    // built-in agent's statistics
    for i in 0..sc.robots {
        let log = std::fs::read_to_string(out.run_dir.join("logs").join(format!("robot_agent-{i}.log"))).unwrap();
        assert!(log.contains("control law `my_controller`"), "robot {i}: {log}");
        let a = support::child_stats(&out.run_dir, &format!("robot_agent-{i}"));
        assert!(a["published"].as_f64().unwrap() > 200.0, "{a}");
    }
    // and the built-in agent names its own law
    let builtin = swarm_launch::run(
        &Scenario { agent: AgentSpec::default(), ..sc.clone() }.prepare().unwrap(),
        &support::quiet_opts(Stepping::Lockstep, "builtin-ctrl"),
        &NO_STOP,
    )
    .unwrap();
    let log = std::fs::read_to_string(builtin.run_dir.join("logs").join("robot_agent-0.log")).unwrap();
    assert!(log.contains("control law `original`"), "{log}");
    assert_eq!(builtin.summary.trajectory_digest, reference.trajectory_digest);
    assert_clean(&o.domain);
}

#[test]
fn a_missing_agent_binary_is_refused_before_anything_starts() {
    let domain = support::domain("no-agent-bin");
    let out = support::swarm(&[
        "run",
        "--mode",
        "lockstep",
        "--domain",
        &domain,
        "--no-record",
        "--out",
        support::run_dir("no-agent-bin").to_str().unwrap(),
        "--agent-bin",
        "/nonexistent/my_controller",
    ]);
    assert!(!out.status.success());
    let err = support::stderr(&out);
    assert!(err.contains("agent binary /nonexistent/my_controller not found"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_clean(&domain);
}

#[test]
fn junit_has_one_testcase_per_expectation_and_fails_the_failed_one() {
    let domain = support::domain("junit");
    let file = support::temp_file("junit.xml");
    let run_dir = support::run_dir("junit");
    let out = support::swarm(&[
        "run",
        "--mode",
        "lockstep",
        "--duration",
        "1",
        "--domain",
        &domain,
        "--no-record",
        "--out",
        run_dir.to_str().unwrap(),
        "--expect",
        "collisions==0,passed==6,faults.agent_deaths==0",
        "--junit",
        file.to_str().unwrap(),
    ]);
    assert!(!out.status.success(), "passed==6 cannot hold after 1 s");
    let xml = std::fs::read_to_string(&file).unwrap();
    assert!(xml.contains("<testsuite name=\"swarm.paper-sim\" tests=\"3\" failures=\"1\""), "{xml}");
    assert_eq!(xml.matches("<testcase ").count(), 3, "{xml}");
    assert!(xml.contains("name=\"collisions == 0\"><system-out>is 0</system-out>"), "{xml}");
    assert!(xml.contains("name=\"passed == 6\"><failure message=\"passed is 0, expected == 6\""), "{xml}");
    assert!(xml.contains("name=\"faults.agent_deaths == 0\"><system-out>"), "{xml}");
    // --junit without --expect is refused (nothing to report)
    let out = support::swarm(&["run", "--junit", file.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(support::stderr(&out).contains("--expect"), "{}", support::stderr(&out));
    assert_clean(&domain);
}
