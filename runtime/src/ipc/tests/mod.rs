//! Tests on real `ipc::Service` shared memory. Each test uses its own domain (so tests run in
//! parallel), removes the domain's files at the end and asserts nothing is left. By topic: names
//! and services ([`services`]), pacing and waiting ([`timing`]), shared memory use and guarded
//! subscribers ([`memory`]); the cross-process tests are here (the test binary re-runs itself
//! as a child by the name `ipc::tests::child_process_entry`).

use std::process::{Child, Command as Proc, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use super::*;
use crate::wire::msg::{Command, Neighbors, Odometry, Truth, FLAG_ACTIVE, MAX_ROBOTS, SOURCE_SWARM};

use iceoryx2::prelude::Node;

mod memory;
mod services;
mod timing;

/// A domain name unique to this test process and test.
fn test_domain(tag: &str) -> String {
    // short whatever the pid and tag: names are limited to MAX_DOMAIN_LEN characters
    let h = tag.bytes().fold(0xcbf29ce484222325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3));
    let d = format!("t{}-{:08x}", std::process::id(), h as u32);
    assert!(validate_domain(&d).is_ok(), "test domain {d:?} invalid");
    d
}

/// Removes the domain's files on drop (also when a test fails); [`Domain::finish`] asserts.
struct Domain {
    name: String,
    cfg: iceoryx2::config::Config,
}

impl Domain {
    fn new(tag: &str) -> Self {
        let name = test_domain(tag);
        let _ = remove_domain_files(&name);
        let cfg = domain_config(&name).expect("domain config");
        Self { name, cfg }
    }

    /// Call after every node of the domain was dropped.
    fn finish(self) {
        assert!(!domain_is_busy(&self.cfg).expect("busy check"), "domain {} still busy", self.name);
        remove_domain_files(&self.name).expect("remove domain files");
        let left = leftover_files(&self.name);
        assert!(left.is_empty(), "leftover files of {}: {left:?}", self.name);
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = remove_domain_files(&self.name);
    }
}

fn odom(t: u64, x: f64) -> Odometry {
    let mut o = Odometry { p_hat: [x, -x], v_hat: [0.5, 0.25], flags: FLAG_ACTIVE, ..Default::default() };
    o.header.sample_time_ns = t;
    o
}

// ---- cross-process tests: the test binary re-runs itself as a child ----

const CHILD_ENV: &str = "SWARM_IPC_TEST_CHILD";

/// Child side: does nothing in a normal run. With `SWARM_IPC_TEST_CHILD=<role>:<domain>`:
/// `publish` publishes odometry of robot 0 every 1 ms until a stop signal, then exits cleanly;
/// `hold` creates a node and a publisher on robot 1's odometry and waits to be killed.
#[test]
fn child_process_entry() {
    let Ok(spec) = std::env::var(CHILD_ENV) else { return };
    let (role, domain) = spec.split_once(':').expect("role:domain");
    let stop = install_stop_handler().expect("stop handler");
    assert!(std::ptr::eq(stop, install_stop_handler().unwrap()), "idempotent");
    let cfg = domain_config(domain).unwrap();
    let node = create_node(&cfg, &format!("child-{role}")).unwrap();
    match role {
        "publish" => {
            let p = odometry_publisher(&node, 0).unwrap();
            // A WaitSet wait and a node wait before the signal: with SignalHandlingMode::Disabled
            // iceoryx2 installs no handler of its own, so the signal still reaches ctrlc.
            let own = command_subscriber(&node, 0).unwrap();
            assert!(wait_any(&[own.listener()], Duration::from_millis(2)).unwrap().is_empty());
            node.wait(Duration::from_millis(1)).unwrap();
            let mut pacer = Pacer::starting_now(Duration::from_millis(1)).unwrap();
            while let Some(t) = pacer.wait_next() {
                p.publish(odom(t.index + 1, 1.0)).unwrap();
            }
            assert!(stop_requested());
            println!("child stopped cleanly after {} ticks", pacer.ticks());
        }
        "hold" => {
            let _p = odometry_publisher(&node, 1).unwrap();
            let mut pacer = Pacer::starting_now(Duration::from_millis(50)).unwrap();
            while pacer.wait_next().is_some() {}
        }
        other => panic!("unknown role {other}"),
    }
}

fn spawn_child(role: &str, domain: &str) -> Child {
    let exe = std::env::current_exe().expect("current exe");
    Proc::new(exe)
        .args(["--exact", "ipc::tests::child_process_entry", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, format!("{role}:{domain}"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn child")
}

#[test]
fn cross_process_publish_and_clean_stop_on_each_signal() {
    let d = Domain::new("xproc");
    for (k, sig) in [libc::SIGTERM, libc::SIGINT, libc::SIGHUP].into_iter().enumerate() {
        let node = create_node(&d.cfg, "parent").unwrap();
        let sub = odometry_subscriber(&node, 0).unwrap();
        let child = spawn_child("publish", &d.name);
        let r = wait_for_sample_time(&[&sub], 5, Duration::from_secs(30)).unwrap();
        assert!(r.all_ready(), "no sample from the child process (signal #{k})");
        let o = sub.last().unwrap();
        assert_eq!(o.header.source, 0);
        assert_eq!(o.p_hat, [1.0, -1.0]);
        // SAFETY: plain kill(2) on our own child's pid.
        assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, sig) }, 0);
        let out = child.wait_with_output().unwrap();
        let status = out.status;
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            status.success(),
            "child ended by signal {sig} with {status:?}\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("child stopped cleanly"), "{stdout}");
        drop(sub);
        drop(node);
        assert!(!domain_is_busy(&d.cfg).unwrap());
    }
    d.finish();
}

#[test]
fn killed_process_resources_are_cleaned() {
    let d = Domain::new("kill");
    let mut child = spawn_child("hold", &d.name);
    let t0 = monotonic_ns();
    while !domain_is_busy(&d.cfg).unwrap() {
        assert!(monotonic_ns() - t0 < 30_000_000_000, "child never came up");
        std::thread::sleep(Duration::from_millis(10));
    }
    // the publisher slot is taken until the child's node is gone
    {
        let node = create_node(&d.cfg, "probe").unwrap();
        let t0 = monotonic_ns();
        // the child may still be creating its publisher: wait until refused
        loop {
            match odometry_publisher(&node, 1) {
                Err(e) => {
                    assert_eq!(e.kind(), IpcErrorKind::Port, "{e}");
                    break;
                }
                Ok(p) => {
                    drop(p);
                    assert!(monotonic_ns() - t0 < 30_000_000_000);
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        }
    }
    child.kill().unwrap(); // SIGKILL: no chance to clean up
    child.wait().unwrap(); // reap, else the zombie still holds its node lock
    let r = cleanup_stale(&d.cfg).unwrap();
    assert_eq!(r.alive, 0);
    assert!(r.cleaned >= 1, "{r:?}");
    assert!(!domain_is_busy(&d.cfg).unwrap());
    {
        let node = create_node(&d.cfg, "successor").unwrap();
        let _p = odometry_publisher(&node, 1).expect("dead publisher's slot is free again");
    }
    d.finish();
}
