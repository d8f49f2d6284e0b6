//! `swarm architecture [--check]` (for developers): writes the Graphviz sources of the README's
//! architecture pictures from the code, `docs/architecture-crates.dot` and
//! `docs/architecture-processes.dot` (`scripts/architecture.sh` renders them to SVG).
//!
//! - Crates: the workspace's packages as `cargo metadata` gives them (folder, description,
//!   binaries, the public modules of `src/lib.rs`) and their dependencies on each other.
//! - Processes: every binary of the workspace and every `swarm` sub-command the launchers spawn,
//!   described by their `--help` text, with the services of [`swarm_runtime::ipc::services`]
//!   each one publishes or subscribes ([`FLOWS`]).
//!
//! `--check` writes nothing and fails when a committed `.dot` differs from what the code gives
//! now (the test `tools/tests/architecture.rs` runs it).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context};
use clap::{Args, CommandFactory};
use serde_json::Value;
use swarm_runtime::ipc::services;

#[derive(Args)]
pub struct ArchitectureArgs {
    /// Write nothing; fail if a committed picture source is not what the code gives now.
    #[arg(long)]
    pub check: bool,
    /// The workspace (default: the nearest folder up from here with a workspace Cargo.toml).
    #[arg(long, value_name = "DIR")]
    pub workspace: Option<PathBuf>,
}

/// A workspace package, as the picture shows it.
struct Crate {
    name: String,
    dir: String,
    description: String,
    bins: Vec<String>,
    modules: Vec<String>,
    /// Workspace packages it depends on (normal dependencies).
    uses: Vec<String>,
}

pub fn run(a: ArchitectureArgs) -> anyhow::Result<()> {
    let root = match a.workspace {
        Some(d) => d,
        None => find_workspace(&std::env::current_dir()?)?,
    };
    let crates = workspace_crates(&root)?;
    let files =
        [("docs/architecture-crates.dot", crates_dot(&crates)), ("docs/architecture-processes.dot", processes_dot())];
    let mut stale = Vec::new();
    for (rel, text) in &files {
        let path = root.join(rel);
        let now = std::fs::read_to_string(&path).unwrap_or_default();
        if a.check {
            if now != *text {
                stale.push(*rel);
            }
        } else if now != *text {
            std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
            println!("wrote {rel}");
        }
    }
    if !stale.is_empty() {
        bail!(
            "{} not what the code gives now: run `swarm architecture` and `scripts/architecture.sh`, then commit",
            stale.join(" and ")
        );
    }
    Ok(())
}

fn find_workspace(from: &Path) -> anyhow::Result<PathBuf> {
    for dir in from.ancestors() {
        let toml = dir.join("Cargo.toml");
        if std::fs::read_to_string(&toml).is_ok_and(|t| t.contains("[workspace]")) {
            return Ok(dir.to_path_buf());
        }
    }
    bail!("no workspace Cargo.toml in {} or above it; name the workspace with --workspace", from.display())
}

/// The workspace's packages from `cargo metadata --no-deps` (offline), sorted by folder.
fn workspace_crates(root: &Path) -> anyhow::Result<Vec<Crate>> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(&cargo)
        .args(["metadata", "--no-deps", "--format-version", "1", "--offline", "--manifest-path"])
        .arg(root.join("Cargo.toml"))
        .output()
        .with_context(|| format!("cannot run {} metadata (is cargo installed?)", cargo.to_string_lossy()))?;
    if !out.status.success() {
        bail!("cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr).trim());
    }
    let meta: Value = serde_json::from_slice(&out.stdout).context("cargo metadata printed no JSON")?;
    let packages = meta["packages"].as_array().context("cargo metadata has no packages")?;
    let names: Vec<&str> = packages.iter().filter_map(|p| p["name"].as_str()).collect();
    let mut crates = Vec::new();
    for p in packages {
        let manifest = PathBuf::from(p["manifest_path"].as_str().unwrap_or_default());
        let dir = manifest.parent().unwrap_or(root);
        let rel = dir.strip_prefix(root).unwrap_or(dir).to_string_lossy().into_owned();
        let strs = |v: &Value, f: &dyn Fn(&Value) -> Option<String>| -> Vec<String> {
            v.as_array().map(|a| a.iter().filter_map(f).collect()).unwrap_or_default()
        };
        let bins = strs(&p["targets"], &|t| {
            let is_bin = t["kind"].as_array().is_some_and(|k| k.iter().any(|k| k == "bin"));
            is_bin.then(|| t["name"].as_str().unwrap_or_default().to_string())
        });
        let mut uses = strs(&p["dependencies"], &|d| {
            let name = d["name"].as_str()?;
            (d["kind"].is_null() && names.contains(&name)).then(|| name.to_string())
        });
        uses.sort();
        crates.push(Crate {
            name: p["name"].as_str().unwrap_or_default().to_string(),
            dir: rel,
            description: p["description"].as_str().unwrap_or_default().to_string(),
            bins,
            modules: public_modules(&dir.join("src/lib.rs")),
            uses,
        });
    }
    crates.sort_by(|a, b| a.dir.cmp(&b.dir));
    Ok(crates)
}

/// The `pub mod NAME;` lines of a library root (none without one).
fn public_modules(lib: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(lib).unwrap_or_default();
    text.lines().filter_map(|l| l.trim().strip_prefix("pub mod ")?.strip_suffix(';').map(str::to_string)).collect()
}

/// Escapes text for a Graphviz HTML-like label.
fn html(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// `text` broken into lines of about `width` characters, joined by `<br/>`.
fn wrap(text: &str, width: usize) -> String {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines.last_mut().expect("one line at least");
        if !last.is_empty() && last.len() + word.len() > width {
            lines.push(String::new());
        }
        let last = lines.last_mut().expect("one line at least");
        if !last.is_empty() {
            last.push(' ');
        }
        last.push_str(&html(word));
    }
    lines.join("<br/>")
}

fn node_id(name: &str) -> String {
    name.replace('-', "_")
}

const HEADER: &str =
    "// Generated by `swarm architecture` from the code; do not edit. Render with scripts/architecture.sh.\n";

/// The start of a generated graph `name`: its graph attributes with a caption at the bottom,
/// and the default node and edge attributes.
fn graph_head(name: &str, graph: &str, caption: &str, node: &str, edge: &str) -> String {
    format!(
        "{HEADER}digraph {name} {{\n  graph [{graph}, fontname=\"DejaVu Sans\", fontsize=11,\n         label=\"{caption}\", labelloc=b, labeljust=c];\n  node  [{node}];\n  edge  [{edge}];\n"
    )
}

fn crates_dot(crates: &[Crate]) -> String {
    let mut s = graph_head(
        "crates",
        "rankdir=BT, ranksep=0.5, nodesep=0.3",
        "the workspace's crates (cargo metadata)   orange: has process binaries   blue: library only   arrow: depends on",
        "shape=plaintext, fontname=\"DejaVu Sans\", fontsize=10",
        "color=\"#555555\", arrowsize=0.7",
    );
    for c in crates {
        let colour = if c.bins.is_empty() { "#d8e8f8" } else { "#f8e0c8" };
        let _ = write!(
            s,
            "  {} [tooltip=\"{}\", label=<<table border=\"0\" cellborder=\"1\" cellspacing=\"0\" cellpadding=\"4\">\
             <tr><td bgcolor=\"#eeeeee\"><b>{}/</b> — {}</td></tr><tr><td bgcolor=\"{colour}\">{}</td></tr>",
            node_id(&c.name),
            c.name,
            html(&c.dir),
            html(&c.name),
            wrap(&c.description, 44)
        );
        if !c.bins.is_empty() {
            let _ = write!(s, "<tr><td bgcolor=\"{colour}\">binaries: <b>{}</b></td></tr>", html(&c.bins.join(", ")));
        }
        if !c.modules.is_empty() {
            let _ = write!(s, "<tr><td bgcolor=\"#f4f4f4\">{}</td></tr>", wrap(&c.modules.join(" · "), 44));
        }
        s += "</table>>];\n";
    }
    for c in crates {
        for u in &c.uses {
            let _ = writeln!(s, "  {} -> {};", node_id(&c.name), node_id(u));
        }
    }
    s += "}\n";
    s
}

/// Who publishes (`true`) or subscribes (`false`) which service, by process id of
/// [`processes_dot`] and service id ([`service_names`]).
pub const FLOWS: &[(&str, &str, bool)] = &[
    ("world", "truth", true),
    ("world", "odometry", true),
    ("world", "command", false),
    ("relative_sensor", "truth", false),
    ("relative_sensor", "neighbors", true),
    ("robot_agent", "odometry", false),
    ("robot_agent", "neighbors", false),
    ("robot_agent", "command", true),
    ("recorder", "truth", false),
    ("recorder", "odometry", false),
    ("recorder", "neighbors", false),
    ("recorder", "command", false),
    ("recorder", "progress", true),
    ("world", "progress", false),
    ("bridge", "odometry", false),
    ("bridge", "neighbors", false),
    ("bridge", "command", true),
    ("launcher", "run_info", true),
];

/// The services, by id: their names from [`swarm_runtime::ipc::services`] (robot 0's shown as
/// `{i}`).
fn service_names() -> Vec<(&'static str, String)> {
    macro_rules! name {
        ($n:expr) => {
            $n.map(|n| n.as_str().replace("/0/", "/{i}/")).unwrap_or_default()
        };
    }
    vec![
        ("truth", name!(services::truth_service())),
        ("odometry", name!(services::odometry_service(0))),
        ("neighbors", name!(services::neighbors_service(0))),
        ("command", name!(services::command_service(0))),
        ("progress", name!(services::recorder_progress_service())),
        ("run_info", name!(services::run_info_service())),
    ]
}

/// The first line of a `swarm` sub-command's help.
fn about(sub: &str) -> String {
    let cmd = super::command::Cli::command();
    cmd.find_subcommand(sub).and_then(|c| c.get_about()).map(|a| a.to_string()).unwrap_or_default()
}

fn processes_dot() -> String {
    let procs = [
        ("launcher", "swarm run (launcher)", about("run"), "#eeeeee"),
        ("world", "world", "plant and drift at the physics step (1 ms); task Plant".to_string(), "#d8e8f8"),
        ("relative_sensor", "relative_sensor", "neighbours' relative states; task Sensor".to_string(), "#d8e8f8"),
        (
            "robot_agent",
            "robot_agent --robot i (× M)",
            "controller u1…u5 at the control period (20 ms); task Agent".to_string(),
            "#d8e8f8",
        ),
        ("recorder", "recorder (swarm record)", about("record"), "#e8f4e0"),
        ("bridge", "bridge (swarm bridge, split runs)", about("bridge"), "#f8e0c8"),
        ("agents", "swarm agents (agents host)", about("agents"), "#eeeeee"),
    ];
    let mut s = graph_head(
        "processes",
        "rankdir=TB, nodesep=0.3, ranksep=0.45",
        "boxes: processes   ovals: iceoryx2 services   solid: publish → subscribe   red dashed: launcher control channel (typed frames on stdin/stdout)   blue dashed: Zenoh between hosts",
        "shape=box, style=\"rounded,filled\", fontname=\"DejaVu Sans\", fontsize=10",
        "color=\"#444444\", fontname=\"DejaVu Sans\", fontsize=9",
    );
    for (id, title, what, colour) in &procs {
        let _ = writeln!(s, "  {id} [fillcolor=\"{colour}\", label=<<b>{}</b><br/>{}>];", html(title), wrap(what, 48));
    }
    s += "  node  [shape=ellipse, style=filled, fillcolor=\"#fff4cc\", fontname=\"DejaVu Sans Mono\", fontsize=10];\n";
    for (id, name) in service_names() {
        let _ = writeln!(s, "  svc_{id} [label=\"{name}\"];");
    }
    for (p, svc, publishes) in FLOWS {
        match publishes {
            true => writeln!(s, "  {p} -> svc_{svc};"),
            false => writeln!(s, "  svc_{svc} -> {p};"),
        }
        .expect("writing to a String");
    }
    for child in ["world", "relative_sensor", "robot_agent", "recorder", "bridge"] {
        let _ = writeln!(s, "  launcher -> {child} [style=dashed, color=\"#c03030\", arrowhead=none];");
    }
    s += "  agents -> robot_agent [style=dashed, color=\"#c03030\", arrowhead=none, label=\"remote robots\"];\n";
    s += "  bridge -> agents [style=dashed, color=\"#2a6ab0\", dir=both, label=\"Zenoh: odometry, neighbours,\\ncommands, hello, start, stop\"];\n";
    s += "}\n";
    s
}
