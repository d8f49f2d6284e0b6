//! Outside publishers in place of the simulated ones: the Python example sensor end to end, the
//! start-up wait, malformed and silent inputs, exclusive publishers, inspection, and the HIL
//! harness. Real processes, one domain per test, nothing left behind.

mod support;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use support::{assert_clean, NO_STOP};
use swarm_hil::Hil;
use swarm_launch::RunOptions;
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::model::scenario::{Scenario, Source, StartSpec};
use swarm_runtime::model::Stepping;
use swarm_runtime::wire::msg::{
    Command as Cmd, Header, Odometry, FLAG_ACTIVE, FLAG_FALLBACK_BRAKE, FLAG_FALLBACK_HOLD, NEIGHBOR_CAPACITY,
};

fn opts(mode: Stepping, tag: &str) -> RunOptions {
    RunOptions { external_timeout: Duration::from_secs(60), record: false, ..support::opts(mode, tag) }
}

fn python_sensor(domain: &str, robot: usize) -> std::process::Child {
    support::python_neighbor_sensor(domain, robot, Stdio::piped())
}

#[test]
fn python_sensor_drives_robot_0s_neighbours_in_lockstep_as_the_simulation_would() {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    // a loaded machine may delay Python by seconds; lock-step must not depend on it
    sc.timing.lockstep_input_timeout_s = 60.0;
    let (reference, _) = swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap();
    sc.set_source(RobotTopic::Neighbors, 0, Source::External);
    let prep = sc.prepare().unwrap();
    let mut o = opts(Stepping::Lockstep, "py-ls");
    o.record = true; // the recorder takes the Python sensor's samples like any other
                     // the sensor may come first: it waits for the world
    let mut sensor = python_sensor(&o.domain, 0);
    let out = swarm_launch::run(&prep, &o, &NO_STOP);
    let st = sensor.wait().unwrap(); // it leaves when the world's truth publisher does
    let mut err = String::new();
    std::io::Read::read_to_string(sensor.stderr.as_mut().unwrap(), &mut err).unwrap();
    let out = out.unwrap_or_else(|e| panic!("{e}\nsensor: {err}"));
    assert!(st.success(), "the Python sensor failed: {err}");
    let s = &out.summary;
    // normal range: every robot passed, no collision, no boundary contact; and in fact the very
    // trajectory of the all-simulated run (Python computes the same floats)
    assert_eq!((s.collisions, s.passed, s.dt_all_min), (0, 6, 0.0), "{s:?}");
    assert_eq!(s.trajectory_digest, reference.trajectory_digest, "Python-driven run differs from the simulation");
    assert!(out.input_report.is_empty(), "{:?}", out.input_report);
    let a0 = support::child_stats(&out.run_dir, "robot_agent-0");
    let loops = a0["loops"].as_f64().unwrap();
    assert!(loops > 1000.0, "{loops}");
    // Python answered the ticks (the equal digest says: every tick while robot 0 was active;
    // after it passed, its idle agent's ticks need no answer)
    assert!(a0["node"]["neighbors"]["received"].as_f64().unwrap() > 1000.0, "{a0}");
    assert_eq!(a0["node"]["neighbors"]["rejected"], 0.0);
    assert_eq!(a0["node"]["fallback_brake_ticks"], 0.0);
    // the relative sensor stood aside for robot 0: 5 robots per truth sample it sensed
    let rs = support::child_stats(&out.run_dir, "relative_sensor");
    assert_eq!(rs["published"].as_f64().unwrap(), 5.0 * rs["loops"].as_f64().unwrap());
    assert!(err.contains("published"), "{err}");
    let rec = support::child_stats(&out.run_dir, "recorder");
    assert_eq!(rec["node"]["lost"], 0.0, "{rec}");
    assert!(std::fs::metadata(out.run_dir.join("record.mcap")).unwrap().len() > 0);
    assert_clean(&o.domain);
}

#[test]
fn python_sensor_in_realtime_delivers_every_tick_without_rejections() {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = 3.0;
    sc.set_source(RobotTopic::Neighbors, 0, Source::External);
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Realtime, "py-rt");
    let mut sensor = python_sensor(&o.domain, 0);
    let out = swarm_launch::run(&prep, &o, &NO_STOP);
    let st = sensor.wait().unwrap();
    let out = out.unwrap_or_else(|e| panic!("{e}"));
    assert!(st.success());
    let a0 = support::child_stats(&out.run_dir, "robot_agent-0");
    // facts, not timing: samples arrived, none was malformed, commands went out
    assert!(a0["node"]["neighbors"]["received"].as_f64().unwrap() > 0.0);
    assert_eq!(a0["node"]["neighbors"]["rejected"], 0.0);
    assert!(a0["published"].as_f64().unwrap() > 0.0);
    assert_clean(&o.domain);
}

#[test]
fn a_missing_external_publisher_fails_the_start_naming_the_service() {
    let mut sc = Scenario::paper_sim();
    sc.set_source(RobotTopic::Neighbors, 2, Source::External);
    let prep = sc.prepare().unwrap();
    let mut o = opts(Stepping::Lockstep, "missing");
    o.external_timeout = Duration::from_secs(1);
    let err = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_err().to_string();
    assert!(err.contains("no publisher appeared on swarm/robot/2/neighbors"), "{err}");
    assert!(err.contains(&o.domain), "{err}");
    assert_clean(&o.domain);

    // the same from the command line: non-zero exit, the message, no panic
    let domain = support::domain("missing-cli");
    let out = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["run", "--mode", "lockstep", "--external", "odometry:1", "--external-timeout", "1", "--domain", &domain])
        .arg("--out")
        .arg(support::run_dir("missing-cli"))
        .env("PATH", std::env::var("PATH").unwrap_or_default())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("swarm/robot/1/odometry") && err.contains("within 1 s"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_clean(&domain);
}

fn quiet_scenario(duration_s: f64) -> Scenario {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = duration_s;
    // generous: the test publishes every tick, a loaded machine must not make it late
    sc.timing.lockstep_input_timeout_s = 30.0;
    sc
}

#[test]
fn malformed_samples_are_rejected_counted_and_survived() {
    let domain = support::domain("hil-bad");
    let hil = Hil::builder(quiet_scenario(2.0))
        .replace(RobotTopic::Neighbors, 0)
        .replace(RobotTopic::Odometry, 1)
        .bin_dir(support::bin_dir())
        .domain(&domain)
        .launch()
        .unwrap();
    let k_v = hil.prepared().scenario.controller.k_v;
    let period = hil.period_ns();
    let (cmd0, cmd1, odom0) =
        (hil.command_subscriber(0).unwrap(), hil.command_subscriber(1).unwrap(), hil.odometry_subscriber(0).unwrap());
    for k in 0..24u64 {
        let truth = hil.next_tick().unwrap();
        let t = truth.header.sample_time_ns;
        assert_eq!(t, k * period);
        // robot 0's odometry of this tick (the world waits here for robot 0's command)
        let od0 = hil.wait_for(&odom0, t).unwrap();
        assert_eq!(od0.header.sample_time_ns, t);
        // robot 1's odometry, from the truth; malformed at ticks 5 and 9
        let r1 = truth.robots[1];
        let mut o1 = Odometry {
            header: Header { sample_time_ns: t, ..Default::default() },
            p_hat: [r1.p[0] + r1.drift[0], r1.p[1] + r1.drift[1]],
            v_hat: r1.v,
            flags: FLAG_ACTIVE,
            _pad: 0,
        };
        match k {
            5 => {
                o1.v_hat[1] = f64::NAN;
                hil.publish_odometry(1, o1).unwrap();
            }
            9 => {
                o1.header.source = 4;
                hil.publish_odometry_raw(1, o1).unwrap();
            }
            _ => hil.publish_odometry(1, o1).unwrap(),
        }
        // robot 0's neighbours: each malformed case once
        let mut nb = hil.sense(&truth, 0);
        let bad = match k {
            4 => {
                nb.count = nb.count.max(1);
                nb.rel[0].p[0] = f64::NAN;
                hil.publish_neighbors(0, nb).unwrap();
                true
            }
            7 => {
                nb.count = NEIGHBOR_CAPACITY as u32 + 1;
                hil.publish_neighbors(0, nb).unwrap();
                true
            }
            10 => {
                nb.header = Header { seq: 1000, sample_time_ns: t - 2 * period, source: 0, ..Default::default() };
                hil.publish_neighbors_raw(0, nb).unwrap();
                true
            }
            13 => {
                nb.header = Header { seq: 1001, sample_time_ns: t, source: 3, ..Default::default() };
                hil.publish_neighbors_raw(0, nb).unwrap();
                true
            }
            _ => {
                hil.publish_neighbors(0, nb).unwrap();
                false
            }
        };
        let c0: Cmd = hil.wait_for(&cmd0, t).unwrap();
        assert_eq!(c0.header.sample_time_ns, t);
        if bad {
            // brakes on the odometry of this tick: v_c = 0, a_c = −k_v·v̂
            assert_eq!(c0.flags, FLAG_FALLBACK_BRAKE, "tick {k}: {c0:?}");
            assert_eq!(c0.v_c, [0.0, 0.0]);
            assert_eq!(c0.a_c, [-k_v * od0.v_hat[0], -k_v * od0.v_hat[1]], "tick {k}");
        } else {
            assert_eq!(c0.flags, 0, "tick {k}: {c0:?}");
            assert_eq!(c0.nbr_sample_time_ns, t);
        }
        let c1: Cmd = hil.wait_for(&cmd1, t).unwrap();
        if k == 5 || k == 9 {
            assert_eq!(c1.flags, FLAG_FALLBACK_HOLD, "tick {k}: {c1:?}");
            assert_eq!((c1.a_c, c1.v_c), ([0.0, 0.0], [0.0, 0.0]));
        } else {
            assert_eq!(c1.flags, 0, "tick {k}: {c1:?}");
            assert_eq!(c1.odom_sample_time_ns, t);
        }
    }
    drop((cmd0, cmd1, odom0));
    let out = hil.finish().unwrap();
    let a0 = &out.stats("robot_agent-0").expect("agent 0 stats").agent().expect("agent figures").counters;
    let nb = &a0.neighbors;
    for (key, got, n) in [
        ("rejected_neighbors_nonfinite", nb.rejected_nonfinite, 1),
        ("rejected_neighbors_over_capacity", nb.rejected_over_capacity, 1),
        ("rejected_neighbors_backwards", nb.rejected_backwards, 1),
        ("rejected_neighbors_wrong_source", nb.rejected_wrong_source, 1),
        ("rejected_neighbors", nb.rejected, 4),
        ("fallback_brake_ticks", a0.fallback_brake_ticks, 4),
        ("rejected_odometry", a0.odometry.rejected, 0),
    ] {
        assert_eq!(got, n, "{key}");
    }
    let a1 = &out.stats("robot_agent-1").expect("agent 1 stats").agent().expect("agent figures").counters;
    assert_eq!((a1.odometry.rejected_nonfinite, a1.odometry.rejected_wrong_source), (1, 1));
    assert_eq!(a1.fallback_hold_ticks, 2);
    let report = out.run.input_report.join("\n");
    assert!(
        report.contains(
            "robot 0: 4 neighbors sample(s) rejected (1 nonfinite, 1 over capacity, 1 backwards, 1 wrong source)"
        ),
        "{report}"
    );
    assert!(report.contains("robot 1: 2 odometry sample(s) rejected"), "{report}");
    // the agents survived to the end (the run was stopped by the harness, not by a failure)
    assert!(out.run.interrupted);
    assert!(out.stats("robot_agent-0").unwrap().loops >= 24);
    assert_clean(&domain);
}

/// Once robot 0 passed, the world no longer waits for its agent and runs ticks ahead of it; an
/// outside sensor answering the newest truth then stamps samples past the world's clock as the
/// agent last read it (CI's fresh clone: `1 ahead` with the Python sensor). The agent judges each
/// sample against the world's clock as it was when the sample arrived (the odometry, which the
/// world publishes before the truth the sensor answers): an honest sensor is never `ahead`.
#[test]
fn an_outside_sensor_ahead_of_an_idle_agent_is_never_rejected() {
    let domain = support::domain("hil-idle");
    let mut sc = quiet_scenario(6.0);
    // robot 0 starts 0.3 m before the finishing line, the others at their usual places
    let prep = sc.prepare().unwrap();
    let mut positions: Vec<[f64; 2]> = prep.starts.iter().map(|p| [p.x, p.y]).collect();
    let near_end = prep.tube.point(prep.tube.length() - 0.3);
    positions[0] = [near_end.x, near_end.y];
    sc.start = StartSpec::Positions { positions };
    let hil = support::hil(sc, RobotTopic::Neighbors, 0, &domain);
    let period = hil.period_ns();
    let truth_sub = hil.truth_subscriber().unwrap();
    // while robot 0 is active the world waits at every tick for its command: one answer per tick
    let passed_at = loop {
        let truth = hil.next_tick().unwrap();
        if truth.robots[0].active & FLAG_ACTIVE == 0 {
            break truth.header.sample_time_ns;
        }
        hil.publish_neighbors(0, hil.sense(&truth, 0)).unwrap();
        assert!(truth.header.sample_time_ns < 4_000_000_000, "robot 0 did not pass");
    };
    // then a slower sensor: the newest truth on every third tick, the world runs on meanwhile
    let mut last = passed_at;
    let mut answered = 0;
    while last < passed_at + 60 * period {
        truth_sub.wait(Duration::from_millis(50)).unwrap();
        let mut newest = None;
        truth_sub
            .drain(|tr| {
                let t = tr.header.sample_time_ns;
                if t > last && t % (3 * period) == 0 {
                    newest = Some(*tr);
                }
            })
            .unwrap();
        if let Some(truth) = newest {
            hil.publish_neighbors(0, hil.sense(&truth, 0)).unwrap();
            answered += 1;
            last = truth.header.sample_time_ns;
        }
    }
    drop(truth_sub);
    let out = hil.finish().unwrap();
    assert!(answered >= 5, "{answered} samples after robot 0 passed");
    let a0 = &out.stats("robot_agent-0").expect("agent 0 stats").agent().expect("agent figures").counters;
    assert_eq!((a0.neighbors.rejected, a0.neighbors.rejected_ahead), (0, 0), "{:?}", out.run.input_report);
    assert!(out.run.input_report.is_empty(), "{:?}", out.run.input_report);
    assert_clean(&domain);
}

#[test]
fn a_silent_sensor_is_detected_braked_for_and_reported() {
    let domain = support::domain("hil-silent");
    let mut sc = quiet_scenario(2.0);
    // each missed tick costs this much wall time; the published ones must come within it
    sc.timing.lockstep_input_timeout_s = 2.0;
    let hil = support::hil(sc, RobotTopic::Neighbors, 0, &domain);
    let cmd0 = hil.command_subscriber(0).unwrap();
    let silent = 5..9u64; // ticks without a sample
    for k in 0..12u64 {
        let truth = hil.next_tick().unwrap();
        let t = truth.header.sample_time_ns;
        if !silent.contains(&k) {
            hil.publish_neighbors(0, hil.sense(&truth, 0)).unwrap();
        }
        let c = hil.wait_for(&cmd0, t).unwrap();
        // ticks 5, 6: stale neighbours, still controlled; from the 3rd missed tick on: silent → brake
        let want = if (7..9).contains(&k) { FLAG_FALLBACK_BRAKE } else { 0 };
        assert_eq!(c.flags, want, "tick {k}: {c:?}");
    }
    drop(cmd0);
    let out = hil.finish().unwrap();
    let a0 = &out.stats("robot_agent-0").unwrap().agent().expect("agent figures").counters;
    assert_eq!(a0.neighbors.silent, 1);
    let first = a0.neighbors.silent_first_s.expect("silent_first_s");
    assert!((first - 0.14).abs() < 1e-9, "{first}");
    assert_eq!(a0.neighbors.stale, 2);
    assert_eq!(a0.fallback_brake_ticks, 2);
    let report = out.run.input_report.join("\n");
    assert!(report.contains("robot 0: neighbors went silent 1× (first at t = 0.140 s)"), "{report}");
    assert_clean(&domain);
}

#[test]
fn a_second_publisher_is_refused_and_list_and_echo_show_the_run() {
    let domain = support::domain("hil-excl");
    let hil = support::hil(quiet_scenario(2.0), RobotTopic::Neighbors, 0, &domain);
    hil.start().unwrap(); // the harness's publishers exist from here on
                          // the harness's own service, the relative_sensor's and the world's: one publisher each
    for (stream, robot, service) in [
        (RobotTopic::Neighbors, 0, "swarm/robot/0/neighbors"),
        (RobotTopic::Neighbors, 1, "swarm/robot/1/neighbors"),
        (RobotTopic::Odometry, 2, "swarm/robot/2/odometry"),
    ] {
        let e = hil.try_second_publisher(stream, robot).unwrap_err().to_string();
        assert!(e.contains(service) && e.contains("ExceedsMaxSupportedPublishers"), "{e}");
    }
    // swarm list sees the run: one publisher on every topic
    let out = Command::new(env!("CARGO_BIN_EXE_swarm")).args(["list", "--json", "--domain", &domain]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let row = |name: &str, pattern: &str| {
        rows.as_array().unwrap().iter().find(|r| r["name"] == name && r["pattern"] == pattern).cloned().unwrap()
    };
    let n0 = row("swarm/robot/0/neighbors", "publish-subscribe");
    assert_eq!((n0["type_name"].as_str(), n0["publishers"].as_u64()), (Some("swarm::Neighbors"), Some(1)));
    assert!(n0["subscribers"].as_u64().unwrap() >= 1);
    assert_eq!(row("swarm/world/truth", "publish-subscribe")["publishers"], 1);
    let info = row("swarm/run/info", "publish-subscribe");
    assert_eq!((info["type_name"].as_str(), info["publishers"].as_u64()), (Some("swarm::RunInfo"), Some(1)));
    let topics =
        rows.as_array().unwrap().iter().filter(|r| !r["name"].as_str().unwrap().starts_with("swarm/recorder/"));
    // truth, the run's information, and 3 topics per robot; each with its event service
    assert_eq!(topics.count(), 2 * (2 + 3 * 6), "{rows}");
    // swarm echo prints robot 0's commands as the run steps
    let mut echo = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["echo", "swarm/robot/0/command", "--count", "3", "--json", "--domain", &domain])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // the run goes on, unaffected
    let cmd0 = hil.command_subscriber(0).unwrap();
    let mut k = 0;
    while echo.try_wait().unwrap().is_none() {
        assert!(k < 1000, "swarm echo printed fewer than 3 samples in {k} ticks");
        let truth = hil.next_tick().unwrap();
        hil.publish_neighbors(0, hil.sense(&truth, 0)).unwrap();
        let c = hil.wait_for(&cmd0, truth.header.sample_time_ns).unwrap();
        assert_eq!(c.flags, 0);
        k += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
    let lines: Vec<serde_json::Value> = BufReader::new(echo.stdout.take().unwrap())
        .lines()
        .map(|l| serde_json::from_str(&l.unwrap()).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{lines:?}");
    let times: Vec<u64> = lines.iter().map(|l| l["header"]["sample_time_ns"].as_u64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    assert!(lines.iter().all(|l| l["header"]["source"] == 0 && l["service"] == "swarm/robot/0/command"));
    drop(cmd0);
    let out = hil.finish().unwrap();
    assert!(out.run.input_report.is_empty(), "{:?}", out.run.input_report);
    assert_clean(&domain);
}

#[test]
fn hil_can_be_robot_0s_agent() {
    // docs/FAULTS.md's example: the test is robot 0's controller (it brakes), the rest is simulated
    let domain = support::domain("hil-agent");
    let hil = support::hil(quiet_scenario(3.0), RobotTopic::Command, 0, &domain);
    let start = hil.prepared().starts[0];
    let mut last = None;
    for _ in 0..50 {
        let truth = hil.next_tick().unwrap();
        let r0 = truth.robots[0];
        hil.publish_command(
            0,
            Cmd {
                header: Header { sample_time_ns: truth.header.sample_time_ns, ..Default::default() },
                a_c: [-2.0 * r0.v[0], -2.0 * r0.v[1]],
                ..Default::default()
            },
        )
        .unwrap();
        last = Some(truth);
    }
    let truth = last.unwrap();
    let (p0, p1) = (truth.robots[0].p, truth.robots[1].p);
    assert_eq!([p0[0] - start.x, p0[1] - start.y], [0.0, 0.0], "robot 0 never moved");
    let s1 = hil.prepared().starts[1];
    let moved1 = ((p1[0] - s1.x).powi(2) + (p1[1] - s1.y).powi(2)).sqrt();
    // from rest, robot 1 covers ~0.2 m in the first second (0.196 m with the default filtered
    // feed-forward); a robot that is not simulated stays at 0
    assert!(moved1 > 0.1, "robot 1 is simulated and moves: {moved1} m in 1 s");
    let out = hil.finish().unwrap();
    assert!(out.stats("robot_agent-0").is_none(), "no robot_agent was started for robot 0");
    assert!(out.stats("robot_agent-1").is_some());
    assert_clean(&domain);
}

#[test]
fn readme_hil_example() {
    // docs/FAULTS.md's example, with this suite's binaries and a domain of its own
    let hil = support::hil(Scenario::paper_sim(), RobotTopic::Neighbors, 0, &support::domain("readme"));
    let commands = hil.command_subscriber(0).unwrap(); // before the start: sees every sample
    for k in 0..10 {
        let truth = hil.next_tick().unwrap(); // the world waits at this tick for us
        let mut nb = hil.sense(&truth, 0); // what the simulated sensor would publish
        if k == 5 {
            nb.count = 1;
            nb.rel[0].p[0] = f64::NAN;
        }
        hil.publish_neighbors(0, nb).unwrap();
        let cmd = hil.wait_for(&commands, truth.header.sample_time_ns).unwrap();
        assert_eq!(cmd.flags == FLAG_FALLBACK_BRAKE, k == 5);
    }
    drop(commands);
    let domain = hil.domain().to_string();
    let out = hil.finish().unwrap(); // summary so far + every process's statistics
    assert_eq!(out.stats("robot_agent-0").unwrap().agent().unwrap().counters.neighbors.rejected_nonfinite, 1);
    assert_clean(&domain);
}
