//! The C functions called as C calls them (through the rlib): bad input is an error with a
//! message, never a crash; a publisher stamps, checks and notifies; the one-publisher rule; the
//! waits for the run's start, for a tick and for the end. Each test has its own domain.

use std::ffi::{c_void, CStr};
use std::ptr::{null, null_mut};

use swarm::*;
use swarm_runtime::ipc;
use swarm_runtime::wire::msg::{Header, NeighborRel, Neighbors, Odometry, RunInfo, Truth};

fn domain_name(tag: &str) -> String {
    format!("lsw{}{tag}", std::process::id() % 100_000)
}

fn last_error() -> String {
    // SAFETY: never NULL, NUL-terminated.
    unsafe { CStr::from_ptr(swarm_last_error()) }.to_string_lossy().into_owned()
}

struct Domain(*mut SwarmDomain, String);

impl Domain {
    fn open(tag: &str) -> Self {
        let name = domain_name(tag);
        let c = std::ffi::CString::new(name.clone()).unwrap();
        let mut d = null_mut();
        assert_eq!(swarm_domain_open(c.as_ptr(), c"test".as_ptr(), &mut d), SwarmStatus::Ok, "{}", last_error());
        Domain(d, name)
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        swarm_domain_close(self.0);
        let _ = ipc::remove_domain_files(&self.1);
    }
}

fn ptr<T>(v: &T) -> *const c_void {
    v as *const T as *const c_void
}

fn mut_ptr<T>(v: &mut T) -> *mut c_void {
    v as *mut T as *mut c_void
}

#[test]
fn null_pointers_bad_names_and_streams_are_errors_with_a_message() {
    let mut d = null_mut();
    assert_eq!(swarm_domain_open(null(), c"x".as_ptr(), &mut d), SwarmStatus::NullPointer);
    assert!(last_error().contains("domain is NULL"), "{}", last_error());
    assert_eq!(swarm_domain_open(c"ok".as_ptr(), c"x".as_ptr(), null_mut()), SwarmStatus::NullPointer);
    assert_eq!(swarm_domain_open(c"bad/name".as_ptr(), c"x".as_ptr(), &mut d), SwarmStatus::InvalidArgument);
    assert!(last_error().contains("not allowed"), "{}", last_error());
    assert!(d.is_null());
    let long = std::ffi::CString::new("a".repeat(300)).unwrap();
    assert_eq!(swarm_domain_open(c"ok".as_ptr(), long.as_ptr(), &mut d), SwarmStatus::InvalidArgument);
    assert!(last_error().contains("longer than 256"), "{}", last_error());
    let mut p = null_mut();
    assert_eq!(swarm_publisher_create(null_mut(), SWARM_STREAM_NEIGHBORS, 0, &mut p), SwarmStatus::NullPointer);
    assert_eq!(swarm_publish(null_mut(), null(), 0), SwarmStatus::NullPointer);
    let mut got = 0u32;
    assert_eq!(swarm_receive_latest(null_mut(), null_mut(), 0, &mut got), SwarmStatus::NullPointer);
    assert_eq!(swarm_wait(null_mut(), 0), SwarmStatus::NullPointer);
    assert_eq!(swarm_wait_tick(null_mut(), 20, 0, null_mut(), 0), SwarmStatus::NullPointer);
    // NULL handles are nothing to close
    swarm_domain_close(null_mut());
    swarm_publisher_destroy(null_mut());
    swarm_subscriber_destroy(null_mut());

    let dom = Domain::open("a");
    assert_eq!(swarm_publisher_create(dom.0, SWARM_STREAM_TRUTH, 0, &mut p), SwarmStatus::InvalidArgument);
    assert!(last_error().contains("cannot be published"), "{}", last_error());
    assert_eq!(swarm_publisher_create(dom.0, 99, 0, &mut p), SwarmStatus::InvalidArgument);
    let beyond = swarm_runtime::wire::msg::MAX_ROBOTS as u32;
    assert_eq!(swarm_publisher_create(dom.0, SWARM_STREAM_ODOMETRY, beyond, &mut p), SwarmStatus::InvalidArgument);
    assert!(last_error().contains(&format!("robot {beyond} is out of range")), "{}", last_error());
    assert!(p.is_null());
    let mut s = null_mut();
    assert_eq!(swarm_subscriber_create(dom.0, 7, 0, &mut s), SwarmStatus::InvalidArgument);
    // names of statuses
    // SAFETY: static strings.
    let name = |v| unsafe { CStr::from_ptr(swarm_status_name(v)) }.to_str().unwrap().to_string();
    assert_eq!(name(-3), "SWARM_STATUS_TIMEOUT");
    assert_eq!(name(42), "SWARM_STATUS_UNKNOWN");
}

#[test]
fn a_publisher_checks_stamps_and_notifies_and_a_subscriber_gets_it() {
    let dom = Domain::open("b");
    let (mut p, mut s) = (null_mut(), null_mut());
    assert_eq!(swarm_subscriber_create(dom.0, SWARM_STREAM_NEIGHBORS, 3, &mut s), SwarmStatus::Ok, "{}", last_error());
    assert_eq!(swarm_publisher_create(dom.0, SWARM_STREAM_NEIGHBORS, 3, &mut p), SwarmStatus::Ok, "{}", last_error());
    // a second publisher on the stream is refused: the one-publisher rule
    let mut p2 = null_mut();
    assert_eq!(swarm_publisher_create(dom.0, SWARM_STREAM_NEIGHBORS, 3, &mut p2), SwarmStatus::Taken);
    assert!(last_error().contains("already has its publisher"), "{}", last_error());
    assert!(p2.is_null());

    let mut n = Neighbors {
        header: Header { sample_time_ns: 40_000_000, seq: 77, source: 9, ..Default::default() },
        count: 1,
        ..Default::default()
    };
    n.rel[0] = NeighborRel { p: [0.5, -0.25], v: [0.0, 1.0] };
    n.rel[7] = NeighborRel { p: [3.0, 3.0], v: [3.0, 3.0] }; // past count: zeroed
                                                             // wrong size, NaN, count: refused, nothing sent
    assert_eq!(swarm_publish(p, ptr(&n), 1063), SwarmStatus::InvalidArgument);
    assert!(last_error().contains("1064 bytes"), "{}", last_error());
    assert_eq!(
        swarm_publish(p, ptr(&Odometry::default()), std::mem::size_of::<Odometry>()),
        SwarmStatus::InvalidArgument
    );
    let mut bad = n;
    bad.rel[0].p[1] = f64::NAN;
    assert_eq!(swarm_publish(p, ptr(&bad), std::mem::size_of::<Neighbors>()), SwarmStatus::InvalidArgument);
    assert!(last_error().contains("rel[0].p") && last_error().contains("finite"), "{}", last_error());
    bad = n;
    bad.count = 40;
    assert_eq!(swarm_publish(p, ptr(&bad), std::mem::size_of::<Neighbors>()), SwarmStatus::InvalidArgument);
    assert_eq!(swarm_publish(p, null(), std::mem::size_of::<Neighbors>()), SwarmStatus::NullPointer);

    let before = swarm_monotonic_ns();
    assert_eq!(swarm_publish(p, ptr(&n), std::mem::size_of::<Neighbors>()), SwarmStatus::Ok, "{}", last_error());
    assert_eq!(swarm_last_error_is_empty(), true);
    assert_eq!(swarm_wait(s, 5_000_000_000), SwarmStatus::Ok, "the publish notified");
    let mut got = Neighbors::default();
    let mut received = 0;
    assert_eq!(swarm_receive_latest(s, mut_ptr(&mut got), 100, &mut received), SwarmStatus::InvalidArgument);
    assert_eq!(
        swarm_receive_latest(s, mut_ptr(&mut got), std::mem::size_of::<Neighbors>(), &mut received),
        SwarmStatus::Ok
    );
    assert_eq!(received, 1);
    // stamped: seq from 0, source = the robot, publish time now; the caller's sample time kept
    assert_eq!((got.header.seq, got.header.source, got.header.sample_time_ns), (0, 3, 40_000_000));
    assert!(got.header.publish_time_ns >= before && got.header.publish_time_ns <= swarm_monotonic_ns());
    assert_eq!(got.rel[0], n.rel[0]);
    assert_eq!(got.rel[7], NeighborRel::default());
    // nothing new: received = 0, out untouched
    got.count = 99;
    assert_eq!(
        swarm_receive_latest(s, mut_ptr(&mut got), std::mem::size_of::<Neighbors>(), &mut received),
        SwarmStatus::Ok
    );
    assert_eq!((received, got.count), (0, 99));
    assert_eq!(swarm_wait(s, 1_000_000), SwarmStatus::Timeout);
    let mut alive = 7;
    assert_eq!(swarm_publisher_alive(s, &mut alive), SwarmStatus::Ok);
    assert_eq!(alive, 1);
    swarm_publisher_destroy(p);
    assert_eq!(swarm_publisher_alive(s, &mut alive), SwarmStatus::Ok);
    assert_eq!(alive, 0);
    swarm_subscriber_destroy(s);
}

fn swarm_last_error_is_empty() -> bool {
    last_error().is_empty()
}

#[test]
fn handles_refuse_other_threads() {
    let dom = Domain::open("c");
    let mut s = null_mut();
    assert_eq!(swarm_subscriber_create(dom.0, SWARM_STREAM_TRUTH, 0, &mut s), SwarmStatus::Ok);
    let (d, sub) = (dom.0 as usize, s as usize);
    let (a, b, msg) = std::thread::spawn(move || {
        let mut p = null_mut();
        let a = swarm_publisher_create(d as *mut SwarmDomain, SWARM_STREAM_COMMAND, 0, &mut p);
        let b = swarm_wait(sub as *mut SwarmSubscriber, 0);
        (a, b, last_error())
    })
    .join()
    .unwrap();
    assert_eq!((a, b), (SwarmStatus::WrongThread, SwarmStatus::WrongThread));
    assert!(msg.contains("another thread"), "{msg}");
    swarm_subscriber_destroy(s);
}

#[test]
fn the_waits_give_the_run_info_each_new_tick_once_and_the_end() {
    let dom = Domain::open("d");
    let mut info = RunInfo::default();
    // no run: the wait runs out
    assert_eq!(
        swarm_wait_run_info(dom.0, 30_000_000, mut_ptr(&mut info), std::mem::size_of::<RunInfo>()),
        SwarmStatus::Timeout
    );
    assert_eq!(swarm_wait_run_info(dom.0, 0, mut_ptr(&mut info), 3), SwarmStatus::InvalidArgument);
    let mut truth = null_mut();
    assert_eq!(swarm_subscriber_create(dom.0, SWARM_STREAM_TRUTH, 0, &mut truth), SwarmStatus::Ok);
    let mut t = Truth::default();
    let size = std::mem::size_of::<Truth>();
    // no world yet: not the end, a timeout
    assert_eq!(swarm_wait_tick(truth, 20, 10_000_000, mut_ptr(&mut t), size), SwarmStatus::Timeout);
    assert_eq!(swarm_wait_tick(truth, 0, 0, mut_ptr(&mut t), size), SwarmStatus::InvalidArgument);
    assert_eq!(swarm_wait_tick(truth, 20, 0, mut_ptr(&mut t), size - 8), SwarmStatus::InvalidArgument);
    {
        // a world and a launcher in this process, by the runtime's own ports
        let cfg = ipc::domain_config(&dom.1).unwrap();
        let node = ipc::create_node(&cfg, "world").unwrap();
        let info_pub = ipc::run_info_publisher(&node).unwrap();
        info_pub
            .publish(RunInfo { control_period_ns: 20, dt_ns: 1, robots: 6, r_d: 2.0, ..Default::default() })
            .unwrap();
        assert_eq!(
            swarm_wait_run_info(dom.0, 5_000_000_000, mut_ptr(&mut info), std::mem::size_of::<RunInfo>()),
            SwarmStatus::Ok,
            "{}",
            last_error()
        );
        assert_eq!((info.control_period_ns, info.robots, info.r_d), (20, 6, 2.0));
        let world = ipc::truth_publisher(&node).unwrap();
        for k in 0..45u64 {
            world
                .publish_with(
                    Truth {
                        header: Header { sample_time_ns: k, ..Default::default() },
                        count: 6,
                        ..Default::default()
                    },
                    k % 20 == 0,
                )
                .unwrap();
        }
        // the newest tick among the samples: 40 (0 and 20 went by unread)
        assert_eq!(
            swarm_wait_tick(truth, 20, 5_000_000_000, mut_ptr(&mut t), size),
            SwarmStatus::Ok,
            "{}",
            last_error()
        );
        assert_eq!(t.header.sample_time_ns, 40);
        // each tick once
        assert_eq!(swarm_wait_tick(truth, 20, 10_000_000, mut_ptr(&mut t), size), SwarmStatus::Timeout);
        world
            .publish(Truth { header: Header { sample_time_ns: 60, ..Default::default() }, ..Default::default() })
            .unwrap();
        assert_eq!(swarm_wait_tick(truth, 20, 5_000_000_000, mut_ptr(&mut t), size), SwarmStatus::Ok);
        assert_eq!(t.header.sample_time_ns, 60);
    }
    // the world left: the end
    assert_eq!(swarm_wait_tick(truth, 20, 5_000_000_000, mut_ptr(&mut t), size), SwarmStatus::Ended);
    assert!(last_error().contains("no publisher any more"), "{}", last_error());
    // a neighbours subscriber has no ticks of its own
    let mut nb = null_mut();
    assert_eq!(swarm_subscriber_create(dom.0, SWARM_STREAM_NEIGHBORS, 0, &mut nb), SwarmStatus::Ok);
    assert_eq!(swarm_wait_tick(nb, 20, 0, mut_ptr(&mut t), size), SwarmStatus::InvalidArgument);
    swarm_subscriber_destroy(nb);
    swarm_subscriber_destroy(truth);
}
