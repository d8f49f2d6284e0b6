//! `swarm run --rt-priority N --cpus LIST`: the world and the relative sensor really run under
//! SCHED_FIFO at N, with their memory locked, on the CPUs asked (read from outside, by their
//! pids in `run.json`); bad values and a missing privilege are refused with a message that says
//! what to do, and leave nothing behind.

mod support;

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use swarm_launch::{RealTime, RunOptions};
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;
use swarm_runtime::protocol::realtime::{allowed_cpus, scheduler_of, CpuList};

/// `VmLck` of /proc/PID/status (kB).
fn locked_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmLck:")).expect("a VmLck line");
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// `run.json` once it says `running` (every child connected, so each applied its settings).
fn running_record(dir: &Path, run: &std::thread::ScopedJoinHandle<'_, impl Sized>) -> serde_json::Value {
    loop {
        if let Ok(text) = std::fs::read_to_string(dir.join("run.json")) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
                if v["status"] == "running" {
                    return v;
                }
            }
        }
        assert!(!run.is_finished(), "the run ended before it was running");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn pid_of(record: &serde_json::Value, name: &str) -> u32 {
    let children = record["children"].as_array().expect("children in run.json");
    let c = children.iter().find(|c| c["name"] == name).unwrap_or_else(|| panic!("no {name} in {children:?}"));
    c["pid"].as_u64().unwrap() as u32
}

#[test]
fn world_and_sensor_run_under_sched_fifo_locked_on_the_cpus_asked() {
    let mut sc = Scenario::paper_sim();
    sc.robots = 2;
    sc.duration_s = 600.0; // stopped by the flag below, once checked
    let prep = sc.prepare().unwrap();
    let opts = RunOptions {
        record: false,
        realtime: RealTime { priority: Some(1), cpus: Some(CpuList(vec![0])) },
        ..support::opts(Stepping::Realtime, "rt-fifo")
    };
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        let run = s.spawn(|| swarm_launch::run(&prep, &opts, &stop));
        let record = running_record(&opts.out, &run);
        for name in ["world", "relative_sensor"] {
            let pid = pid_of(&record, name);
            let (policy, priority, cpus) = scheduler_of(pid).unwrap();
            assert_eq!((policy, priority), (libc::SCHED_FIFO, 1), "{name} (pid {pid}) is not SCHED_FIFO 1");
            assert_eq!(cpus, vec![0], "{name} is pinned to CPU 0");
            assert!(locked_kib(pid) > 0, "{name} has no locked memory");
        }
        let agent = pid_of(&record, "robot_agent-0");
        let (policy, _, cpus) = scheduler_of(agent).unwrap();
        assert_eq!(policy, libc::SCHED_OTHER, "agents stay time-shared");
        assert_eq!(cpus, allowed_cpus(), "agents are not pinned with a single CPU");
        assert_eq!(locked_kib(agent), 0);
        stop.store(true, Ordering::SeqCst);
        let out = run.join().unwrap().expect("the run ends cleanly");
        assert!(out.interrupted);
        assert_eq!(out.summary.robots, 2);
    });
    let log = std::fs::read_to_string(opts.out.join("logs").join("world.log")).unwrap();
    assert!(log.contains("world: real-time settings: SCHED_FIFO priority 1, memory locked, on CPU 0"), "{log}");
    support::assert_clean(&opts.domain);
}

/// `swarm run` (lockstep, 1 s, no recording) in a domain and directory of its own, with `extra`
/// flags, optionally under `setpriv` without the capability `drop` and a memory-lock limit of 0.
fn swarm_run(tag: &str, extra: &[&str], drop: Option<&str>) -> (Output, String) {
    support::bin_dir();
    let domain = support::domain(tag);
    let out = support::run_dir(tag);
    let swarm = env!("CARGO_BIN_EXE_swarm");
    let mut args: Vec<String> =
        ["run", "--mode", "lockstep", "--robots", "2", "--duration", "1", "--no-record", "--domain", &domain]
            .iter()
            .map(|s| s.to_string())
            .collect();
    args.extend(["--out".to_string(), out.to_string_lossy().into_owned()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut cmd = match drop {
        Some(cap) => {
            support::require_tool("setpriv");
            let mut c = Command::new("setpriv");
            c.arg("--bounding-set").arg(format!("-{cap}")).arg("--").arg(swarm);
            // SAFETY: setrlimit is async-signal-safe.
            unsafe {
                c.pre_exec(|| {
                    let zero = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
                    libc::setrlimit(libc::RLIMIT_MEMLOCK, &zero);
                    Ok(())
                });
            }
            c
        }
        None => Command::new(swarm),
    };
    let output = cmd.args(&args).output().expect("swarm runs");
    (output, domain)
}

#[test]
fn a_lockstep_run_with_rt_priority_and_cpus_succeeds_and_equals_sim() {
    let (out, domain) = swarm_run("rt-cli", &["--rt-priority", "1", "--cpus", "0", "--json"], None);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut sc = Scenario::paper_sim();
    sc.robots = 2;
    sc.duration_s = 1.0;
    let sim = swarm_sim::run(&sc.prepare().unwrap(), None, false).unwrap().0;
    assert_eq!(s["trajectory_digest"], sim.trajectory_digest, "the settings change no result");
    support::assert_clean(&domain);
}

#[test]
fn bad_values_and_missing_privileges_are_refused_with_what_to_do() {
    let cpus = allowed_cpus();
    let beyond = (cpus.iter().max().unwrap() + 1).to_string();
    let cases: Vec<(Vec<&str>, Option<&str>, Vec<&str>)> = vec![
        (vec!["--rt-priority", "0"], None, vec!["--rt-priority `0`: must be a number in 1..=99"]),
        (vec!["--rt-priority", "100"], None, vec!["must be a number in 1..=99"]),
        (vec!["--cpus", "1-0"], None, vec!["--cpus `1-0`: range 1-0 runs backwards"]),
        (vec!["--cpus", "0,0"], None, vec!["CPU 0 is listed twice"]),
        (vec!["--cpus", &beyond], None, vec!["is not available here (this process may run on CPUs"]),
        (
            vec!["--rt-priority", "1"],
            Some("sys_nice"),
            vec!["SCHED_FIFO is not permitted (EPERM", "CAP_SYS_NICE", "limits.conf"],
        ),
        (vec!["--rt-priority", "1"], Some("ipc_lock"), vec!["mlockall", "RLIMIT_MEMLOCK is 0 kB", "CAP_IPC_LOCK"]),
    ];
    for (i, (flags, drop, says)) in cases.into_iter().enumerate() {
        let (out, domain) = swarm_run(&format!("rt-bad-{i}"), &flags, drop);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flags:?} (without {drop:?}) succeeded");
        for s in says {
            assert!(err.contains(s), "{flags:?} (without {drop:?}): wanted `{s}` in:\n{err}");
        }
        assert!(!err.contains("panicked"), "{err}");
        support::assert_clean(&domain);
    }
}
