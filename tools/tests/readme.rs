//! The README's command blocks run as written. A fenced `sh` block of README.md is preceded by
//! either `<!-- runnable … -->` — this test runs it with bash from the repository root
//! (`set -euo pipefail`), in an iceoryx2 domain and run directory of its own, after the
//! marker's `replace "A" with "B"` substitutions (a shorter run; no `cargo build` from inside
//! `cargo test`, which built the binaries already) — or by `<!-- not run by
//! readme.rs: REASON -->`. A marker with `prints` names the `text` block after it: every label
//! of its summary lines (`  label   value`) must appear in what the block printed, so the
//! README's example output cannot drift from the program's.

mod support;

use std::path::Path;
use std::process::Command;

const RUNNABLE: &str = "<!-- runnable";
const NOT_RUN: &str = "<!-- not run by readme.rs:";

/// One `sh` block: its marker line and its command lines, and the `text` block after it.
struct Block {
    marker: String,
    script: String,
    printed: Option<String>,
}

fn blocks(readme: &str) -> Vec<Block> {
    let lines: Vec<&str> = readme.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim() != "```sh" {
            i += 1;
            continue;
        }
        let marker = lines[..i].iter().rev().find(|l| !l.trim().is_empty()).map(|l| l.trim().to_string());
        let end = (i + 1..lines.len()).find(|&k| lines[k].trim() == "```").expect("an unclosed sh block");
        let script = lines[i + 1..end].join("\n");
        let printed = (end + 1..lines.len()).find(|&k| lines[k].trim() == "```text").map(|s| {
            let e = (s + 1..lines.len()).find(|&k| lines[k].trim() == "```").expect("an unclosed text block");
            lines[s + 1..e].join("\n")
        });
        out.push(Block { marker: marker.unwrap_or_default(), script, printed });
        i = end + 1;
    }
    out
}

/// The `replace "A" with "B"` pairs of a marker.
fn replacements(marker: &str) -> Vec<(String, String)> {
    let quoted: Vec<&str> = marker.split('"').skip(1).step_by(2).collect();
    let words: Vec<&str> = marker.split('"').step_by(2).collect();
    assert!(quoted.len() % 2 == 0, "unbalanced quotes in {marker}");
    (0..quoted.len() / 2)
        .map(|k| {
            assert!(words[2 * k].trim_end().ends_with("replace") && words[2 * k + 1].trim() == "with", "{marker}");
            // (between pairs: a reason in parentheses, then `; replace`)
            (quoted[2 * k].to_string(), quoted[2 * k + 1].to_string())
        })
        .collect()
}

/// The labels of a printed summary: lines `  label   value` (two-space indent, a gap of two
/// or more spaces).
fn labels(printed: &str) -> Vec<String> {
    printed
        .lines()
        .filter(|l| l.starts_with("  ") && !l.starts_with("   "))
        .filter_map(|l| l.trim_start().split_once("  ").map(|(k, _)| k.trim().to_string()))
        .filter(|k| !k.is_empty())
        .collect()
}

#[test]
fn every_sh_block_of_the_readme_is_marked() {
    let readme = std::fs::read_to_string(support::repo().join("README.md")).unwrap();
    let b = blocks(&readme);
    assert!(!b.is_empty(), "the README has no sh block");
    for x in &b {
        assert!(
            x.marker.starts_with(RUNNABLE) || x.marker.starts_with(NOT_RUN),
            "an sh block of README.md is neither `{RUNNABLE} … -->` nor `{NOT_RUN} REASON -->`:\n{}",
            x.script
        );
    }
    assert!(b.iter().any(|x| x.marker.starts_with(RUNNABLE)), "no runnable block");
}

#[test]
fn the_readmes_runnable_blocks_run_and_print_what_it_shows() {
    let _ = support::bin_dir(); // the processes' binaries, built once
    let root = support::repo();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    for (k, b) in blocks(&readme).into_iter().enumerate().filter(|(_, b)| b.marker.starts_with(RUNNABLE)) {
        let tag = format!("readme-{k}");
        let (domain, dir) = (support::domain(&tag), support::run_dir(&tag));
        let mut script = b.script.clone();
        for (a, with) in replacements(&b.marker) {
            assert!(script.contains(&a), "block {k}: the marker replaces {a:?}, which it does not contain");
            script = script.replace(&a, &with);
        }
        let out = Command::new("bash")
            .args(["-c", &format!("set -euo pipefail\n{script}")])
            .current_dir(&root)
            .env("SWARM_DOMAIN", &domain)
            .env("RUN_DIR", &dir)
            .output()
            .expect("bash runs");
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "README block {k} failed ({}):\n{script}\n{text}", out.status);
        if b.marker.contains("prints") {
            let shown =
                b.printed.as_deref().unwrap_or_else(|| panic!("block {k} says `prints` but no text block follows"));
            let want = labels(shown);
            assert!(want.len() >= 5, "block {k}: too few labels in the printed example: {want:?}");
            let got: Vec<&str> = text.lines().map(str::trim_start).collect();
            let missing: Vec<_> = want.iter().filter(|l| !got.iter().any(|g| g.starts_with(l.as_str()))).collect();
            assert!(missing.is_empty(), "README block {k} shows lines the program does not print: {missing:?}\n{text}");
        }
        assert!(!Path::new(&root.join("runs")).join(dir.file_name().unwrap()).exists());
        support::assert_clean(&domain);
    }
}

#[test]
fn markers_parse() {
    assert_eq!(
        replacements(r#"<!-- runnable, prints; replace "swarm run" with "swarm run --duration 2" -->"#),
        vec![("swarm run".to_string(), "swarm run --duration 2".to_string())]
    );
    assert_eq!(
        replacements(r#"<!-- runnable; replace "a && " with "" (why); replace "b" with "c" -->"#),
        vec![("a && ".to_string(), String::new()), ("b".to_string(), "c".to_string())]
    );
    assert_eq!(
        labels("x\n  simulated           33.000 s\n  passed              0/6\n   deeper  x\n"),
        ["simulated", "passed"]
    );
}
