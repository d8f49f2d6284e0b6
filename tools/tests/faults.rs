//! Surviving faults with the real processes and real signals: a killed agent (fallback, run goes
//! on, restart), a killed world or sensor (clear error, results kept), SIGINT/SIGTERM and SIGKILL
//! of the launcher (clean stop, clean next run), injected faults (identical in lockstep and in
//! the simulation), and intruding publishers (refused, run unaffected). Every test asserts that
//! no process of its domain and no file of its domain is left.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use support::{assert_clean, events, json, kill, simulated_so_far, wait_for};
use swarm_launch::{RunOptions, RunRecord};
use swarm_record::{Recording, RECORD_FILE};
use swarm_runtime::ipc;
use swarm_runtime::model::faults::{FaultCounters, FaultEvent, FaultKind};
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;

fn opts(mode: Stepping, tag: &str) -> RunOptions {
    support::quiet_opts(mode, tag)
}

fn faults(dir: &Path) -> FaultCounters {
    serde_json::from_value(json(&dir.join("stats.json"))["faults"].clone()).unwrap()
}

/// Pid of the running child `name` (`world`, `relative_sensor`, `robot_agent-3`) from run.json.
fn child_pid(dir: &Path, name: &str) -> Option<u32> {
    let running = RunRecord::read(dir).ok()?.status == "running";
    running.then(|| support::child_pid(dir, name)).flatten()
}

fn find<'a>(ev: &'a [FaultEvent], robot: usize, what: &str) -> Option<&'a FaultEvent> {
    ev.iter().find(|e| e.robot == Some(robot) && e.event.as_str() == what)
}

/// Makes this test process the reaper of orphaned descendants (the children of a launcher we
/// SIGKILL), so that they do not linger as zombies.
fn become_subreaper() {
    // SAFETY: prctl with integer arguments.
    unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) };
}

fn reap(pid: u32) {
    let mut st = 0;
    // SAFETY: waitpid on a pid that is (at most) our orphaned descendant.
    unsafe { libc::waitpid(pid as i32, &mut st, libc::WNOHANG) };
}

#[test]
fn a_killed_agent_in_lockstep_gets_the_fallback_and_the_run_goes_on() {
    // a closed tube: no robot finishes, so every live agent answers every tick to the end
    let mut sc = Scenario::robotarium();
    sc.duration_s = 120.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Lockstep, "agent-ls");
    let dir = o.out.clone();
    let out = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &AtomicBool::new(false)));
        // mid-run: once the world has saved a snapshot
        wait_for("the first snapshot", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
        let pid = wait_for("agent 2", Duration::from_secs(10), || child_pid(&dir, "robot_agent-2"));
        kill(pid, libc::SIGKILL);
        h.join().unwrap()
    })
    .unwrap_or_else(|e| panic!("the run did not survive the agent's death: {e}"));
    // the world neither hung nor stopped early
    assert_eq!(out.summary.duration_s, 120.0);
    let ev = events(&dir);
    let died = find(&ev, 2, "agent_died").expect("agent_died event");
    assert!(died.detail.contains("signal 9"), "{died:?}");
    let fb = find(&ev, 2, "fallback").expect("fallback event");
    assert!(fb.detail.starts_with("brake"), "{fb:?}");
    // the fallback engages one command timeout (5 control periods) after the last command
    assert!(fb.t_s >= died.t_s - 1e-9 && fb.t_s <= died.t_s + 5.0 * 0.02 + 1e-9, "died {died:?}, fallback {fb:?}");
    assert!(find(&ev, 2, "command_resumed").is_none());
    let f = faults(&dir);
    assert_eq!((f.agent_deaths, f.fallbacks, f.agent_restarts), (1, 1, 0));
    assert!(f.fallback_steps > 0);
    assert_eq!(out.faults, f);
    // robot 2 braked to a standstill; every other agent answered every tick to the end
    let w = support::child_stats(&dir, "world");
    assert!(w["node"]["speed_final"][2].as_f64().unwrap() < 1e-6, "robot 2 still moves: {}", w["node"]);
    let ticks = (120.0f64 / 0.02).round();
    for j in (0..10).filter(|&j| j != 2) {
        assert_eq!(w["node"]["commands_from"][j].as_f64().unwrap(), ticks, "agent {j}");
    }
    assert!(w["node"]["commands_from"][2].as_f64().unwrap() < ticks);
    let rec = RunRecord::read(&dir).unwrap();
    assert_eq!(rec.status, "finished");
    assert_clean(&o.domain);
}

#[test]
fn a_frozen_agent_in_lockstep_is_given_up_after_the_wall_time_cap_and_taken_back() {
    // no launcher report this time: the agent lives but does not answer (SIGSTOP)
    let mut sc = Scenario::robotarium();
    sc.duration_s = 300.0;
    // the wall-time cap is far above any stall a loaded 2-core machine gives a live agent, so
    // that only the frozen one is given up; it costs the test once
    sc.watchdog.lockstep_wait_s = 3.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Lockstep, "agent-stop");
    let dir = o.out.clone();
    let out = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &AtomicBool::new(false)));
        let t_stop =
            wait_for("the first snapshot", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
        let pid = wait_for("agent 4", Duration::from_secs(10), || child_pid(&dir, "robot_agent-4"));
        kill(pid, libc::SIGSTOP);
        // the world goes on without it
        wait_for("the world to go on", Duration::from_secs(60), || {
            simulated_so_far(&dir).filter(|t| *t > t_stop + 20.0)
        });
        kill(pid, libc::SIGCONT);
        h.join().unwrap()
    })
    .unwrap_or_else(|e| panic!("the run did not survive a frozen agent: {e}"));
    assert_eq!(out.summary.duration_s, 300.0);
    let ev = &out.events;
    let gone = find(ev, 4, "agent_unresponsive").expect("agent_unresponsive");
    let fb = find(ev, 4, "fallback").expect("fallback");
    let back = find(ev, 4, "command_resumed").expect("command_resumed after SIGCONT");
    assert!(gone.t_s <= fb.t_s && fb.t_s < back.t_s, "{ev:?}");
    assert!(find(ev, 4, "agent_died").is_none());
    assert_eq!((out.faults.fallbacks, out.faults.commands_resumed, out.faults.agent_deaths), (1, 1, 0), "{ev:#?}");
    let w = support::child_stats(&dir, "world");
    let ticks = (300.0f64 / 0.02).round();
    for j in (0..10).filter(|&j| j != 4) {
        assert_eq!(w["node"]["commands_from"][j].as_f64().unwrap(), ticks, "agent {j}");
    }
    assert_clean(&o.domain);
}

#[test]
fn a_killed_agent_in_realtime_is_restarted_and_resumes_control() {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = 6.0;
    let prep = sc.prepare().unwrap();
    let mut o = opts(Stepping::Realtime, "agent-rt");
    o.restarts = 2;
    let dir = o.out.clone();
    let out = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &AtomicBool::new(false)));
        wait_for("the world to reach 1 s", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t >= 1.0));
        let pid = wait_for("agent 1", Duration::from_secs(10), || child_pid(&dir, "robot_agent-1"));
        kill(pid, libc::SIGKILL);
        h.join().unwrap()
    })
    .unwrap_or_else(|e| panic!("the run did not survive the agent's death: {e}"));
    assert_eq!(out.summary.duration_s, 6.0);
    let ev = events(&dir);
    let died = find(&ev, 1, "agent_died").expect("agent_died");
    let restarted = find(&ev, 1, "agent_restarted").expect("agent_restarted");
    let resumed = find(&ev, 1, "command_resumed").expect("command_resumed: the new agent's commands reached the world");
    assert!(restarted.t_s >= died.t_s && resumed.t_s >= died.t_s, "{ev:?}");
    let f = faults(&dir);
    assert_eq!((f.agent_deaths, f.agent_restarts, f.commands_resumed), (1, 1, 1));
    // the new agent ran to the end and wrote its statistics
    let a = support::child_stats(&dir, "robot_agent-1");
    assert!(a["published"].as_f64().unwrap() > 0.0);
    let log = std::fs::read_to_string(dir.join("logs").join("robot_agent-1.log")).unwrap();
    assert!(log.contains("restarting it"), "{log}");
    assert_clean(&o.domain);
}

#[test]
fn a_killed_world_stops_the_run_and_keeps_the_results_so_far() {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 60.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Realtime, "world-kill");
    let dir = o.out.clone();
    let err = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &AtomicBool::new(false)));
        wait_for("the world to reach 1 s", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t >= 1.0));
        kill(child_pid(&dir, "world").unwrap(), libc::SIGKILL);
        h.join().unwrap()
    })
    .expect_err("a run whose world died must fail")
    .to_string();
    assert!(err.contains("world was killed by signal 9"), "{err}");
    assert!(err.contains("summary.partial.json"), "the error does not say where the results are: {err}");
    let rec = RunRecord::read(&dir).unwrap();
    assert!(rec.status.starts_with("failed: ") && rec.status.contains("world"), "{rec:?}");
    assert_eq!(rec.summary.as_deref(), Some("summary.partial.json"));
    let partial: Summary = serde_json::from_value(json(&dir.join("summary.partial.json"))).unwrap();
    assert!(partial.duration_s >= 1.0 && partial.duration_s < 60.0, "{partial:?}");
    // the others stopped cleanly and wrote their statistics
    let stats = json(&dir.join("stats.json"));
    let names: Vec<&str> = stats["processes"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert!(names.contains(&"relative_sensor") && names.contains(&"robot_agent-0"), "{names:?}");
    let ev = events(&dir);
    assert!(ev.iter().any(|e| e.event == FaultKind::ProcessFailed && e.detail.contains("world")), "{ev:?}");
    assert_clean(&o.domain);
}

#[test]
fn a_killed_sensor_in_lockstep_stops_the_run_and_the_world_writes_its_summary() {
    let mut sc = Scenario::robotarium();
    sc.duration_s = 200.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Lockstep, "sensor-kill");
    let dir = o.out.clone();
    let err = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &AtomicBool::new(false)));
        wait_for("the first snapshot", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
        kill(child_pid(&dir, "relative_sensor").unwrap(), libc::SIGKILL);
        h.join().unwrap()
    })
    .expect_err("a run whose sensor died must fail")
    .to_string();
    assert!(err.contains("relative_sensor was killed by signal 9"), "{err}");
    let rec = RunRecord::read(&dir).unwrap();
    assert!(rec.status.starts_with("failed: ") && rec.status.contains("relative_sensor"), "{rec:?}");
    assert_eq!(rec.summary.as_deref(), Some("summary.json"));
    // the world was stopped while it waited for commands that could not come, and saved its summary
    let s: Summary = serde_json::from_value(json(&dir.join("summary.json"))).unwrap();
    assert!(s.duration_s > 0.0 && s.duration_s < 200.0, "{s:?}");
    assert_eq!(support::child_stats(&dir, "world")["node"]["stopped_early"], true);
    assert!(!dir.join("summary.partial.json").exists());
    assert_clean(&o.domain);
}

fn swarm_run(domain: &str, dir: &Path, extra: &[&str]) -> std::process::Child {
    support::bin_dir();
    Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["run", "--duration", "60", "--domain", domain, "--out"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_exit(child: &mut std::process::Child, limit: Duration) -> std::process::ExitStatus {
    wait_for("swarm to exit", limit, || child.try_wait().unwrap())
}

#[test]
fn sigint_and_sigterm_end_every_child_and_finish_the_files() {
    for (sig, tag) in [(libc::SIGINT, "sigint"), (libc::SIGTERM, "sigterm")] {
        let domain = support::domain(tag);
        let dir = support::run_dir(tag);
        let mut child = swarm_run(&domain, &dir, &[]);
        // far enough that every agent has sent commands (on a loaded machine the first partial
        // summary may come 40 ms in, before some agents' first command was recorded)
        wait_for("the run to be under way", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t >= 0.5));
        let pids: Vec<u32> = RunRecord::read(&dir).unwrap().children.iter().map(|c| c.pid).collect();
        assert_eq!(pids.len(), 9, "world, relative_sensor, 6 agents, recorder");
        kill(child.id(), sig);
        let st = wait_exit(&mut child, Duration::from_secs(30));
        let out = child.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        // 130: stopped by a signal (issue 10), the results written all the same
        assert_eq!(st.code(), Some(130), "{tag}: {st:?}\n{}", String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains("stopped early by a signal"), "{stdout}");
        let rec = RunRecord::read(&dir).unwrap();
        assert_eq!(rec.status, "interrupted");
        // the bound: every child ended within 2 s of the stop (measured by the launcher)
        let stop_s = rec.stop_s.unwrap();
        assert!(stop_s <= 2.0, "{tag}: children took {stop_s} s to stop");
        let s: Summary = serde_json::from_value(json(&dir.join("summary.json"))).unwrap();
        assert!(s.duration_s > 0.0 && s.duration_s < 60.0);
        let stats = json(&dir.join("stats.json"));
        assert_eq!(stats["processes"].as_array().unwrap().len(), 9, "every child wrote its statistics");
        // the recording was finished and reads back
        let rec = Recording::read(&dir.join(RECORD_FILE), |_, _| {}).unwrap_or_else(|e| panic!("{tag}: {e}"));
        assert!(!rec.truth.is_empty() && rec.commands.len() == 6, "{tag}: {} truth samples", rec.truth.len());
        for pid in pids {
            assert!(!Path::new(&format!("/proc/{pid}")).exists(), "{tag}: child {pid} still exists");
        }
        assert_clean(&domain);
    }
}

#[test]
fn after_sigkill_of_the_launcher_the_children_go_and_the_next_run_starts_cleanly() {
    become_subreaper();
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 2.0;
    let prep = sc.prepare().unwrap();
    let (reference, _) = swarm_sim::run(&prep, None, false).unwrap();
    // (a) the children die with the launcher (PR_SET_PDEATHSIG); (b) they are frozen and killed
    // too, leaving stale nodes and files that the next run must clean up
    for (tag, freeze) in [("lk-a", false), ("lk-b", true)] {
        let domain = support::domain(tag);
        let dir = support::run_dir(tag);
        let mut child = swarm_run(&domain, &dir, &[]);
        wait_for("the run to be under way", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
        let pids: Vec<u32> = RunRecord::read(&dir).unwrap().children.iter().map(|c| c.pid).collect();
        if freeze {
            pids.iter().for_each(|&p| kill(p, libc::SIGSTOP));
        }
        kill(child.id(), libc::SIGKILL);
        child.wait().unwrap();
        if freeze {
            pids.iter().for_each(|&p| kill(p, libc::SIGKILL));
        }
        // gone = reaped, not only without a command line: a dying process loses its memory (and
        // its cmdline) before it closes its files, and its node's lock goes with its files
        wait_for("the children to end", Duration::from_secs(30), || {
            pids.iter().for_each(|&p| reap(p));
            let reaped = pids.iter().all(|p| !Path::new(&format!("/proc/{p}")).exists());
            (reaped && support::processes_mentioning(&format!("--domain {domain}")).is_empty()).then_some(())
        });
        if !freeze {
            // the world noticed and stopped cleanly, saying why
            let w = support::child_stats(&dir, "world");
            assert!(w["events"].as_array().unwrap().iter().any(|e| e["event"] == "launcher_gone"), "{w}");
            assert!(dir.join("summary.json").exists());
        }
        let cfg = ipc::domain_config(&domain).unwrap();
        if freeze {
            assert!(!ipc::leftover_files(&domain).is_empty(), "a killed run leaves files behind");
            let r = ipc::cleanup_stale(&cfg).unwrap();
            assert_eq!(r.alive, 0);
        }
        // the next run in the same domain starts and is exact
        let mut o = opts(Stepping::Lockstep, &format!("{tag}-next"));
        o.domain = domain.clone();
        let out = swarm_launch::run(&prep, &o, &AtomicBool::new(false)).unwrap_or_else(|e| panic!("{tag}: {e}"));
        assert_eq!(out.summary.trajectory_digest, reference.trajectory_digest);
        let rec = RunRecord::read(&o.out).unwrap();
        assert!(rec.cleaned_files > 0, "{tag}: the next run found nothing to clean: {rec:?}");
        assert_clean(&domain);
    }
}

fn faulty_scenario() -> Scenario {
    Scenario { duration_s: 6.0, ..support::with_injected_faults(Scenario::paper_sim()) }
}

#[test]
fn injected_faults_are_bit_identical_in_lockstep_and_sim_and_counted() {
    let prep = faulty_scenario().prepare().unwrap();
    let (reference, _, report) = swarm_sim::run_report(&prep, None, false).unwrap();
    let (clean, _) =
        swarm_sim::run(&Scenario { duration_s: 6.0, ..Scenario::paper_sim() }.prepare().unwrap(), None, false).unwrap();
    assert_ne!(reference.trajectory_digest, clean.trajectory_digest, "the faults changed nothing");
    let c = &report.counters;
    assert!(c.neighbor_samples_dropped > 0 && c.neighbor_samples_delayed > 0 && c.neighbor_samples_noised > 0, "{c:?}");
    assert_eq!(c.odometry_frozen_steps, 500, "robot 1 frozen for 0.5 s of 1 ms steps");
    assert_eq!(c.agent_stalled_ticks, 15, "robot 2 stalled for 0.3 s of 20 ms ticks");
    assert_eq!((c.fallbacks, c.commands_resumed), (1, 1), "a 15-tick stall exceeds the 5-tick timeout");
    let names: Vec<(&str, Option<usize>)> = report.events.iter().map(|e| (e.event.as_str(), e.robot)).collect();
    for want in [
        ("odometry_frozen", Some(1)),
        ("odometry_resumed", Some(1)),
        ("agent_stalled", Some(2)),
        ("fallback", Some(2)),
        ("agent_resumed", Some(2)),
        ("command_resumed", Some(2)),
    ] {
        assert!(names.contains(&want), "{want:?} missing from {names:?}");
    }

    let o = opts(Stepping::Lockstep, "faults-ls");
    let out = swarm_launch::run(&prep, &o, &AtomicBool::new(false)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.summary.trajectory_digest, reference.trajectory_digest, "lockstep with faults differs from sim");
    assert_eq!(out.summary.dt_all_integral, reference.dt_all_integral);
    assert_eq!(&out.faults, c, "counters differ between the processes and sim");
    assert_eq!(out.events, report.events, "events differ between the processes and sim");
    assert_eq!(events(&o.out), report.events);
    assert_clean(&o.domain);
}

#[test]
fn injected_faults_show_in_a_realtime_run() {
    let mut sc = faulty_scenario();
    sc.duration_s = 4.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Realtime, "faults-rt");
    let out = swarm_launch::run(&prep, &o, &AtomicBool::new(false)).unwrap_or_else(|e| panic!("{e}"));
    let f = faults(&o.out);
    assert_eq!(out.faults, f);
    assert!(f.neighbor_samples_dropped > 0 && f.neighbor_samples_delayed > 0 && f.neighbor_samples_noised > 0, "{f:?}");
    assert_eq!(f.odometry_frozen_steps, 500);
    assert!(f.agent_stalled_ticks > 0 && f.fallbacks >= 1, "{f:?}");
    let ev = events(&o.out);
    for (what, robot) in [("odometry_frozen", 1), ("odometry_resumed", 1), ("agent_stalled", 2), ("fallback", 2)] {
        assert!(find(&ev, robot, what).is_some(), "{what} of robot {robot} missing: {ev:?}");
    }
    // the sensor's own statistics carry its counters
    let sensor = support::child_stats(&o.out, "relative_sensor");
    assert!(sensor["faults"]["neighbor_samples_dropped"].as_u64().unwrap() > 0);
    assert_clean(&o.domain);
}

fn intruder(program: &str, scenario: &Path, domain: &str, extra: &[&str]) -> (bool, String) {
    let run_dir: PathBuf = support::run_dir(&format!("intruder-{program}"));
    let out = Command::new(support::bin_dir().join(program))
        .arg("--scenario")
        .arg(scenario)
        .args(["--domain", domain, "--mode", "lockstep", "--standalone", "--run-dir"])
        .arg(&run_dir)
        .args(extra)
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn a_second_publisher_is_refused_and_the_run_is_unaffected() {
    let mut sc = Scenario::robotarium();
    sc.duration_s = 600.0;
    let prep = sc.prepare().unwrap();
    let n = sc.robots;
    let o = opts(Stepping::Lockstep, "intruder");
    let dir = o.out.clone();
    let stop = AtomicBool::new(false);
    let out = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &stop));
        wait_for("the run to be under way", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
        {
            // in-process: a node of our own in the running domain
            let cfg = ipc::domain_config(&o.domain).unwrap();
            let node = ipc::create_node(&cfg, "intruder").unwrap();
            for i in 0..n {
                for (what, r) in [
                    ("command", ipc::command_publisher(&node, i).map(|_| ())),
                    ("neighbors", ipc::neighbors_publisher(&node, i).map(|_| ())),
                    ("odometry", ipc::odometry_publisher(&node, i).map(|_| ())),
                ] {
                    let e = r.expect_err("a second publisher was accepted");
                    assert_eq!(e.kind(), ipc::IpcErrorKind::Port);
                    let msg = e.to_string();
                    assert!(msg.contains(&format!("swarm/robot/{i}/{what}")) && msg.contains("one publisher"), "{msg}");
                }
            }
            let e = ipc::truth_publisher(&node).expect_err("a second truth publisher was accepted");
            assert!(e.to_string().contains("swarm/world/truth"), "{e}");
        }
        // the process binaries, misconfigured to join the running swarm
        let scenario = dir.join("scenario.toml");
        for (program, extra, service) in [
            ("robot_agent", &["--robot", "3"][..], "swarm/robot/3/command"),
            ("relative_sensor", &[][..], "swarm/robot/0/neighbors"),
            ("world", &[][..], "swarm/world/truth"),
        ] {
            let (ok, err) = intruder(program, &scenario, &o.domain, extra);
            assert!(!ok, "{program} joined a running swarm as a second publisher");
            assert!(err.contains(service) && err.contains("one publisher"), "{program}: {err}");
            assert!(!err.contains("panicked"), "{program}: {err}");
        }
        // the run is still going
        assert!(!dir.join("summary.json").exists(), "the run ended before the intruders were done");
        stop.store(true, Ordering::SeqCst);
        h.join().unwrap()
    })
    .unwrap_or_else(|e| panic!("the run was disturbed: {e}"));
    assert!(out.interrupted);
    assert!(out.events.is_empty(), "{:?}", out.events);
    // unaffected: bit-identical to the simulation of the same length
    let mut same = prep.scenario.clone();
    same.duration_s = out.summary.duration_s;
    let (reference, _) = swarm_sim::run(&same.prepare().unwrap(), None, false).unwrap();
    assert_eq!(out.summary.trajectory_digest, reference.trajectory_digest);
    assert_clean(&o.domain);
}

#[test]
fn a_short_soak_reports_memory_and_latency_per_window() {
    support::bin_dir();
    let domain = support::domain("soak");
    let dir = support::run_dir("soak");
    let out = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["soak", "--robots", "4", "--duration", "5", "--every", "1", "--json", "--domain", &domain, "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let report: swarm_analysis::soak::SoakReport = serde_json::from_slice(&out.stdout).unwrap();
    // exit 3 when the verdict is not `ok` (a loaded machine may drift)
    let want = if report.verdict == "ok" { 0 } else { 3 };
    assert_eq!(out.status.code(), Some(want), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(report, serde_json::from_value(json(&dir.join("soak.json"))).unwrap());
    assert!(report.windows.len() >= 3, "{} windows", report.windows.len());
    for w in &report.windows {
        assert_eq!(w.memory.len(), 6, "memory of world, relative_sensor and 4 agents: {:?}", w.memory.keys());
        assert!(w.memory.values().all(|m| m.rss_kib > 0 && m.anon_kib > 0));
        assert!(w.commands > 0 && w.expected > 0);
        assert!(w.latency_p50_us > 0.0 && w.latency_max_us >= w.latency_p99_us);
    }
    assert!(report.delivery > 0.5, "{}", report.delivery);
    assert_eq!(report.anon_growth_kib.len(), 6);
    assert!(!report.verdict.is_empty());
    let csv = std::fs::read_to_string(dir.join("soak.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 6 * report.windows.len());
    assert_eq!(RunRecord::read(&dir).unwrap().status, "finished");
    assert_clean(&domain);
}

#[test]
fn a_soak_prints_one_row_per_window_in_the_order_of_its_json() {
    // the rows go through the live session (above the status line on a terminal)
    support::bin_dir();
    let domain = support::domain("soakrows");
    let dir = support::run_dir("soakrows");
    let out = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["soak", "--robots", "2", "--duration", "3", "--every", "1", "--domain", &domain, "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(matches!(out.status.code(), Some(0 | 3)), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains('\x1b'), "no terminal escapes when stdout is not a terminal: {text:?}");
    let report: swarm_analysis::soak::SoakReport = serde_json::from_value(json(&dir.join("soak.json"))).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let header = lines.iter().position(|l| l.contains("lat p50")).expect("the header row");
    let rows: Vec<&str> = lines[header + 1..]
        .iter()
        .map_while(|l| l.split_whitespace().next().filter(|t| t.parse::<f64>().is_ok()))
        .collect();
    let want: Vec<String> = report.windows.iter().map(|w| format!("{:.1}", w.t_s)).collect();
    assert_eq!(rows, want, "{text}");
    assert!(text.contains("verdict:"), "{text}");
    assert_clean(&domain);
}
