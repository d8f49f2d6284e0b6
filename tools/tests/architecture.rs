//! The README's architecture pictures are generated from the code: `swarm architecture --check`
//! finds the committed Graphviz sources equal to what the code gives now, and the rendered SVGs
//! the README shows hold every crate of the workspace and every process.

use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tools/ sits in the workspace").to_path_buf()
}

/// The workspace's members, read from its Cargo.toml (not from the generator).
fn members() -> Vec<String> {
    let text = std::fs::read_to_string(workspace().join("Cargo.toml")).expect("workspace Cargo.toml");
    let doc: toml::Value = text.parse().expect("Cargo.toml parses");
    let dirs = doc["workspace"]["members"].as_array().expect("workspace members");
    dirs.iter()
        .map(|d| {
            let dir = d.as_str().expect("a member is a folder");
            let toml = std::fs::read_to_string(workspace().join(dir).join("Cargo.toml")).expect("member Cargo.toml");
            let pkg: toml::Value = toml.parse().expect("member Cargo.toml parses");
            pkg["package"]["name"].as_str().expect("package name").to_string()
        })
        .collect()
}

/// The node titles Graphviz wrote into an SVG (`<title>id</title>`).
fn svg_titles(file: &str) -> Vec<String> {
    let svg = std::fs::read_to_string(workspace().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    svg.split("<title>").skip(1).filter_map(|t| t.split("</title>").next()).map(|t| t.replace("&#45;", "-")).collect()
}

#[test]
fn the_picture_sources_are_what_the_code_gives() {
    let out = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["architecture", "--check", "--workspace"])
        .arg(workspace())
        .output()
        .expect("swarm runs");
    assert!(
        out.status.success(),
        "swarm architecture --check: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_crates_picture_shows_every_crate_of_the_workspace() {
    let titles = svg_titles("docs/architecture-crates.svg");
    let members = members();
    assert!(members.len() >= 12, "{members:?}");
    for m in &members {
        let id = m.replace('-', "_");
        assert!(
            titles.contains(&id),
            "crate {m} is missing from docs/architecture-crates.svg (run scripts/architecture.sh)"
        );
    }
}

#[test]
fn the_processes_picture_shows_every_process_including_the_bridge() {
    let titles = svg_titles("docs/architecture-processes.svg");
    for p in ["launcher", "world", "relative_sensor", "robot_agent", "recorder", "bridge", "agents"] {
        assert!(titles.iter().any(|t| t == p), "process {p} is missing from docs/architecture-processes.svg");
    }
}

/// Every tracked Rust source of the workspace, as (path, lines), from git.
fn sources() -> Vec<(String, usize)> {
    let out = Command::new("git").args(["ls-files", "*.rs"]).current_dir(workspace()).output().expect("git runs");
    assert!(out.status.success(), "git ls-files: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|p| std::fs::read_to_string(workspace().join(p)).ok().map(|t| (p.to_string(), t.lines().count())))
        .collect()
}

/// Test code: integration tests, `tests.rs` modules and test support.
fn is_test_file(path: &str) -> bool {
    path.contains("/tests/") || path.ends_with("/tests.rs") || path.ends_with("test_support.rs")
}

#[test]
fn no_source_file_is_over_600_lines() {
    let long: Vec<_> = sources().into_iter().filter(|(p, n)| *n > 600 && !is_test_file(p)).collect();
    assert!(long.is_empty(), "split these into modules (at most 600 lines each): {long:?}");
}

#[test]
fn every_process_main_is_under_40_lines() {
    let mains: Vec<_> = sources().into_iter().filter(|(p, _)| p.ends_with("src/main.rs")).collect();
    assert!(mains.len() >= 4, "{mains:?}");
    let long: Vec<_> = mains.into_iter().filter(|(_, n)| *n >= 40).collect();
    assert!(long.is_empty(), "a process main parses its arguments and calls its library: {long:?}");
}
