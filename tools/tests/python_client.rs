//! The Python package `swarm-client` (`python/`): its generated layouts are the contract's, it
//! installs with `pip install ./python` into a venv under `target/`, its own tests and the
//! pytest examples (`examples/pytest/`, through its pytest plugin, two at a time with
//! pytest-xdist) pass, and the Python outside controller commands its robot every tick.

mod support;

use std::process::{Command, Stdio};
use std::time::Duration;

use support::{assert_clean, repo, NO_STOP};
use swarm_launch::RunOptions;
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::model::Stepping;
use swarm_runtime::wire::contract;

/// (That the module is the generator's output: tools/tests/contract.rs.)
#[test]
fn the_package_sees_the_rust_layout() {
    // this interpreter's ctypes sees the Rust layout through the installed package
    let dir = support::fresh_dir("py-client-probe");
    std::fs::write(dir.join("probe.py"), contract::python_layout_probe("swarm_client.msgs")).unwrap();
    let out = Command::new(support::python_with_swarm_client())
        .arg(dir.join("probe.py"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<String> = String::from_utf8(out.stdout).unwrap().lines().map(str::to_string).collect();
    assert_eq!(lines, contract::expected_layout_lines());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_packages_tests_and_the_pytest_examples_pass_two_at_a_time() {
    let py = support::python_with_swarm_client();
    let swarm = support::swarm_command().get_program().to_owned(); // builds world & co. first
    let dir = support::fresh_dir("pytest");
    let junit = dir.join("junit.xml");
    let out = Command::new(&py)
        .args(["-m", "pytest", "-n", "2", "-p", "no:cacheprovider", "-q", "-rs"])
        .arg(format!("--junitxml={}", junit.display()))
        .arg(format!("--basetemp={}", dir.join("tmp").display()))
        .arg(repo().join("python/tests"))
        .arg(repo().join("examples/pytest"))
        .env("SWARM_BIN", &swarm)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .current_dir(&dir)
        .output()
        .expect("pytest runs");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "pytest failed:\n{text}");
    assert!(!text.contains("skipped"), "no test may be skipped here:\n{text}");
    // JUnit XML comes from pytest, with the measured p99 as a property
    let xml = std::fs::read_to_string(&junit).unwrap();
    for name in [
        "test_robot_0_brakes_at_the_third_tick_of_a_dropout",
        "test_the_python_sensor_gives_swarm_sims_digest",
        "test_end_to_end_p99_is_under_the_bound",
    ] {
        assert!(xml.contains(name), "{name} not in {xml}");
    }
    assert!(xml.contains("name=\"end_to_end_p99_us\""), "{xml}");
    assert!(!xml.contains("<failure"), "{xml}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_python_controller_commands_its_robot_every_tick() {
    let py = support::python_with_swarm_client();
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 4.0;
    sc.noise.enabled = false; // exact odometry: braking from rest keeps robot 0 where it is
    sc.timing.lockstep_input_timeout_s = 60.0;
    sc.set_source(RobotTopic::Command, 0, Source::External);
    let prep = sc.prepare().unwrap();
    let o = RunOptions {
        external_timeout: Duration::from_secs(60),
        record: false,
        ..support::opts(Stepping::Lockstep, "py-ctrl")
    };
    let mut child = Command::new(&py)
        .arg(repo().join("examples/python/brake_controller.py"))
        .args(["--domain", &o.domain, "--robot", "0", "--wait", "120"])
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = swarm_launch::run(&prep, &o, &NO_STOP);
    let st = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    let out = out.unwrap_or_else(|e| panic!("{e}\ncontroller: {err}"));
    assert!(st.success(), "the Python controller failed: {err}");
    // it answered every tick of the run (200 in 4 s; lock-step, the world waited for each)
    let sent: u64 = err
        .lines()
        .find_map(|l| l.strip_prefix("brake_controller: sent "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{err}"));
    assert!(sent >= 199, "{sent}: {err}");
    assert_eq!(out.faults.commands_rejected, 0, "{:?}", out.input_report);
    assert!(out.input_report.is_empty(), "{:?}", out.input_report);
    // robot 0 stayed where it started (the world applied the brake commands) while the
    // others, on their built-in agents, went on
    let p = &out.summary.progress;
    assert!(p[0].progress_m.abs() < 1e-9, "{p:?}");
    assert!(p[1..].iter().all(|r| r.progress_m > 0.3), "{p:?}");
    assert_clean(&o.domain);
}
