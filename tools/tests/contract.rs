//! The published contract equals the Rust types: the committed C header, Python module and
//! document tables are the generator's output, and gcc's and Python ctypes' sizes, alignments
//! and offsets of every field equal Rust's `size_of` / `align_of` / `offset_of!`.

mod support;

use std::process::Command;

use support::{fresh_dir, repo, require_tool};
use swarm_runtime::wire::contract;

/// The generated Python module (the swarm_client package's `msgs`).
const PY_MODULE: &str = "python/swarm_client/msgs.py";

#[test]
fn committed_files_are_the_generators_output() {
    let h = std::fs::read_to_string(repo().join("contract/swarm_msgs.h")).unwrap();
    assert!(
        h == contract::c_header(),
        "contract/swarm_msgs.h is stale: run `swarm contract --c > contract/swarm_msgs.h`"
    );
    let py = std::fs::read_to_string(repo().join(PY_MODULE)).unwrap();
    assert!(py == contract::python_module(), "{PY_MODULE} is stale: run `swarm contract --python > {PY_MODULE}`");
    let doc = std::fs::read_to_string(repo().join("docs/CONTRACT.md")).unwrap();
    let (_, rest) = doc.split_once(contract::MARKDOWN_BEGIN).expect("docs/CONTRACT.md has the BEGIN marker");
    let (block, _) = rest.split_once(contract::MARKDOWN_END).expect("docs/CONTRACT.md has the END marker");
    assert!(
        block.trim() == contract::markdown().trim(),
        "the tables of docs/CONTRACT.md are stale: replace them with `swarm contract --markdown`"
    );
}

fn lines(out: std::process::Output, what: &str) -> Vec<String> {
    assert!(
        out.status.success(),
        "{what} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().lines().map(str::to_string).collect()
}

#[test]
fn gcc_sees_the_rust_layout() {
    require_tool("gcc");
    let dir = fresh_dir("c");
    std::fs::write(dir.join("probe.c"), contract::c_layout_probe()).unwrap();
    let exe = dir.join("probe");
    // -Werror: the header's own static_asserts and declarations must be clean C11
    let out = Command::new("gcc")
        .args(["-std=c11", "-Wall", "-Wextra", "-pedantic", "-Werror", "-I"])
        .arg(repo().join("contract"))
        .arg(dir.join("probe.c"))
        .arg("-o")
        .arg(&exe)
        .output()
        .expect("gcc runs");
    assert!(out.status.success(), "gcc failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let got = lines(Command::new(&exe).output().unwrap(), "the C probe");
    assert_eq!(got, contract::expected_layout_lines());
    // and the header also compiles as C++ (IOX2_TYPE_NAME members, static_assert keyword)
    let cxx = Command::new("g++")
        .args(["-std=c++17", "-Wall", "-Werror", "-fsyntax-only", "-x", "c++", "-I"])
        .arg(repo().join("contract"))
        .arg("-")
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn();
    if let Ok(mut child) = cxx {
        use std::io::Write;
        child
            .stdin
            .take()
            .unwrap()
            .write_all(b"#include \"swarm_msgs.h\"\n#include <cstring>\nstatic_assert(sizeof(SwarmTruth) > 0, \"\");\nint main() { return std::strcmp(SwarmNeighbors::IOX2_TYPE_NAME, \"swarm::Neighbors\"); }\n")
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "g++ failed:\n{}", String::from_utf8_lossy(&out.stderr));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn python_ctypes_sees_the_rust_layout() {
    require_tool("python3");
    let dir = fresh_dir("py");
    std::fs::write(dir.join("probe.py"), contract::python_layout_probe("msgs")).unwrap();
    // the module alone, from its directory (the package around it needs PyPI's iceoryx2)
    let module_dir = repo().join("python/swarm_client");
    let out = Command::new("python3")
        .arg(dir.join("probe.py"))
        .env("PYTHONPATH", &module_dir)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("python3 runs");
    assert_eq!(lines(out, "the Python probe"), contract::expected_layout_lines());
    // the module's own check agrees, and its type names are the Rust ones
    let out = Command::new("python3")
        .args(["-c", "import msgs as m; m.check_layout(); print(m.Truth.type_name(), m.Neighbors.type_name(), m.Odometry.type_name(), m.Command.type_name())"])
        .env("PYTHONPATH", &module_dir)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .unwrap();
    assert_eq!(
        lines(out, "check_layout"),
        vec!["swarm::Truth swarm::Neighbors swarm::Odometry swarm::Command".to_string()]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_layout_lines_come_from_the_rust_types() {
    use core::mem::{offset_of, size_of};
    use swarm_runtime::wire::msg::*;
    let l = contract::expected_layout_lines();
    assert!(l.contains(&format!("Truth {} 8", size_of::<Truth>())));
    assert!(l.contains(&format!("Neighbors.rel {} {}", offset_of!(Neighbors, rel), 32 * NEIGHBOR_CAPACITY)));
    assert!(l.contains(&format!("Command.flags {} 4", offset_of!(Command, flags))));
    assert_eq!(l.len(), contract::payloads().iter().map(|p| 1 + p.fields.len()).sum::<usize>());
}

#[test]
fn the_run_information_is_part_of_the_contract() {
    // swarm/run/info: payload, service name and QoS in every generated form, and in the layout
    // lines the bridges' contract hash is computed from
    let h = contract::c_header();
    assert!(h.contains("#define SWARM_RUN_INFO_SERVICE \"swarm/run/info\""), "{h}");
    assert!(h.contains("typedef struct SwarmRunInfo") && h.contains("IOX2_TYPE_NAME = \"swarm::RunInfo\""), "{h}");
    assert!(h.contains("SWARM_RUN_INFO_QOS_HISTORY_SIZE 1u"), "{h}");
    let py = contract::python_module();
    assert!(py.contains("RUN_INFO_SERVICE = \"swarm/run/info\"") && py.contains("class RunInfo(ctypes.Structure)"));
    assert!(py.contains("RUN_INFO_QOS = dict("), "{py}");
    let lines = contract::expected_layout_lines();
    for l in ["RunInfo 80 8", "RunInfo.t0_ns 32 8", "RunInfo.r_d 64 8", "RunInfo.mode 76 4"] {
        assert!(lines.iter().any(|x| x == l), "{l} not in {lines:?}");
    }
    assert!(contract::constants().iter().any(|c| c.0 == "RUN_MODE_LOCKSTEP" && c.1 == 1));
}
