//! Items 4, 5 and 11 of issue 10: outside programs that die, that subscribe late, and that need
//! the run's start time (`swarm/run/info`).

use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use swarm_launch::RunOptions;
use swarm_runtime::ipc::{self, RobotTopic, TopicSubscriber};
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::model::Stepping;
use swarm_runtime::wire::msg::{
    Header, Neighbors, RunInfo, Truth, FLAG_FALLBACK_BRAKE, RUN_MODE_LOCKSTEP, SOURCE_SWARM,
};

use super::{quiet, support};

/// Waits (≤ `within`) for a sample of `sub` with `header.sample_time_ns >= t_ns`; panics saying
/// `what` otherwise.
fn wait_for_time<T: ipc::Message>(sub: &TopicSubscriber<T>, t_ns: u64, within: Duration, what: &str) -> T {
    let began = Instant::now();
    loop {
        if sub.has_sample_time(t_ns).unwrap() {
            return sub.last().unwrap();
        }
        assert!(began.elapsed() < within, "{what}: nothing of t >= {t_ns} ns within {within:?}");
        sub.wait(Duration::from_millis(20)).unwrap();
    }
}

/// Does `sub` bring a sample of time ≥ `t_ns` within `within`?
fn probe_reaches<T: ipc::Message>(sub: &TopicSubscriber<T>, t_ns: u64, within: Duration) -> bool {
    let began = Instant::now();
    while began.elapsed() < within {
        if sub.has_sample_time(t_ns).unwrap() {
            return true;
        }
        sub.wait(Duration::from_millis(20)).unwrap();
    }
    false
}

/// `swarm run` of `scenario` in lock-step in `domain` (run directory `out`, no recording) with
/// robot 0's neighbours from an outside sensor (waited for up to 120 s), its output piped.
fn run_with_outside_sensor(domain: &str, out: &std::path::Path, scenario: &std::path::Path) -> Child {
    support::swarm_command()
        .args(["run", "--mode", "lockstep", "--no-record", "--external", "neighbors:0", "--external-timeout", "120"])
        .args(["--domain", domain])
        .arg("--out")
        .arg(out)
        .arg(scenario)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Kills `child` (our own) with SIGKILL and reaps it.
fn kill(child: &mut Child) {
    // SAFETY: kill(2) on our own child's pid
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    let _ = child.wait();
}

/// Item 4: a lock-step run whose outside neighbour sensor (the Python example) is SIGKILLed
/// at t ≈ 1 s of its 4 s. Before, every later tick waited the full input timeout (30 s here: the
/// run would have taken ~1.6 h); now the agent finds the publisher dead, brakes at once, says
/// so live, and the run finishes.
pub fn killed_sensor() {
    let tag = "lost-sensor";
    let (domain, out) = (support::domain(tag), support::run_dir(tag));
    support::python_with_iceoryx2(); // made first: it may install a venv
    let scenario = support::temp_dir(tag).join("scenario.toml");
    std::fs::write(&scenario, quiet(4.0).to_toml()).unwrap();
    // the test's probe on truth (joins the domain first; outside nodes may)
    let probe_node = ipc::create_node(&ipc::domain_config(&domain).unwrap(), "probe").unwrap();
    let probe = ipc::truth_subscriber(&probe_node).unwrap();
    let mut run = run_with_outside_sensor(&domain, &out, &scenario);
    let sensor_log = support::temp_dir(tag).join("sensor.log");
    let mut sensor = support::python_neighbor_sensor(&domain, 0, std::fs::File::create(&sensor_log).unwrap());
    let log = || std::fs::read_to_string(&sensor_log).unwrap_or_default();
    // lock-step: the world cannot pass a tick the sensor has not answered, so it is alive here
    if !probe_reaches(&probe, 1_000_000_000, Duration::from_secs(150)) {
        kill(&mut sensor);
        kill(&mut run);
        panic!("the run never reached t = 1 s; the sensor said: {}", log());
    }
    kill(&mut sensor);
    drop((probe, probe_node));
    let began = Instant::now();
    while run.try_wait().unwrap().is_none() {
        if began.elapsed() > Duration::from_secs(180) {
            kill(&mut run);
            support::assert_clean(&domain);
            panic!("the run still waited for its dead outside sensor 180 s after it was killed");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = run.wait_with_output().unwrap();
    let (stdout, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{:?}: {stdout}\n{err}", o.status);
    // printed as it happened, by the launcher, from the agent; and in the end report
    assert!(err.contains("swarm: robot_agent-0: event") && err.contains("stream_lost"), "{err}");
    assert!(stdout.contains("robot 0: neighbors lost its outside publisher 1×"), "{stdout}");
    let events = support::json(&out.join("events.json"));
    let lost: Vec<_> =
        events.as_array().unwrap().iter().filter(|e| e["event"] == "stream_lost" && e["robot"] == 0).collect();
    assert_eq!(lost.len(), 1, "{events}");
    let t_lost = lost[0]["t_s"].as_f64().unwrap();
    assert!(t_lost >= 1.0, "{t_lost}");
    let a0 = support::child_stats(&out, "robot_agent-0");
    let nb = &a0["node"]["neighbors"];
    assert_eq!(nb["lost"], 1.0, "{a0}");
    assert_eq!(nb["lost_first_s"].as_f64(), Some(t_lost), "{a0}");
    // braked from the tick it was found lost, no stale tick first
    assert_eq!(nb["stale"], 0.0, "{a0}");
    assert!(a0["node"]["fallback_brake_ticks"].as_f64().unwrap() >= 1.0, "{a0}");
    assert_eq!(support::json(&out.join("run.json"))["status"], "finished");
    support::assert_clean(&domain);
}

/// Items 5 and 11: an outside sensor written in the order "publisher first, subscribers later", whose
/// truth and run-info subscribers come only after tick 0 went out: before, the world never
/// repeated tick 0, the agent waited out its input timeout and braked, and the run differed
/// from the simulation. Now the late subscribers get the current step (and the run's start
/// time), and the run is the simulation's, bit for bit.
pub fn late_subscriber() {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = 1.0;
    sc.timing.lockstep_input_timeout_s = 10.0;
    let (reference, _) = swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap();
    sc.set_source(RobotTopic::Neighbors, 0, Source::External);
    let prep = sc.prepare().unwrap();
    let o = RunOptions { record: false, ..support::opts(Stepping::Lockstep, "late-sub") };
    let domain = o.domain.clone();
    let cfg = ipc::domain_config(&domain).unwrap();
    // the probe proves tick 0 went out before the sensor subscribes
    let probe_node = ipc::create_node(&cfg, "probe").unwrap();
    let probe = ipc::truth_subscriber(&probe_node).unwrap();
    let node = ipc::create_node(&cfg, "late_sensor").unwrap();
    let publisher = ipc::neighbors_publisher(&node, 0).unwrap();
    let run = std::thread::spawn(move || swarm_launch::run(&prep, &o, &support::NO_STOP).map_err(|e| e.to_string()));
    wait_for_time(&probe, 0, Duration::from_secs(120), "the world never published tick 0");
    drop((probe, probe_node));
    // now, late: the run's information and the truth
    let info_sub = ipc::run_info_subscriber(&node).unwrap();
    let truth = ipc::truth_subscriber(&node).unwrap();
    let info: RunInfo = wait_for_time(&info_sub, 0, Duration::from_secs(30), "no swarm/run/info");
    assert_eq!(
        (info.header.source, info.dt_ns, info.control_period_ns, info.total_steps, info.robots, info.mode),
        (SOURCE_SWARM, 1_000_000, 20_000_000, sc.total_steps(), 6, RUN_MODE_LOCKSTEP),
        "{info:?}"
    );
    assert_eq!(info.r_d, sc.controller.r_d);
    assert!(info.t0_ns > 0, "{info:?}");
    let mut answered = 0u64;
    let mut last = None;
    let period = info.control_period_ns;
    // answer every control tick until the world leaves
    loop {
        truth.wait(Duration::from_millis(50)).unwrap();
        let mut newest: Option<Truth> = None;
        truth.drain(|t| newest = Some(*t)).unwrap();
        let Some(t) = newest else {
            if !truth.publisher_alive() {
                break;
            }
            continue;
        };
        let ts = t.header.sample_time_ns;
        if !ts.is_multiple_of(period) || last.is_some_and(|l| ts <= l) {
            continue;
        }
        let mut nb = Neighbors::default();
        let n = (t.count as usize).min(sc.robots);
        swarm_relative_sensor::sense(&t.robots[..n], 0, sc.controller.r_d, &mut Vec::new(), &mut nb);
        nb.header = Header { sample_time_ns: ts, ..Default::default() };
        publisher.publish(nb).unwrap();
        answered += 1;
        last = Some(ts);
    }
    drop((truth, info_sub, publisher, node));
    let out = run.join().unwrap().unwrap();
    assert!(answered > 10, "{answered}");
    let a0 = support::child_stats(&out.run_dir, "robot_agent-0");
    assert_eq!(a0["node"]["fallback_brake_ticks"], 0.0, "robot 0 braked (tick 0 missed?): {a0}");
    assert_eq!(out.summary.trajectory_digest, reference.trajectory_digest, "the run differs from the simulation");
    support::assert_clean(&domain);
}

/// The neighbour sample robot 0 would get from `t` (what the simulated sensor computes).
fn sensed(t: &Truth, robots: usize, r_d: f64) -> Neighbors {
    let mut nb = Neighbors::default();
    let n = (t.count as usize).min(robots);
    swarm_relative_sensor::sense(&t.robots[..n], 0, r_d, &mut Vec::new(), &mut nb);
    nb.header = Header { sample_time_ns: t.header.sample_time_ns, ..Default::default() };
    nb
}

/// The newest control-tick truth sample after `after` (waits ≤ 20 ms; `None`: none new).
fn next_tick(truth: &TopicSubscriber<Truth>, period: u64, after: Option<u64>) -> Option<Truth> {
    truth.wait(Duration::from_millis(20)).unwrap();
    let mut newest: Option<Truth> = None;
    truth.drain(|t| newest = Some(*t)).unwrap();
    newest.filter(|t| {
        let ts = t.header.sample_time_ns;
        ts.is_multiple_of(period) && after.is_none_or(|l| ts > l)
    })
}

/// Item 3 for an agent's inputs: robot 0's outside neighbour sensor (the Python example) is
/// SIGKILLed mid-run, and the test, a stranger, takes the freed slot and publishes plausible
/// neighbour sets for every tick. Before, the agent used them (it controlled again on the
/// stranger's data); now they are rejected as `unauthorised` — counted, evented with the
/// stranger's pid, reported — the stream is lost and robot 0 brakes; a stranger's living
/// publisher is not waited for either.
pub fn stranger_in_a_dead_sensors_slot() {
    let tag = "nbr-stranger";
    support::python_with_iceoryx2(); // made first: it may install a venv
    let mut sc = quiet(600.0);
    sc.set_source(RobotTopic::Neighbors, 0, Source::External);
    let prep = sc.prepare().unwrap();
    let o = RunOptions {
        record: false,
        external_timeout: Duration::from_secs(120),
        ..support::opts(Stepping::Lockstep, tag)
    };
    let (domain, dir) = (o.domain.clone(), o.out.clone());
    let cfg = ipc::domain_config(&domain).unwrap();
    let probe_node = ipc::create_node(&cfg, "probe").unwrap();
    let truth = ipc::truth_subscriber(&probe_node).unwrap();
    let commands = ipc::command_subscriber(&probe_node, 0).unwrap();
    let sensor_log = support::temp_dir(tag).join("sensor.log");
    let mut sensor = support::python_neighbor_sensor(&domain, 0, std::fs::File::create(&sensor_log).unwrap());
    let stop = AtomicBool::new(false);
    let (first_strange, cmds) = std::thread::scope(|s| {
        let run = s.spawn(|| swarm_launch::run(&prep, &o, &stop));
        if !probe_reaches(&truth, 500_000_000, Duration::from_secs(150)) {
            kill(&mut sensor);
            stop.store(true, Ordering::SeqCst);
            panic!("the run never reached t = 0.5 s: {:?}; the sensor said: {}", run.join(), log(&sensor_log));
        }
        kill(&mut sensor);
        // the dead sensor's publisher is cleaned up: its slot is free for anyone in the domain
        ipc::cleanup_stale(&cfg).unwrap();
        let stranger = ipc::neighbors_publisher(&probe_node, 0).expect("the dead sensor's slot is free");
        let period = 20_000_000;
        let (mut first, mut last, mut published) = (None, None, 0);
        // every tick until 20 ticks after the first stranger's sample
        while first.is_none_or(|f| last.is_none_or(|l| l < f + 20 * period)) {
            let Some(t) = next_tick(&truth, period, last) else { continue };
            stranger.publish(sensed(&t, sc.robots, sc.controller.r_d)).unwrap();
            published += 1;
            first.get_or_insert(t.header.sample_time_ns);
            last = Some(t.header.sample_time_ns);
        }
        let mut cmds = Vec::new();
        commands.drain(|c| cmds.push(*c)).unwrap();
        // our node leaves first, so that the launcher can clean the domain up
        drop((stranger, truth, commands, probe_node));
        stop.store(true, Ordering::SeqCst);
        let out = run.join().unwrap().unwrap_or_else(|e| panic!("the run failed: {e}"));
        // (the probe drains to the newest truth: on a loaded machine it may skip a tick, so the
        // stranger's samples span 20 ticks without being 20)
        assert!(published > 0, "the stranger published nothing");
        let report = out.input_report.join("\n");
        assert!(report.contains("robot 0: ") && report.contains("unauthorised"), "{report}");
        (first.unwrap(), cmds)
    });
    // robot 0 braked at every tick the stranger fed, on the dead sensor's last set
    let fed: Vec<_> = cmds.iter().filter(|c| c.header.sample_time_ns >= first_strange).collect();
    assert!(fed.len() >= 10, "{} commands after the stranger began", fed.len());
    for c in &fed {
        assert_ne!(c.flags & FLAG_FALLBACK_BRAKE, 0, "robot 0 did not brake at t = {}", c.header.sample_time_ns);
        assert!(c.nbr_sample_time_ns < first_strange, "a stranger's sample was used: {c:?}");
    }
    let a0 = support::child_stats(&dir, "robot_agent-0");
    let nb = &a0["node"]["neighbors"];
    assert!(nb["rejected_unauthorised"].as_u64().unwrap() >= 10, "{a0}");
    assert_eq!((nb["rejected"].clone(), nb["lost"].clone()), (nb["rejected_unauthorised"].clone(), 1.into()), "{a0}");
    assert_eq!(nb["timed_out"], 0, "a stranger's living publisher was waited for: {a0}");
    let events = support::json(&dir.join("events.json"));
    let refused: Vec<_> =
        events.as_array().unwrap().iter().filter(|e| e["event"] == "input_rejected" && e["robot"] == 0).collect();
    assert_eq!(refused.len(), 1, "one event per stranger: {events}");
    let detail = refused[0]["detail"].as_str().unwrap();
    assert!(detail.starts_with(&format!("unauthorised: neighbors from process {}", std::process::id())), "{detail}");
    support::assert_clean(&domain);
}

fn log(path: &std::path::Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// Item 2: an outside neighbour sensor that stays alive but stops publishing at tick 15 of 20
/// (it hangs). Every later tick still waits `lockstep_input_timeout_s` (docs/CONTRACT.md: a
/// shortcut would make a resumed program's first tick depend on wall time), but the stream going
/// silent is said live (`stream_silent`, before: nothing until the end), the robot brakes, and
/// the agent counts what the hang cost: exactly the 5 hung ticks timed out, whatever the
/// machine's load (the ticks before the hang are answered well within the 2 s).
pub fn hung_sensor() {
    let tag = "hung-sensor";
    let (domain, out) = (support::domain(tag), support::run_dir(tag));
    let mut sc = quiet(0.4);
    sc.timing.lockstep_input_timeout_s = 2.0;
    let scenario = support::temp_dir(tag).join("scenario.toml");
    std::fs::write(&scenario, sc.to_toml()).unwrap();
    let cfg = ipc::domain_config(&domain).unwrap();
    let node = ipc::create_node(&cfg, "hung_sensor").unwrap();
    let truth = ipc::truth_subscriber(&node).unwrap();
    let publisher = ipc::neighbors_publisher(&node, 0).unwrap();
    let run = run_with_outside_sensor(&domain, &out, &scenario);
    let (period, mut last, mut answered) = (20_000_000, None, 0);
    let began = Instant::now();
    // answer ticks 0..15, then only watch until the world leaves
    while truth.publisher_alive() || last.is_none() {
        assert!(began.elapsed() < Duration::from_secs(300), "the run did not end");
        let Some(t) = next_tick(&truth, period, last) else { continue };
        if answered < 15 {
            publisher.publish(sensed(&t, sc.robots, sc.controller.r_d)).unwrap();
            answered += 1;
        }
        last = Some(t.header.sample_time_ns);
    }
    drop((truth, publisher, node));
    let o = run.wait_with_output().unwrap();
    let (stdout, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{:?}: {stdout}\n{err}", o.status);
    assert!(err.contains("swarm: robot_agent-0: event") && err.contains("stream_silent"), "{err}");
    assert!(stdout.contains("robot 0: neighbors went silent 1×"), "{stdout}");
    let a0 = support::child_stats(&out, "robot_agent-0");
    let nb = &a0["node"]["neighbors"];
    assert_eq!(
        (nb["timed_out"].clone(), nb["silent"].clone(), nb["lost"].clone()),
        (5.into(), 1.into(), 0.into()),
        "{a0}"
    );
    assert!(nb["silent_first_s"].as_f64().is_some_and(|t| (t - 0.34).abs() < 1e-9), "tick 17: {a0}");
    // braked from the silent tick to the end (ticks 17..20)
    assert_eq!(a0["node"]["fallback_brake_ticks"], 3, "{a0}");
    support::assert_clean(&domain);
}
