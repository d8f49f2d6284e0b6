//! Domains: one isolated iceoryx2 instance per run (own shm prefix and own root directory).

use std::io;
use std::path::{Path as StdPath, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use super::error::{IpcError, IpcErrorKind};

pub use crate::wire::topics::{DEFAULT_DOMAIN, DOMAIN_ROOT_BASE, MAX_DOMAIN_LEN};

/// Where POSIX shared memory objects appear on Linux.
pub const SHM_DIR: &str = "/dev/shm/";

/// Checks a domain name: 1..=32 characters out of ASCII letters, digits, `-` and `_`, not
/// starting with `-`.
pub fn validate_domain(domain: &str) -> Result<(), IpcError> {
    let bad = |why: String| {
        Err(IpcError::new(IpcErrorKind::InvalidDomain, format!("validating domain name {domain:?}")).detail(why))
    };
    if domain.is_empty() {
        return bad("the name is empty (use 1 to 32 characters: ASCII letters, digits, '-', '_')".into());
    }
    if domain.len() > MAX_DOMAIN_LEN {
        return bad(format!(
            "the name has {} characters, at most {MAX_DOMAIN_LEN} are allowed (the event sockets' paths must fit the Unix limit)",
            domain.len()
        ));
    }
    if let Some(c) = domain.chars().find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_')) {
        return bad(format!("character {c:?} is not allowed (only ASCII letters, digits, '-', '_')"));
    }
    if domain.starts_with('-') {
        return bad("the name starts with '-' (it would read as an option on a command line); start it with a letter, digit or '_'".into());
    }
    Ok(())
}

/// The file-name prefix of every shared-memory object of `domain`: `swarm_<domain>.`.
///
/// The prefix ends in `.`, a character a domain name cannot contain, so no domain's prefix is a
/// prefix of another's (with `_` as terminator, `swarm_a_` would also match domain `a_b`).
pub fn domain_prefix(domain: &str) -> String {
    format!("swarm_{domain}.")
}

/// The iceoryx2 root directory of `domain`: `/dev/shm/iox2/swarm_<domain>/` (node and service
/// files, event sockets).
pub fn domain_root(domain: &str) -> PathBuf {
    PathBuf::from(format!("{DOMAIN_ROOT_BASE}swarm_{domain}/"))
}

/// The iceoryx2 configuration of `domain`.
///
/// Starts from iceoryx2's built-in defaults (not from an `iceoryx2.toml` found on the machine, so
/// every process of a run agrees) and sets `global.prefix` to [`domain_prefix`] and the root path
/// to [`domain_root`]. Two domains share no file, no shm object, no node list and no service,
/// even with identical service names. A non-Rust participant (C, C++, Python) must set the same
/// prefix and root path.
pub fn domain_config(domain: &str) -> Result<Config, IpcError> {
    validate_domain(domain)?;
    let mut cfg = Config::default();
    let prefix = domain_prefix(domain);
    cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
        IpcError::new(IpcErrorKind::Config, format!("setting prefix {prefix:?} of domain {domain:?}")).caused_by(e)
    })?;
    let root = domain_root(domain);
    let root_s = root.to_string_lossy().into_owned();
    let root_path = Path::new(root_s.as_bytes()).map_err(|e| {
        IpcError::new(IpcErrorKind::Config, format!("setting root path {root_s:?} of domain {domain:?}")).caused_by(e)
    })?;
    cfg.global.set_root_path(&root_path);
    Ok(cfg)
}

/// The configuration of a process the launcher started ([`domain_config`], iceoryx2's removal of
/// dead nodes off): by default every node creation and every node drop lists all the domain's
/// nodes and cleans the dead ones, which for a run of N processes is N² node inspections — with
/// 128 agents, half of the run's CPU. In a launched run the launcher owns that cleanup: before a
/// restarted agent starts, after a recorder died, and when the domain is removed at the end
/// ([`cleanup_stale`]).
pub fn launched_config(domain: &str) -> Result<Config, IpcError> {
    let mut cfg = domain_config(domain)?;
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    Ok(cfg)
}

/// What [`cleanup_stale`] found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Nodes whose process is alive.
    pub alive: usize,
    /// Dead nodes whose stale resources were removed.
    pub cleaned: usize,
    /// Dead nodes whose resources could not be removed (permissions, another process is
    /// cleaning them, version mismatch).
    pub failed: usize,
    /// Nodes that cannot be inspected (another user's).
    pub inaccessible: usize,
    /// Nodes in an undefined state (half created or half removed, or altered files).
    pub undefined: usize,
}

/// Removes the resources of every dead node of the domain of `cfg` (a node whose process died
/// without dropping it, e.g. SIGKILL) and counts the living ones.
///
/// Uses `Node::list` + `DeadNodeView::try_remove_stale_resources`, so it needs no node of its
/// own. A domain whose root directory does not exist has no nodes. A zombie child (exited but not
/// `wait()`ed) still holds its node's lock and counts as alive: reap your children first.
pub fn cleanup_stale(cfg: &Config) -> Result<CleanupReport, IpcError> {
    let mut report = CleanupReport::default();
    let root = String::from_utf8_lossy(cfg.global.root_path().as_bytes()).into_owned();
    if !StdPath::new(&root).exists() {
        return Ok(report);
    }
    Node::<ipc::Service>::list(cfg, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => {
                let id = *view.id();
                match view.try_remove_stale_resources() {
                    Ok(()) => report.cleaned += 1,
                    Err(_) => {
                        // Retry once through a fresh view: another process may just have finished.
                        match Node::<ipc::Service>::state_of(cfg, id) {
                            Ok(None) => report.cleaned += 1,
                            _ => report.failed += 1,
                        }
                    }
                }
            }
            NodeState::Inaccessible(_) => report.inaccessible += 1,
            NodeState::Undefined(_) => report.undefined += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::new(IpcErrorKind::NodeList, format!("listing the nodes under {root}")).caused_by(e))?;
    Ok(report)
}

/// True if any node of the domain of `cfg` is alive (after removing dead nodes' stale
/// resources with [`cleanup_stale`]). Nodes that cannot be inspected (another user's) count as
/// alive, to be safe; nodes in an undefined state do not.
pub fn domain_is_busy(cfg: &Config) -> Result<bool, IpcError> {
    let r = cleanup_stale(cfg)?;
    Ok(r.alive > 0 || r.inaccessible > 0)
}

fn invalid(domain: &str) -> Option<io::Error> {
    validate_domain(domain).err().map(|e| io::Error::new(io::ErrorKind::InvalidInput, e))
}

/// Every file of `domain` that exists on this machine: the shm objects `/dev/shm/<prefix>*`,
/// and the root directory with everything below it (the root itself listed last).
/// Empty when the domain left nothing behind. An invalid domain name yields an empty list.
pub fn leftover_files(domain: &str) -> Vec<PathBuf> {
    if invalid(domain).is_some() {
        return Vec::new();
    }
    let mut out = shm_files(domain);
    let root = domain_root(domain);
    if root.exists() {
        collect_tree(&root, &mut out);
        out.push(root);
    }
    out
}

fn shm_files(domain: &str) -> Vec<PathBuf> {
    let prefix = domain_prefix(domain);
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(SHM_DIR) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                out.push(e.path());
            }
        }
    }
    out.sort();
    out
}

fn collect_tree(dir: &StdPath, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = rd.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() && !p.is_symlink() {
            collect_tree(&p, out);
        }
        out.push(p);
    }
}

/// Deletes every file of `domain` ([`leftover_files`]): its shm objects and its root directory.
/// Returns how many files and directories were removed.
///
/// Call it only after every process of the domain has exited (and was reaped): it does not
/// check, and removing the files of a living domain corrupts it (iceoryx2 issue #601). The
/// launcher calls it at teardown, after [`domain_is_busy`] returned false; tests call it at the
/// end. Files that vanish meanwhile are not an error.
pub fn remove_domain_files(domain: &str) -> io::Result<usize> {
    if let Some(e) = invalid(domain) {
        return Err(e);
    }
    let mut removed = 0;
    for f in shm_files(domain) {
        match std::fs::remove_file(&f) {
            Ok(()) => removed += 1,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(io::Error::new(e.kind(), format!("removing {}: {e}", f.display()))),
        }
    }
    let root = domain_root(domain);
    if root.exists() {
        let mut tree = Vec::new();
        collect_tree(&root, &mut tree);
        tree.push(root);
        for p in tree {
            let r = if p.is_dir() && !p.is_symlink() { std::fs::remove_dir(&p) } else { std::fs::remove_file(&p) };
            match r {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                Err(e) => return Err(io::Error::new(e.kind(), format!("removing {}: {e}", p.display()))),
            }
        }
    }
    Ok(removed)
}

/// A living node of a domain, as [`alive_nodes`] lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AliveNode {
    /// The node's name (`world`, `robot_agent-3`, a foreign program's own name; not unique).
    pub name: String,
    /// Process id of its owner (0 if iceoryx2 could not read the details).
    pub pid: i32,
    /// File name of the owner's executable.
    pub executable: String,
}

/// The living nodes of the domain of `cfg`, after removing dead nodes' stale resources
/// ([`cleanup_stale`]). Nodes whose details cannot be read are listed with an empty name.
pub fn alive_nodes(cfg: &Config) -> Result<Vec<AliveNode>, IpcError> {
    cleanup_stale(cfg)?;
    let mut out = Vec::new();
    let root = String::from_utf8_lossy(cfg.global.root_path().as_bytes()).into_owned();
    if !StdPath::new(&root).exists() {
        return Ok(out);
    }
    Node::<ipc::Service>::list(cfg, |state| {
        if let NodeState::Alive(view) = state {
            let (name, pid, executable) = match view.details() {
                Some(d) => (
                    d.name().as_str().to_string(),
                    d.process_id().value(),
                    String::from_utf8_lossy(d.executable().as_bytes()).into_owned(),
                ),
                None => (String::new(), 0, String::new()),
            };
            out.push(AliveNode { name, pid, executable });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::new(IpcErrorKind::NodeList, format!("listing the nodes under {root}")).caused_by(e))?;
    Ok(out)
}
