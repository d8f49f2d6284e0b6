//! Who may command a robot, and the edges of a run's life (issue 10, items 3 and 9), with the
//! real processes: a stranger in a dead agent's command slot is refused (and the legitimate
//! restart is not); a killed launcher's run is marked `abandoned` by the next run; an agent that
//! dies before the start is named; two runs started at once in one domain: one runs, the other
//! is refused. Each test failed before issue 10; each leaves nothing of its domain behind.

mod support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use support::{assert_clean, child_pid, events, json, kill, simulated_so_far, wait_for};
use swarm_launch::{RunOptions, RunRecord};
use swarm_runtime::ipc;
use swarm_runtime::model::faults::FaultEvent;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;
use swarm_runtime::wire::msg::{Command as Cmd, Header};

fn opts(mode: Stepping, tag: &str) -> RunOptions {
    support::quiet_opts(mode, tag)
}

fn has(ev: &[FaultEvent], robot: usize, what: &str) -> bool {
    ev.iter().any(|e| e.robot == Some(robot) && e.event.as_str() == what)
}

/// Robot `robot`'s unauthorised commands in the world's statistics (the snapshot while it runs).
fn unauthorised(dir: &Path, robot: usize) -> u64 {
    let w = json(&dir.join("stats").join("world.json"));
    w["node"]["commands_rejected"][robot]["unauthorised"].as_u64().unwrap_or(0)
}

/// A paper-sim run (no noise, long) with robot 2's agent killed mid-run. With `restarts`
/// (realtime) the launcher restarts it and the run goes on 2 s of simulated time; without (lock-step), the
/// test, as a stranger, takes robot 2's command slot and drives it hard (3 m/s² sideways, within
/// a_max) until the world has refused 5 of its commands — asserting on every truth sample that
/// robot 2 never held that acceleration. Returns the run's outcome and options.
fn stranger_after_kill(tag: &str, restarts: u32) -> (swarm_launch::RunOutcome, RunOptions) {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = 600.0;
    let prep = sc.prepare().unwrap();
    // a restart is tried in realtime (a lock-step world may give a restarted agent up first)
    let mode = if restarts > 0 { Stepping::Realtime } else { Stepping::Lockstep };
    let o = RunOptions { restarts, ..opts(mode, tag) };
    let dir = o.out.clone();
    let stop = AtomicBool::new(false);
    let out = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &stop));
        wait_for("the first snapshot", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
        let pid = wait_for("agent 2", Duration::from_secs(10), || child_pid(&dir, "robot_agent-2"));
        kill(pid, libc::SIGKILL);
        if restarts > 0 {
            wait_for("the restart", Duration::from_secs(60), || {
                child_pid(&dir, "robot_agent-2").filter(|p| *p != pid).map(|_| ())
            });
            // and its commands are the robot's again: 2 s of simulated time after the restart
            let t = simulated_so_far(&dir).unwrap_or(0.0);
            wait_for("the run to go on", Duration::from_secs(120), || simulated_so_far(&dir).filter(|s| *s > t + 2.0));
        } else {
            // the launcher reaped it and told the world (run.json no longer lists it)
            wait_for("the launcher to see the death", Duration::from_secs(10), || {
                child_pid(&dir, "robot_agent-2").is_none().then_some(())
            });
            let cfg = ipc::domain_config(&o.domain).unwrap();
            // creating our node cleans the dead agent's resources: its slot is free
            let node = ipc::create_node(&cfg, "stranger").unwrap();
            let cmd = ipc::command_publisher(&node, 2).expect("the dead agent's slot is free");
            let truth = ipc::truth_subscriber(&node).unwrap();
            let period = 20_000_000;
            wait_for("the world to refuse the stranger", Duration::from_secs(60), || {
                truth.wait(Duration::from_millis(20)).unwrap();
                if let Some(t) = truth.latest().unwrap() {
                    assert_ne!(
                        t.robots[2].a,
                        [0.0, 3.0],
                        "the stranger drives robot 2 at t = {}",
                        t.header.sample_time_ns
                    );
                    let t = t.header.sample_time_ns;
                    let tick = t / period * period;
                    let c = Cmd {
                        header: Header { sample_time_ns: tick, ..Default::default() },
                        a_c: [0.0, 3.0],
                        ..Default::default()
                    };
                    cmd.publish(c).unwrap();
                }
                (unauthorised(&dir, 2) >= 5).then_some(())
            });
        }
        stop.store(true, Ordering::SeqCst);
        h.join().unwrap()
    })
    .unwrap_or_else(|e| panic!("the run did not survive: {e}"));
    (out, o)
}

/// Item 3: before, the world applied the stranger's commands to robot 2 (logged as
/// `command_resumed`): the robot was driven out of the tube. Now they are refused
/// (`unauthorised`), counted, reported, and the robot stays on the fallback (brake).
#[test]
fn a_stranger_in_a_dead_agents_command_slot_is_refused() {
    let (out, o) = stranger_after_kill("stranger", 0);
    let dir = &o.out;
    let ev = events(dir);
    assert!(has(&ev, 2, "agent_died") && has(&ev, 2, "fallback"), "{ev:?}");
    assert!(!has(&ev, 2, "command_resumed"), "a stranger's command was taken: {ev:?}");
    let rej = ev.iter().find(|e| e.robot == Some(2) && e.event.as_str() == "command_rejected").expect("event");
    assert!(rej.detail.starts_with("unauthorised: from process "), "{rej:?}");
    assert!(rej.detail.contains("not robot 2's registered publisher"), "{rej:?}");
    let w = support::child_stats(dir, "world");
    let r = &w["node"]["commands_rejected"][2];
    assert!(r["unauthorised"].as_u64().unwrap() >= 5 && r["total"] == r["unauthorised"], "{r}");
    let report = out.input_report.join("\n");
    assert!(report.contains("robot 2: ") && report.contains("unauthorised"), "{report}");
    assert_clean(&o.domain);
}

/// Item 3, the legitimate case: with `--restart` the launcher's replacement is robot 2's
/// publisher again (registered with the world before it starts): its commands are taken, none
/// is refused, and nobody else can take the slot.
#[test]
fn a_restarted_agent_is_the_robots_publisher_again() {
    let (out, o) = stranger_after_kill("restart-owner", 1);
    let ev = events(&o.out);
    assert!(has(&ev, 2, "agent_died") && has(&ev, 2, "agent_restarted") && has(&ev, 2, "command_resumed"), "{ev:?}");
    assert!(!ev.iter().any(|e| e.event.as_str() == "command_rejected"), "{ev:?}");
    let w = support::child_stats(&o.out, "world");
    assert_eq!(w["node"]["commands_rejected"][2]["total"], 0, "{}", w["node"]);
    assert!(out.input_report.iter().all(|l| !l.contains("unauthorised")), "{:?}", out.input_report);
    assert_eq!(out.faults.agent_restarts, 1);
    assert_clean(&o.domain);
}

fn swarm_run(domain: &str, dir: &Path, extra: &[&str]) -> Child {
    support::bin_dir();
    Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["run", "--no-record", "--domain", domain, "--out"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Item 9 (a): a launcher killed with SIGKILL leaves `run.json` saying `running`; the next run
/// in the domain marks it `abandoned` and says so.
#[test]
fn a_killed_launchers_run_is_marked_abandoned_by_the_next_run() {
    // orphaned children (their launcher killed) are ours to reap
    // SAFETY: prctl with integer arguments.
    unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) };
    let domain = support::domain("abandoned");
    let dir = support::run_dir("abandoned");
    let mut first = swarm_run(&domain, &dir, &["--duration", "60"]);
    wait_for("the run to be under way", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
    let pids: Vec<u32> = RunRecord::read(&dir).unwrap().children.iter().map(|c| c.pid).collect();
    kill(first.id(), libc::SIGKILL);
    first.wait().unwrap();
    // reaped, not just ended: a zombie's node looks alive to the next run
    let mut left = pids.clone();
    wait_for("the children to be reaped", Duration::from_secs(30), || {
        left.retain(|&p| {
            let mut st = 0;
            // SAFETY: waitpid on our orphaned descendant.
            unsafe { libc::waitpid(p as i32, &mut st, libc::WNOHANG) == 0 }
        });
        left.is_empty().then_some(())
    });
    assert_eq!(RunRecord::read(&dir).unwrap().status, "running", "what a killed launcher leaves");
    // the next run (through the library: `swarm run`'s status-line node would keep the domain's
    // files alive past its cleanup, a matter of its own)
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 0.2;
    let next = RunOptions { domain: domain.clone(), ..opts(Stepping::Lockstep, "abandoned-next") };
    swarm_launch::run(&sc.prepare().unwrap(), &next, &AtomicBool::new(false)).unwrap();
    let rec = RunRecord::read(&dir).unwrap();
    assert_eq!(rec.status, "abandoned");
    assert!(rec.error.unwrap().contains(&format!("the launcher (pid {})", first.id())));
    assert_eq!(RunRecord::read(&next.out).unwrap().status, "finished");
    assert_clean(&domain);
}

/// Item 9 (b): an agent that is ready, then dies before the start (here: while the launcher
/// waits for an outside publisher) is named with how it ended — before: "cannot send the start
/// time to robot_agent-1: Broken pipe".
#[test]
fn an_agent_that_dies_before_the_start_is_named() {
    let domain = support::domain("early-death");
    let dir = support::run_dir("early-death");
    let mut run = swarm_run(&domain, &dir, &["--mode", "lockstep", "--duration", "1", "--external", "neighbors:0"]);
    let mut stderr = BufReader::new(run.stderr.take().unwrap());
    let mut seen = String::new();
    // every child is ready once the launcher waits for the outside publisher
    while !seen.contains("waiting up to") {
        let mut line = String::new();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "swarm run ended early: {seen}");
        seen.push_str(&line);
    }
    let pid = child_pid(&dir, "robot_agent-1").expect("agent 1 runs");
    kill(pid, libc::SIGKILL);
    // dead (a zombie until the launcher reaps it) before the launcher may go on
    wait_for("agent 1 to die", Duration::from_secs(10), || {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        let state = stat.rsplit_once(") ").and_then(|(_, rest)| rest.chars().next());
        matches!(state, None | Some('Z' | 'X')).then_some(())
    });
    // the outside publisher appears: the launcher goes on to the start
    let cfg = ipc::domain_config(&domain).unwrap();
    let node = ipc::create_node(&cfg, "outside-sensor").unwrap();
    let publisher = ipc::neighbors_publisher(&node, 0).unwrap();
    // our node leaves once the run's processes are gone, so that the launcher can clean up
    wait_for("the run's processes to end", Duration::from_secs(60), || {
        support::processes_mentioning(&format!("--domain {domain} --mode")).is_empty().then_some(())
    });
    drop(publisher);
    drop(node);
    let st = run.wait().unwrap();
    std::io::Read::read_to_string(&mut stderr, &mut seen).unwrap();
    assert_eq!(st.code(), Some(1), "{seen}");
    assert!(seen.contains("robot_agent-1 died before the start: robot_agent-1 was killed by signal 9"), "{seen}");
    assert!(!seen.contains("Broken pipe") && !seen.contains("panicked"), "{seen}");
    assert!(RunRecord::read(&dir).unwrap().status.starts_with("failed: "));
    assert_clean(&domain);
}

/// Item 9 (c): two `swarm run` started at the same instant in one domain: exactly one runs, the
/// other is refused at once naming the one that holds the domain (before: both failed in 2 of 4
/// trials). The one that runs is then stopped with SIGINT (130).
#[test]
fn of_two_runs_started_at_once_in_one_domain_exactly_one_runs() {
    let domain = support::domain("twins");
    let dirs = [support::run_dir("twins-a"), support::run_dir("twins-b")];
    let mut runs: Vec<Child> = dirs.iter().map(|d| swarm_run(&domain, d, &["--duration", "120"])).collect();
    // the refused one ends at once; the other runs until stopped
    let refused = wait_for("one run to be refused", Duration::from_secs(120), || {
        (0..2).find(|&k| runs[k].try_wait().unwrap().is_some())
    });
    let running = 1 - refused;
    wait_for("the other to run", Duration::from_secs(120), || simulated_so_far(&dirs[running]).filter(|t| *t > 0.0));
    kill(runs[running].id(), libc::SIGINT);
    let outs: Vec<_> = runs.drain(..).map(|c| c.wait_with_output().unwrap()).collect();
    let err = |k: usize| String::from_utf8_lossy(&outs[k].stderr).into_owned();
    assert_eq!(outs[refused].status.code(), Some(1), "{}", err(refused));
    let holder = format!("is in use by another run (launcher pid {}", outs_pid(&dirs[running]));
    assert!(err(refused).contains(&holder), "no `{holder}` in: {}", err(refused));
    assert!(err(refused).contains(&dirs[running].display().to_string()), "{}", err(refused));
    assert_eq!(outs[running].status.code(), Some(130), "{}", err(running));
    assert_eq!(RunRecord::read(&dirs[running]).unwrap().status, "interrupted");
    assert!(!dirs[refused].join("run.json").exists(), "the refused run created its run directory");
    assert_clean(&domain);
}

/// The launcher pid of the run in `dir`.
fn outs_pid(dir: &Path) -> u32 {
    RunRecord::read(dir).unwrap().launcher_pid
}

/// The state letter of process `pid` (`/proc/<pid>/stat`): `T` stopped, `Z` zombie; `None` gone.
fn proc_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    stat.rsplit_once(") ").and_then(|(_, rest)| rest.chars().next())
}

/// Item 9 (d): in lock-step, an agent killed after it answered the tick the world still waits
/// on (for another agent) left that answer in the world's hands: once the world had given the
/// dead agent up, it took the answer as a resumption (`command_resumed`) and waited for the dead
/// agent again at the next tick, until `lockstep_wait_s` (1 kill in 7 stalled 10 s). Made
/// deterministic: agents 2 and 3 are frozen; the one ahead (the victim) is killed while the world
/// waits for the other (the blocker), which is then let go. Now a dead agent's answers are
/// dropped: no `command_resumed`, no stall, no `agent_unresponsive`.
#[test]
fn a_killed_agents_last_answer_is_no_resumption() {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = 600.0;
    sc.watchdog.lockstep_wait_s = 600.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Lockstep, "last-answer");
    let dir = o.out.clone();
    let stop = AtomicBool::new(false);
    let victim = std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&prep, &o, &stop));
        wait_for("the first snapshot", Duration::from_secs(60), || simulated_so_far(&dir).filter(|t| *t > 0.0));
        let cfg = ipc::domain_config(&o.domain).unwrap();
        let node = ipc::create_node(&cfg, "observer").unwrap();
        let subs = [ipc::command_subscriber(&node, 2).unwrap(), ipc::command_subscriber(&node, 3).unwrap()];
        // connected (a subscriber is connected at its publisher's next send) before the freeze
        wait_for("the agents' commands", Duration::from_secs(30), || {
            subs.iter().all(|s| s.latest().unwrap().is_some() || s.last().is_some()).then_some(())
        });
        let pids = [2, 3].map(|i| child_pid(&dir, &format!("robot_agent-{i}")).unwrap());
        pids.iter().for_each(|&p| kill(p, libc::SIGSTOP));
        wait_for("agents 2 and 3 to stop", Duration::from_secs(10), || {
            pids.iter().all(|&p| proc_state(p) == Some('T')).then_some(())
        });
        // their newest answers; the world waits at the tick after the older one
        let last = [0, 1].map(|k| subs[k].latest().unwrap().or(subs[k].last()).unwrap().header.sample_time_ns);
        let (v, b) = if last[0] >= last[1] { (0, 1) } else { (1, 0) };
        let tick = last[b] + 20_000_000;
        if last[v] < tick {
            // the victim answers the tick the world waits on, then is killed
            kill(pids[v], libc::SIGCONT);
            wait_for("the victim's answer", Duration::from_secs(30), || {
                subs[v].latest().unwrap();
                subs[v].last().filter(|c| c.header.sample_time_ns == tick).map(|_| ())
            });
        }
        kill(pids[v], libc::SIGKILL);
        let victim = [2, 3][v];
        wait_for("the launcher to see the death", Duration::from_secs(10), || {
            child_pid(&dir, &format!("robot_agent-{victim}")).is_none().then_some(())
        });
        // the world takes the news while it still waits for the blocker (a wait, not an assertion)
        std::thread::sleep(Duration::from_millis(500));
        kill(pids[b], libc::SIGCONT);
        drop(subs);
        drop(node);
        // before: the world waited for the dead agent again (up to lockstep_wait_s = 600 s)
        let t = simulated_so_far(&dir).unwrap_or(0.0);
        let began = Instant::now();
        let went_on = loop {
            if simulated_so_far(&dir).is_some_and(|s| s > t + 2.0) {
                break true;
            }
            if began.elapsed() > Duration::from_secs(60) {
                break false;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        stop.store(true, Ordering::SeqCst);
        h.join().unwrap().unwrap_or_else(|e| panic!("the run failed: {e}"));
        (victim, went_on)
    });
    let (victim, went_on) = victim;
    assert!(went_on, "the world stalled after robot {victim}'s agent was killed");
    let ev = events(&dir);
    assert!(has(&ev, victim, "agent_died"), "{ev:?}");
    assert!(!has(&ev, victim, "command_resumed"), "the dead agent's answer was taken as a resumption: {ev:?}");
    assert!(!ev.iter().any(|e| e.event.as_str() == "agent_unresponsive"), "{ev:?}");
    let w = support::child_stats(&dir, "world");
    assert_eq!(w["node"]["commands_rejected"][victim]["total"], 0, "{}", w["node"]);
    assert_clean(&o.domain);
}

/// A monitor (any node that is not a run's process: `swarm hz`, `swarm echo`, a HIL test) already
/// in the domain does not make `swarm run` refuse it as "in use by another run" (a `swarm hz`
/// started a moment before the run made it refuse on a fresh clone).
#[test]
fn a_monitor_already_in_the_domain_does_not_block_a_run() {
    let o = support::quiet_opts(Stepping::Lockstep, "monitor-first");
    let monitor = ipc::create_node(&ipc::domain_config(&o.domain).unwrap(), "monitor").unwrap();
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 0.2;
    let out = swarm_launch::run(&sc.prepare().unwrap(), &o, &support::NO_STOP);
    drop(monitor);
    let out = out.expect("the run goes on beside the monitor");
    assert!((out.summary.duration_s - 0.2).abs() < 1e-9, "{:?}", out.summary);
    // files under a node still living at the end are left to it (the launcher said so); ours
    ipc::remove_domain_files(&o.domain).unwrap();
    assert_clean(&o.domain);
}

/// `swarm run` under a shell whose open-file limit is `ulimit` (e.g. `-n 64`: soft and hard).
fn run_with_ulimit(ulimit: &str, tag: &str, robots: &str) -> (std::path::PathBuf, String, std::process::Output) {
    let domain = support::domain(tag);
    let out = support::run_dir(tag);
    let swarm = support::swarm_command().get_program().to_owned();
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit {ulimit} && exec \"$0\" \"$@\""))
        .arg(&swarm)
        .args([
            "run",
            "--mode",
            "lockstep",
            "--robots",
            robots,
            "--duration",
            "0.2",
            "--no-record",
            "--domain",
            &domain,
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    (out, domain, o)
}

/// Issue 26, deliverable 4: a run that needs more open files than the hard limit allows is
/// refused before anything is spawned, with exit code 2 and a message naming `ulimit -n`.
#[test]
fn a_too_low_open_file_limit_is_refused_before_anything_starts() {
    let (out, domain, o) = run_with_ulimit("-n 64", "ulimit-low", "10");
    let err = support::stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("open-file limit is 64 (hard limit 64)") && err.contains("ulimit -n"), "{err}");
    assert_eq!(err.lines().filter(|l| l.contains("error")).count(), 1, "one error line: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.join("logs").exists(), "nothing was spawned, no log exists");
    assert_clean(&domain);
}

/// A soft open-file limit below the need (the hard one above it) is raised by the launcher,
/// for itself and its children: the run goes through.
#[test]
fn a_low_soft_open_file_limit_is_raised() {
    let (_out, domain, o) = run_with_ulimit("-Sn 64", "ulimit-soft", "10");
    assert!(o.status.success(), "{}", support::stderr(&o));
    assert_clean(&domain);
}
