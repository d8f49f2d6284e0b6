use super::*;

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
    assert!(e.to_string().contains(&format!("swarm/robot/{MAX_ROBOTS}/command")), "{e}");
    assert!(e.to_string().contains("swarm/robot/1024/command"), "{e}");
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
