//! The ROS 2 test nodes (`tools/tests/ros2/*.py`): Eclipse Cyclone DDS from Python (PyPI
//! `cyclonedds`, the tests' venv `target/py-ros2`), started and awaited one way.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};

/// `tools/tests/ros2/<name>`.
pub fn script(name: &str) -> PathBuf {
    super::repo().join("tools/tests/ros2").join(name)
}

/// Starts the node `tools/tests/ros2/<name>` with `args` (stdout and stderr piped) and returns
/// it once it printed `ready` (its readers and writers exist).
pub fn node<S: AsRef<std::ffi::OsStr>>(name: &str, args: &[S]) -> Child {
    let mut c = Command::new(super::python_with_ros2_peer())
        .arg(script(name))
        .args(args)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("the Python node {name} does not start: {e}"));
    let line = line_of(&mut c);
    if line != "ready" {
        let _ = c.kill();
        panic!("the Python node {name} did not start (it said {line:?}):\n{}", stderr_of(&mut c));
    }
    c
}

/// The node's next line on stdout, read byte by byte (nothing of the lines after it is taken
/// from the pipe, so a later call gets the next one).
pub fn line_of(c: &mut Child) -> String {
    let out: &mut ChildStdout = c.stdout.as_mut().expect("the node's stdout is piped");
    let mut line = Vec::new();
    let mut b = [0u8];
    while out.read(&mut b).is_ok_and(|n| n == 1) && b[0] != b'\n' {
        line.push(b[0]);
    }
    String::from_utf8_lossy(&line).trim().to_string()
}

/// What the node wrote on stderr (read to its end: call it once the node ended or was killed).
pub fn stderr_of(c: &mut Child) -> String {
    let mut s = String::new();
    if let Some(e) = c.stderr.as_mut() {
        let _ = e.read_to_string(&mut s);
    }
    s
}
