//! libswarm from outside, as a C or C++ author uses it: installed by `scripts/install-c`, the
//! C++ example sensor and controller built with cmake (`find_package(Swarm CONFIG)`), the C example controller
//! with gcc and pkg-config, each run against a lock-step run. Real processes, one domain each.

mod support;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

use support::{assert_clean, NO_STOP};
use swarm_launch::RunOptions;
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::model::Stepping;

fn run_ok(cmd: &mut Command, what: &str) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what} does not start: {e}"));
    assert!(
        out.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// libswarm built with the test's profile and installed by `scripts/install-c` into a prefix of
/// this test process (made once).
fn prefix() -> PathBuf {
    static PREFIX: OnceLock<PathBuf> = OnceLock::new();
    PREFIX
        .get_or_init(|| {
            for tool in ["cmake", "g++", "gcc", "pkg-config"] {
                support::require_tool(tool);
            }
            let target = support::bin_dir();
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut build = Command::new(cargo);
            build.args(["build", "--lib", "-p", "swarm-c"]);
            if target.file_name().is_some_and(|n| n == "release") {
                build.arg("--release");
            }
            run_ok(&mut build, "building libswarm");
            let prefix = support::temp_dir("c-prefix");
            run_ok(
                Command::new(support::repo().join("scripts/install-c")).arg(&prefix).arg(&target),
                "scripts/install-c",
            );
            for f in ["lib/libswarm.so", "lib/libswarm.a", "include/swarm/swarm.h", "include/swarm/swarm_msgs.h"] {
                assert!(prefix.join(f).is_file(), "{f} not installed");
            }
            prefix
        })
        .clone()
}

/// A C++ example (`examples/cpp/<dir>/`), configured and built by cmake against the installed
/// package; its executable `exe`.
fn cmake_build(dir: &str, exe: &str) -> PathBuf {
    let build = support::temp_dir(&format!("cpp-{dir}-build"));
    let src = support::repo().join("examples/cpp").join(dir);
    run_ok(
        Command::new("cmake")
            .arg("-S")
            .arg(&src)
            .arg("-B")
            .arg(&build)
            .arg(format!("-DCMAKE_PREFIX_PATH={}", prefix().display()))
            .arg("-DCMAKE_BUILD_TYPE=Release"),
        "cmake (configure)",
    );
    run_ok(Command::new("cmake").arg("--build").arg(&build), "cmake --build");
    build.join(exe)
}

/// The C++ example sensor.
fn cpp_sensor() -> PathBuf {
    cmake_build("sensor", "neighbor_sensor")
}

/// The C example controller, compiled by gcc with `pkg-config --cflags --libs swarm`.
fn c_controller() -> PathBuf {
    let p = prefix();
    let pc = p.join("lib/pkgconfig");
    let flags =
        Command::new("pkg-config").args(["--cflags", "--libs", "swarm"]).env("PKG_CONFIG_PATH", &pc).output().unwrap();
    assert!(flags.status.success(), "pkg-config: {}", String::from_utf8_lossy(&flags.stderr));
    let flags = String::from_utf8(flags.stdout).unwrap();
    let out = support::temp_dir("c-controller").join("brake_controller");
    run_ok(
        Command::new("gcc")
            .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-O2"])
            .arg(support::repo().join("examples/c/brake_controller.c"))
            .args(flags.split_whitespace())
            .arg(format!("-Wl,-rpath,{}", p.join("lib").display()))
            .arg("-o")
            .arg(&out),
        "gcc brake_controller.c",
    );
    out
}

fn opts(tag: &str) -> RunOptions {
    RunOptions { external_timeout: Duration::from_secs(60), record: false, ..support::opts(Stepping::Lockstep, tag) }
}

fn finish(mut child: std::process::Child, what: &str) -> String {
    let st = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(st.success(), "{what} failed ({st}): {err}");
    err
}

#[test]
fn the_cpp_sensor_built_with_cmake_gives_the_simulations_digest_in_lockstep() {
    let sensor = cpp_sensor();
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 8.0;
    sc.timing.lockstep_input_timeout_s = 60.0; // a loaded machine must not decide the result
    let (reference, _) = swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap();
    sc.set_source(RobotTopic::Neighbors, 0, Source::External);
    let prep = sc.prepare().unwrap();
    let o = opts("cpp-sensor");
    // the sensor first: it creates its publisher, then waits for the run
    let child = Command::new(&sensor)
        .args(["--domain", &o.domain, "--robot", "0", "--wait", "120"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap();
    let err = finish(child, "the C++ sensor");
    assert_eq!(
        out.summary.trajectory_digest, reference.trajectory_digest,
        "the C++-sensed run differs from swarm sim's: {err}"
    );
    assert!(out.input_report.is_empty(), "{:?}", out.input_report);
    let a0 = support::child_stats(&out.run_dir, "robot_agent-0");
    assert_eq!(a0["node"]["neighbors"]["rejected"], 0.0, "{a0}");
    assert_eq!(a0["node"]["fallback_brake_ticks"], 0.0, "{a0}");
    assert!(err.contains("lockstep") && err.contains("published 4"), "{err}"); // 400 ticks in 8 s
    assert_clean(&o.domain);
}

#[test]
fn the_c_controller_built_with_pkg_config_commands_its_robot_every_tick() {
    let controller = c_controller();
    support::controller::brakes_robot_0("c-ctrl", "brake_controller: sent ", |domain| {
        let mut c = Command::new(&controller);
        c.args([domain, "0"]);
        c
    });
}

#[test]
fn the_cpp_controller_built_with_cmake_commands_its_robot_every_tick() {
    let controller = cmake_build("controller", "brake_controller");
    support::controller::brakes_robot_0("cpp-ctrl", "brake_controller (C++): sent ", |domain| {
        let mut c = Command::new(&controller);
        c.args(["--domain", domain, "--robot", "0", "--wait", "120"]);
        c
    });
}
