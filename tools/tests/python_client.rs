//! The Python package `swarm-client` (`python/`): its generated layouts are the contract's, it
//! installs with `pip install ./python` into a venv under `target/`, its own tests and the
//! pytest examples (`examples/pytest/`, through its pytest plugin, two at a time with
//! pytest-xdist) pass, and the Python outside controller commands its robot every tick.

mod support;

use std::process::Command;

use support::repo;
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
    support::controller::brakes_robot_0("py-ctrl", "brake_controller: sent ", |domain| {
        let mut c = Command::new(&py);
        c.arg(repo().join("examples/python/brake_controller.py"))
            .args(["--domain", domain, "--robot", "0", "--wait", "120"])
            .env("PYTHONDONTWRITEBYTECODE", "1");
        c
    });
}
