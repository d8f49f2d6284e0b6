//! Tests on real `ipc::Service` shared memory. Each test uses its own domain (so tests run in
//! parallel), removes the domain's files at the end and asserts nothing is left.

use std::process::{Child, Command as Proc, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use super::*;
use crate::wire::msg::{Command, Neighbors, Odometry, Truth, FLAG_ACTIVE, MAX_ROBOTS, SOURCE_SWARM};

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

#[test]
fn domain_names_are_validated() {
    for ok in ["swarm", "run-1_X", "a", &"x".repeat(MAX_DOMAIN_LEN)] {
        assert!(validate_domain(ok).is_ok(), "{ok:?} should be valid");
        assert!(domain_config(ok).is_ok());
    }
    for bad in ["", "a.b", "a/b", "with space", "é", &"x".repeat(MAX_DOMAIN_LEN + 1)] {
        let e = domain_config(bad).expect_err(bad);
        assert_eq!(e.kind(), IpcErrorKind::InvalidDomain);
        assert!(e.to_string().contains("domain name"), "{e}");
    }
    assert!(domain_config("a.b").unwrap_err().to_string().contains("'.'"));
    for dash in ["-", "-a", "--help"] {
        let e = validate_domain(dash).expect_err(dash).to_string();
        assert!(e.contains("starts with '-'") && e.contains("start it with a letter"), "{e}");
    }
    assert!(validate_domain("a-").is_ok() && validate_domain("_-x").is_ok());
    assert!(remove_domain_files("../etc").is_err());
    assert!(leftover_files("../etc").is_empty());
    // prefixes of different domains are never prefixes of each other
    assert!(!domain_prefix("a_b").starts_with(&domain_prefix("a")));
    let cfg = domain_config(DEFAULT_DOMAIN).unwrap();
    assert_eq!(iceoryx2::prelude::SemanticString::as_bytes(&cfg.global.prefix), b"swarm_swarm.");
    assert_eq!(iceoryx2::prelude::SemanticString::as_bytes(cfg.global.root_path()), b"/dev/shm/iox2/swarm_swarm/");
}

#[test]
fn service_names_follow_the_spec() {
    assert_eq!(truth_service().unwrap().as_str(), "swarm/world/truth");
    assert_eq!(odometry_service(7).unwrap().as_str(), "swarm/robot/7/odometry");
    assert_eq!(neighbors_service(0).unwrap().as_str(), "swarm/robot/0/neighbors");
    assert_eq!(command_service(127).unwrap().as_str(), "swarm/robot/127/command");
    let e = command_service(MAX_ROBOTS).unwrap_err();
    assert_eq!(e.kind(), IpcErrorKind::InvalidArgument);
    assert_eq!(e.robot(), Some(MAX_ROBOTS));
    assert!(e.to_string().contains("swarm/robot/128/command"), "{e}");
}

fn odom(t: u64, x: f64) -> Odometry {
    let mut o = Odometry { p_hat: [x, -x], v_hat: [0.5, 0.25], flags: FLAG_ACTIVE, ..Default::default() };
    o.header.sample_time_ns = t;
    o
}

/// Publish before the subscriber exists; the late joiner gets the history sample, then new ones.
fn roundtrip<T: Message + PartialEq>(
    publisher: &TopicPublisher<T>,
    subscribe: impl Fn() -> Result<TopicSubscriber<T>, IpcError>,
    first: T,
    second: T,
    source: u32,
) {
    publisher.publish(first).unwrap();
    let sub = subscribe().unwrap();
    assert_eq!(sub.latest().unwrap(), None, "history arrives only with the publisher's next update");
    publisher.update_connections().unwrap();
    let got = sub.latest().unwrap().expect("late joiner gets the history sample");
    assert_eq!(got.header().seq, 0);
    assert_eq!(got.header().source, source);
    assert!(got.header().publish_time_ns > 0);
    let mut expect = first;
    *expect.header_mut() = *got.header();
    assert_eq!(got, expect);
    assert_eq!(sub.latest().unwrap(), None, "nothing new");

    assert_eq!(publisher.publish(second).unwrap(), 1, "one subscriber reached");
    assert!(sub.wait(Duration::from_secs(5)).unwrap(), "publish notifies");
    let mut seen = Vec::new();
    assert_eq!(sub.drain(|s| seen.push(*s)).unwrap(), 1);
    assert_eq!(seen[0].header().seq, 1);
    assert_eq!(seen[0].header().sample_time_ns, second.header().sample_time_ns);
    assert_eq!(sub.last().map(|s| s.header().seq), Some(1));
    assert_eq!(publisher.next_seq(), 2);
}

#[test]
fn roundtrip_every_payload_with_late_joiner_history() {
    let d = Domain::new("roundtrip");
    {
        let node = create_node(&d.cfg, "roundtrip").unwrap();

        let mut t1 = Truth { count: 3, ..Default::default() };
        t1.robots[2].p = [1.0, 2.0];
        t1.robots[2].active = FLAG_ACTIVE;
        t1.header.sample_time_ns = 1_000_000;
        let mut t2 = t1;
        t2.header.sample_time_ns = 2_000_000;
        let p = truth_publisher(&node).unwrap();
        roundtrip(&p, || truth_subscriber(&node), t1, t2, SOURCE_SWARM);

        let p = odometry_publisher(&node, 5).unwrap();
        roundtrip(&p, || odometry_subscriber(&node, 5), odom(10, 1.5), odom(11, 2.5), 5);

        let mut n1 = Neighbors { count: 2, truncated: 1, ..Default::default() };
        n1.rel[1].p = [0.3, -0.4];
        n1.header.sample_time_ns = 3;
        let mut n2 = n1;
        n2.header.sample_time_ns = 4;
        let p = neighbors_publisher(&node, 0).unwrap();
        roundtrip(&p, || neighbors_subscriber(&node, 0), n1, n2, 0);

        let mut c1 = Command { a_c: [0.1, 0.2], v_c: [1.0, 0.0], odom_seq: 9, compute_ns: 1234, ..Default::default() };
        c1.header.sample_time_ns = 20_000_000;
        let mut c2 = c1;
        c2.header.sample_time_ns = 40_000_000;
        let p = command_publisher(&node, MAX_ROBOTS - 1).unwrap();
        roundtrip(&p, || command_subscriber(&node, MAX_ROBOTS - 1), c1, c2, (MAX_ROBOTS - 1) as u32);
    }
    d.finish();
}

#[test]
fn latest_keeps_only_the_newest_of_many() {
    let d = Domain::new("latest");
    {
        let node = create_node(&d.cfg, "latest").unwrap();
        let p = odometry_publisher(&node, 1).unwrap();
        let s = odometry_subscriber(&node, 1).unwrap();
        // more than the subscriber buffer: safe overflow drops the oldest, never blocks
        let n = ODOMETRY_QOS.subscriber_max_buffer_size as u64 * 3;
        for k in 0..n {
            p.publish(odom(k, k as f64)).unwrap();
        }
        let got = s.latest().unwrap().unwrap();
        assert_eq!(got.header.sample_time_ns, n - 1);
        assert_eq!(got.header.seq, n - 1);
        for k in n..n + 3 {
            p.publish(odom(k, 0.0)).unwrap();
        }
        let mut times = Vec::new();
        s.drain(|o| times.push(o.header.sample_time_ns)).unwrap();
        assert_eq!(times, vec![n, n + 1, n + 2], "drain delivers every sample in order");
    }
    d.finish();
}

#[test]
fn second_publisher_is_refused_with_the_service_named() {
    let d = Domain::new("twopub");
    {
        let node = create_node(&d.cfg, "first").unwrap();
        let node2 = create_node(&d.cfg, "second").unwrap();
        let _o = odometry_publisher(&node, 3).unwrap();
        let e = odometry_publisher(&node2, 3).unwrap_err();
        assert_eq!(e.kind(), IpcErrorKind::Port);
        assert_eq!(e.service(), Some("swarm/robot/3/odometry"));
        let msg = e.to_string();
        assert!(msg.contains("swarm/robot/3/odometry") && msg.contains("ExceedsMaxSupportedPublishers"), "{msg}");
        assert!(msg.contains("robot 3"), "{msg}");

        let _n = neighbors_publisher(&node, 3).unwrap();
        let e = neighbors_publisher(&node2, 3).unwrap_err();
        assert!(e.to_string().contains("swarm/robot/3/neighbors"), "{e}");
        let _c = command_publisher(&node, 3).unwrap();
        let e = command_publisher(&node, 3).unwrap_err();
        assert!(e.to_string().contains("swarm/robot/3/command"), "{e}");
        let _t = truth_publisher(&node).unwrap();
        let e = truth_publisher(&node2).unwrap_err();
        assert!(e.to_string().contains("swarm/world/truth"), "{e}");
        // other robots' services are independent
        let _o4 = odometry_publisher(&node2, 4).unwrap();
    }
    d.finish();
}

#[test]
fn opener_with_other_qos_is_refused() {
    // A foreign creator with smaller limits: our opener's QoS requirement fails loudly.
    let d = Domain::new("qos");
    {
        let node = create_node(&d.cfg, "qos").unwrap();
        let name = odometry_service(2).unwrap();
        let _foreign =
            node.service_builder(&name).publish_subscribe::<Odometry>().max_subscribers(2).open_or_create().unwrap();
        let e = match open_odometry(&node, 2) {
            Ok(_) => panic!("QoS mismatch not detected"),
            Err(e) => e,
        };
        assert_eq!(e.kind(), IpcErrorKind::Service);
        assert!(e.to_string().contains("swarm/robot/2/odometry"), "{e}");
    }
    d.finish();
}

#[test]
fn two_domains_with_the_same_names_do_not_see_each_other() {
    let a = Domain::new("iso-a");
    let b = Domain::new("iso-b");
    {
        let na = create_node(&a.cfg, "a").unwrap();
        let nb = create_node(&b.cfg, "b").unwrap();
        let pa = odometry_publisher(&na, 0).unwrap();
        let pb = odometry_publisher(&nb, 0).unwrap(); // would be refused if the domains were shared
        let sa = odometry_subscriber(&na, 0).unwrap();
        let sb = odometry_subscriber(&nb, 0).unwrap();
        pa.publish(odom(1, 1.0)).unwrap();
        assert_eq!(sb.latest().unwrap(), None);
        assert!(!sb.wait(Duration::ZERO).unwrap(), "no wake-up across domains");
        assert_eq!(sa.latest().unwrap().unwrap().header.sample_time_ns, 1);
        pb.publish(odom(2, 2.0)).unwrap();
        assert_eq!(sa.latest().unwrap(), None);
        assert_eq!(sb.latest().unwrap().unwrap().header.sample_time_ns, 2);
        // each domain's files carry its own prefix/root only
        let fa = leftover_files(&a.name);
        assert!(!fa.is_empty());
        let pre_b = domain_prefix(&b.name);
        assert!(fa.iter().all(|p| !p.to_string_lossy().contains(&pre_b)));
        let mut count = 0;
        Node::<iceoryx2::prelude::ipc::Service>::list(&a.cfg, |_| {
            count += 1;
            iceoryx2::prelude::CallbackProgression::Continue
        })
        .unwrap();
        assert_eq!(count, 1, "domain a lists only its own node");
    }
    a.finish();
    b.finish();
}

use iceoryx2::prelude::Node;

#[test]
fn domain_is_busy_while_a_node_lives() {
    let d = Domain::new("busy");
    assert!(!domain_is_busy(&d.cfg).unwrap(), "fresh domain");
    let node = create_node(&d.cfg, "busy").unwrap();
    assert!(domain_is_busy(&d.cfg).unwrap());
    let r = cleanup_stale(&d.cfg).unwrap();
    assert_eq!((r.alive, r.cleaned), (1, 0));
    drop(node);
    assert!(!domain_is_busy(&d.cfg).unwrap());
    d.finish();
}

#[test]
fn the_recorder_gate_stops_waiting_once_the_recorder_is_gone() {
    let d = Domain::new("gate-gone");
    {
        let world = create_node(&d.cfg, "world").unwrap();
        let recorder = create_node(&d.cfg, "recorder").unwrap();
        let mut gate = RecorderGate::create(&world, 1_000_000).unwrap();
        let progress = recorder_progress_publisher(&recorder).unwrap();
        assert!(gate.detect());
        assert_eq!(gate.recorder_gone(), None);
        // the recorder died (its ports removed): before, the world waited 10 s and failed
        drop(progress);
        assert_eq!(gate.sync(0, true).unwrap(), GateSync::Done);
        assert_eq!(gate.recorder_gone(), Some(0));
        assert!(!gate.is_active());
        assert_eq!(gate.sync(1_000_000, true).unwrap(), GateSync::Done);
        assert_eq!(gate.waits(), 1, "no more waiting once it is gone");
    }
    d.finish();
}

static NEVER: AtomicBool = AtomicBool::new(false);

#[test]
fn pacer_ticks_on_the_grid() {
    let period = Duration::from_millis(2);
    let start = monotonic_ns() + 2_000_000;
    let mut p = Pacer::new(start, period).unwrap().with_stop_flag(&NEVER);
    let mut prev: Option<Tick> = None;
    for k in 0..10u64 {
        let t = p.wait_next().unwrap();
        assert_eq!(t.index, k);
        assert_eq!(t.scheduled_ns, start + k * 2_000_000);
        assert!(t.woke_ns >= t.scheduled_ns, "absolute sleep never ends early");
        assert_eq!(t.jitter_ns, t.woke_ns - t.scheduled_ns);
        if let Some(q) = prev {
            assert!(t.woke_ns >= q.woke_ns);
            assert!(t.scheduled_ns > q.scheduled_ns);
        }
        prev = Some(t);
    }
    assert_eq!(p.ticks(), 10);
    assert!(Pacer::new(0, Duration::ZERO).is_err());
}

#[test]
fn pacer_counts_a_miss_when_the_body_overruns() {
    let period = Duration::from_millis(2);
    let mut p = Pacer::starting_now(period).unwrap().with_stop_flag(&NEVER);
    p.wait_next().unwrap();
    std::thread::sleep(period * 3);
    let t = p.wait_next().unwrap();
    assert_eq!(t.index, 1, "catch-up runs the late slot");
    assert!(t.late);
    assert!(p.misses() >= 1 && p.late() >= 1);
    assert_eq!(p.skipped(), 0);

    let mut p = Pacer::starting_now(period).unwrap().with_policy(LatePolicy::Skip).with_stop_flag(&NEVER);
    p.wait_next().unwrap();
    std::thread::sleep(period * 3);
    let t = p.wait_next().unwrap();
    assert!(t.index >= 3, "skip jumps to the newest due slot, got {}", t.index);
    assert!(t.skipped_before >= 2);
    assert_eq!(t.scheduled_ns, p.scheduled_ns(t.index));
    assert!(p.skipped() >= 2 && p.misses() >= 2);
}

static STOP_LATER: AtomicBool = AtomicBool::new(false);
static STOPPED: AtomicBool = AtomicBool::new(true);

#[test]
fn pacer_returns_none_on_stop() {
    let mut p = Pacer::starting_now(Duration::from_millis(1)).unwrap().with_stop_flag(&STOPPED);
    assert!(p.wait_next().is_none());
    // a far-away deadline is abandoned when the flag is set meanwhile (sliced sleep)
    let mut p =
        Pacer::new(monotonic_ns() + 3_600_000_000_000, Duration::from_secs(1)).unwrap().with_stop_flag(&STOP_LATER);
    let h = std::thread::spawn(|| {
        std::thread::sleep(Duration::from_millis(20));
        STOP_LATER.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    assert!(p.wait_next().is_none());
    h.join().unwrap();
}

#[test]
fn waiting_times_out_or_returns_when_data_arrives() {
    let d = Domain::new("wait");
    {
        let node = create_node(&d.cfg, "world").unwrap();
        let cmds: Vec<_> = (0..3).map(|i| command_subscriber(&node, i).unwrap()).collect();
        let ls: Vec<_> = cmds.iter().map(|s| s.listener()).collect();

        // nothing published: timeouts
        let r = wait_all_fired(&ls, Duration::from_millis(30)).unwrap();
        assert!(r.timed_out && !r.stopped && r.ready == vec![false; 3]);
        assert!(wait_any(&ls, Duration::from_millis(30)).unwrap().is_empty());
        let refs: Vec<_> = cmds.iter().collect();
        let r = wait_for_sample_time(&refs, 1, Duration::from_millis(30)).unwrap();
        assert!(r.timed_out && r.missing() == vec![0, 1, 2]);

        // agents in another thread (own node: ports are !Send) publish step 20 ms
        let cfg = d.cfg.clone();
        let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
        let agents = std::thread::spawn(move || {
            let node = create_node(&cfg, "agents").unwrap();
            let pubs: Vec<_> = (0..3).map(|i| command_publisher(&node, i).unwrap()).collect();
            let cmd = |i: usize, t: u64| {
                let mut c = Command::default();
                c.header.sample_time_ns = t;
                c.a_c = [i as f64, 0.0];
                c
            };
            std::thread::sleep(Duration::from_millis(20));
            for (i, p) in pubs.iter().enumerate() {
                p.publish(cmd(i, 20_000_000)).unwrap();
                std::thread::sleep(Duration::from_millis(5));
            }
            // second round: only robot 1, when told
            go_rx.recv().unwrap();
            std::thread::sleep(Duration::from_millis(20));
            pubs[1].publish(cmd(1, 40_000_000)).unwrap();
            // keep the publishers until the waiter is done
            let _ = go_rx.recv();
        });
        let r = wait_for_sample_time(&refs, 20_000_000, Duration::from_secs(20)).unwrap();
        assert!(r.all_ready() && !r.timed_out, "{r:?}");
        for (i, s) in cmds.iter().enumerate() {
            let c = s.last().unwrap();
            assert_eq!((c.header.source as usize, c.a_c[0]), (i, i as f64));
        }
        // consume whatever notifications are still pending (zero timeout: polls, never blocks)
        wait_all_fired(&ls, Duration::ZERO).unwrap();
        assert!(!cmds[0].wait(Duration::ZERO).unwrap());
        go_tx.send(()).unwrap();
        let fired = wait_any(&ls, Duration::from_secs(20)).unwrap();
        assert_eq!(fired, vec![1], "only robot 1 published");
        assert_eq!(cmds[1].latest().unwrap().unwrap().header.sample_time_ns, 40_000_000);
        drop(go_tx);
        agents.join().unwrap();
    }
    d.finish();
}

#[test]
fn wait_until_all_checks_the_condition_first() {
    let d = Domain::new("cond");
    {
        let node = create_node(&d.cfg, "agent").unwrap();
        let po = odometry_publisher(&node, 0).unwrap();
        let pn = neighbors_publisher(&node, 0).unwrap();
        let so = odometry_subscriber(&node, 0).unwrap();
        let sn = neighbors_subscriber(&node, 0).unwrap();
        po.publish(odom(40, 0.0)).unwrap();
        let mut n = Neighbors::default();
        n.header.sample_time_ns = 40;
        pn.publish(n).unwrap();
        let ls = [so.listener(), sn.listener()];
        // odometry + neighbours of sample time 40: already there
        let r = wait_until_all(&ls, Duration::from_secs(20), |i| match i {
            0 => so.has_sample_time(40),
            _ => sn.has_sample_time(40),
        })
        .unwrap();
        assert!(r.all_ready());
        // sample time 60 never comes
        let r = wait_until_all(&ls, Duration::from_millis(20), |i| match i {
            0 => so.has_sample_time(60),
            _ => sn.has_sample_time(60),
        })
        .unwrap();
        assert!(r.timed_out && r.ready == vec![false, false]);
        let r = wait_until_all_with_stop(&ls, Duration::from_secs(3600), &STOPPED, |_| Ok(false)).unwrap();
        assert!(r.stopped);
    }
    d.finish();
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

/// Shared memory of a full 100-robot layout (world, sensor and 100 agents, every port of a run,
/// all in this process): printed, and checked against the data-segment estimate.
#[test]
fn shm_of_a_100_robot_run() {
    const N: usize = 100;
    let d = Domain::new("shm100");
    {
        let world = create_node(&d.cfg, "world").unwrap();
        let sensor = create_node(&d.cfg, "relative_sensor").unwrap();
        let truth_pub = truth_publisher(&world).unwrap();
        let odom_pubs: Vec<_> = (0..N).map(|i| odometry_publisher(&world, i).unwrap()).collect();
        let cmd_subs: Vec<_> = (0..N).map(|i| command_subscriber(&world, i).unwrap()).collect();
        let truth_sub = truth_subscriber(&sensor).unwrap();
        let nbr_pubs: Vec<_> = (0..N).map(|i| neighbors_publisher(&sensor, i).unwrap()).collect();
        let agents: Vec<_> = (0..N)
            .map(|i| {
                let node = create_node(&d.cfg, &format!("robot_agent-{i}")).unwrap();
                let o = odometry_subscriber(&node, i).unwrap();
                let n = neighbors_subscriber(&node, i).unwrap();
                let c = command_publisher(&node, i).unwrap();
                (o, n, c, node)
            })
            .collect();
        // one sample everywhere, so every connection is established
        truth_pub.publish(Truth::default()).unwrap();
        for p in &odom_pubs {
            p.publish(Odometry::default()).unwrap();
        }
        for p in &nbr_pubs {
            p.publish(Neighbors::default()).unwrap();
        }
        for (o, n, c, _) in &agents {
            assert!(o.latest().unwrap().is_some() && n.latest().unwrap().is_some());
            c.publish(Command::default()).unwrap();
        }
        for s in &cmd_subs {
            assert!(s.latest().unwrap().is_some());
        }
        assert!(truth_sub.latest().unwrap().is_some());

        let files = leftover_files(&d.name);
        let prefix = domain_prefix(&d.name);
        let mut by_kind = std::collections::BTreeMap::<String, (usize, u64)>::new();
        let (mut shm_bytes, mut shm_files) = (0u64, 0usize);
        // the shm objects sit in /dev/shm itself; the root tree (also on tmpfs) below it
        for f in files.iter().filter(|f| f.parent() == Some(std::path::Path::new(SHM_DIR))) {
            let name = f.file_name().unwrap().to_string_lossy().to_string();
            assert!(name.starts_with(&prefix));
            let len = std::fs::metadata(f).unwrap().len();
            let kind = name.rsplit('.').next().unwrap_or("").to_string();
            let e = by_kind.entry(kind).or_default();
            e.0 += 1;
            e.1 += len;
            shm_bytes += len;
            shm_files += 1;
        }
        let (data_files, data_bytes) = by_kind.get("data").copied().unwrap_or_default();
        let est = estimated_shm_bytes(N) as u64;
        println!(
            "{N} robots: {shm_files} shm objects, {shm_bytes} B ({:.1} MiB); {data_files} data segments {data_bytes} B \
             ({:.1} MiB), estimate {est} B; {} files under the root\nshm by kind: {by_kind:?}",
            shm_bytes as f64 / 1048576.0,
            data_bytes as f64 / 1048576.0,
            files.len() - shm_files
        );
        assert_eq!(data_files, 1 + 3 * N, "one data segment per publisher");
        assert_eq!(data_bytes, est, "data segment model of iceoryx2 0.10.0");
        assert!(shm_bytes < 64 << 20, "more than Docker's default /dev/shm");
    }
    d.finish();
}

#[test]
fn a_guarded_subscriber_takes_only_the_admitted_process_and_forgets_a_retired_one() {
    let d = Domain::new("guard");
    {
        let node = create_node(&d.cfg, "guard").unwrap();
        let publisher = command_publisher(&node, 0).unwrap();
        let sub = guarded_command_subscriber(&node, 0).unwrap();
        let me = std::process::id();
        let cmd = |t: u64| Command {
            header: crate::wire::msg::Header { sample_time_ns: t, ..Default::default() },
            ..Default::default()
        };
        // nobody admitted yet: a stranger (this process)
        publisher.publish(cmd(1)).unwrap();
        assert_eq!(sub.latest().unwrap(), None);
        assert_eq!(sub.take_refused(), Refused { strangers: 1, stranger_pid: Some(me), retired: 0 });
        assert_eq!(sub.take_refused(), Refused::default(), "taken once");
        // only the admitted process's publisher makes the stream alive (a stranger's does not)
        assert!(!sub.publisher_alive(), "a stranger's living publisher");
        // admitted: its samples are taken, by latest() and drain() alike
        sub.admit(Some(me));
        assert!(sub.publisher_alive());
        publisher.publish(cmd(2)).unwrap();
        publisher.publish(cmd(3)).unwrap();
        let mut seen = Vec::new();
        assert_eq!(sub.drain(|c| seen.push(c.header.sample_time_ns)).unwrap(), 2);
        assert_eq!((seen, sub.last().map(|c| c.header.sample_time_ns)), (vec![2, 3], Some(3)));
        // retired (its agent died): its last sample is forgotten, its late ones refused apart
        sub.admit(None);
        assert_eq!(sub.last(), None);
        publisher.publish(cmd(4)).unwrap();
        assert_eq!(sub.latest().unwrap(), None);
        assert_eq!(sub.take_refused(), Refused { strangers: 0, stranger_pid: None, retired: 1 });
        // another process admitted (a restarted agent): this one is a stranger now
        sub.admit(Some(me.wrapping_add(1)));
        publisher.publish(cmd(5)).unwrap();
        assert_eq!(sub.latest().unwrap(), None);
        assert_eq!(sub.take_refused().retired, 1, "still the retired one");
        assert_eq!(sub.admitted(), Some(me.wrapping_add(1)));
        assert!(!sub.publisher_alive(), "the admitted process has no publisher");
        // an unguarded subscriber takes everything
        let plain = command_subscriber(&node, 0).unwrap();
        publisher.publish(cmd(6)).unwrap();
        assert_eq!(plain.latest().unwrap().map(|c| c.header.sample_time_ns), Some(6));
        assert!(plain.publisher_alive(), "unguarded: any living publisher");
        assert_eq!(command_publisher_pids(&node, 0).unwrap(), vec![me]);
        assert_eq!(publisher_pids(&node, RobotTopic::Command, 0).unwrap(), vec![me]);
        assert_eq!(publisher_pids(&node, RobotTopic::Neighbors, 0).unwrap(), Vec::<u32>::new());
    }
    d.finish();
}
