use super::*;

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
