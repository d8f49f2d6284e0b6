//! Two "hosts" on one machine for the split-run tests: two network namespaces joined by a veth
//! pair (addresses only in those namespaces), and a way to run `swarm` on one of them in a
//! private mount namespace with its own `/dev/shm` and, optionally, a time namespace whose
//! CLOCK_MONOTONIC is offset from this machine's. Removed on drop, whatever happened.

use std::path::Path;
use std::process::{Child, Command, Stdio};

/// The two namespaces; removed on drop, every process still in them killed first (a test that
/// failed half-way leaves none behind).
pub struct Hosts {
    pub a: String,
    pub b: String,
    pub addr_a: String,
    pub addr_b: String,
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in [&self.a, &self.b] {
            let pids = Command::new("ip").args(["netns", "pids", ns]).output().map(|o| o.stdout).unwrap_or_default();
            for pid in String::from_utf8_lossy(&pids).split_whitespace().filter_map(|p| p.parse::<i32>().ok()) {
                // SAFETY: kill(2) on a process inside this test's own network namespace.
                unsafe { libc::kill(pid, libc::SIGKILL) };
            }
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// Runs `ip args…`; panics with its message if it fails.
pub fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output().expect("ip runs");
    assert!(o.status.success(), "ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
}

/// Namespaces `<prefix>a…`/`<prefix>b…` joined by a veth pair: A `10.<net>.<k>.1/30`, B
/// `10.<net>.<k>.2/30` (`net` and `k` keep tests that run at once apart). Needs root.
pub fn veth_hosts(prefix: &str, net: u8, k: u8) -> Hosts {
    let tag = format!("{}{k}", std::process::id() % 100_000);
    let h = Hosts {
        a: format!("{prefix}a{tag}"),
        b: format!("{prefix}b{tag}"),
        addr_a: format!("10.{net}.{k}.1"),
        addr_b: format!("10.{net}.{k}.2"),
    };
    let (va, vb) = (format!("v{prefix}a{tag}"), format!("v{prefix}b{tag}"));
    ip(&["netns", "add", &h.a]);
    ip(&["netns", "add", &h.b]);
    ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
    ip(&["link", "set", &va, "netns", &h.a]);
    ip(&["link", "set", &vb, "netns", &h.b]);
    ip(&["-n", &h.a, "addr", "add", &format!("{}/30", h.addr_a), "dev", &va]);
    ip(&["-n", &h.b, "addr", "add", &format!("{}/30", h.addr_b), "dev", &vb]);
    for (ns, v) in [(&h.a, &va), (&h.b, &vb)] {
        ip(&["-n", ns, "link", "set", v, "up"]);
        ip(&["-n", ns, "link", "set", "lo", "up"]);
    }
    h
}

/// `swarm args… --out out` on host `ns`, with its own `/dev/shm` (and iceoryx2 roots), its
/// CLOCK_MONOTONIC `offset_s` from this machine's; stdout and stderr piped.
pub fn on_host(ns: &str, offset_s: i64, args: &[&str], out: &Path) -> Child {
    let script = "mount -t tmpfs swarm-shm /dev/shm && exec \"$@\"";
    Command::new("ip")
        .args(["netns", "exec", ns, "unshare", "--mount", "--propagation", "private"])
        .args(["--time", "--monotonic", &offset_s.to_string(), "sh", "-c", script, "sh"])
        .arg(env!("CARGO_BIN_EXE_swarm"))
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}
