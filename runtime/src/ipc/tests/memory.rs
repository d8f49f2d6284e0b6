use super::*;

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
        // the truth segment alone is 39.2 MB since MAX_ROBOTS = 1024 (docs/CONTRACT.md, "What the
        // larger truth table costs"): a 100-robot run no longer fits Docker's default 64 MB
        // /dev/shm (`--shm-size 128m`; `swarm run` says so before it starts)
        let truth = data_segment_bytes(&TRUTH_QOS, core::mem::size_of::<crate::wire::msg::Truth>()) as u64;
        assert!((39_000_000..39_500_000).contains(&truth), "{truth}");
        assert!(shm_bytes < 96 << 20, "a 100-robot run takes more shared memory than measured (87 MiB)");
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
