//! Everything that crosses a process boundary, tried as an adversary would (issue 10): one row of
//! the table below per reproduced case. Each row is a test of its own (`cargo test --test
//! adversarial <row>`); each failed on the code before issue 10 and passes now. Real processes,
//! one domain per row, nothing left behind.

mod support;

#[path = "adversarial/outside.rs"]
mod outside;

use support::assert_clean;
use swarm_hil::{Hil, HilOutcome};
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::wire::msg::{Command as Cmd, Header, Truth, FLAG_FALLBACK_BRAKE};

/// The table: `row => function`. Each row becomes a `#[test]` named after it.
macro_rules! table {
    ($($(#[$m:meta])* $row:ident => $case:path;)*) => {
        $( $(#[$m])* #[test] fn $row() { $case() } )*
    };
}

table! {
    // 1. commands are validated by the world
    nan_command_never_reaches_the_plant => cases::nan_command;
    infinite_command_is_rejected => cases::inf_command;
    huge_command_above_a_max_is_rejected => cases::huge_command;
    lockstep_command_1ns_off_its_tick_is_rejected_and_the_run_goes_on => cases::off_tick_command;
    // 2. stamps from the future cannot poison a stream
    neighbour_stamp_u64_max_does_not_make_later_samples_go_backwards => cases2::stamp_u64_max;
    neighbour_stamp_10s_ahead_does_not_stall_a_lockstep_agent => cases2::stamp_10s_ahead;
    // 3. no hijack of an agent's input slots after its outside publisher died
    a_stranger_in_a_dead_outside_sensors_slot_is_refused_and_the_robot_brakes => outside::stranger_in_a_dead_sensors_slot;
    // 4. a dead outside stream stops being waited for; a hung one is said live and its cost counted
    killed_outside_sensor_is_not_waited_for_and_the_run_finishes => outside::killed_sensor;
    hung_outside_sensor_is_reported_live_and_its_timeouts_counted => outside::hung_sensor;
    // 5 and 11. late outside subscribers get the current step and the run's start time
    late_outside_subscribers_do_not_stall_the_start => outside::late_subscriber;
    // 6. config extremes are refused, not panicked on
    lockstep_wait_1e300_is_refused => config::lockstep_wait_huge;
    lockstep_input_timeout_1e300_is_refused => config::input_timeout_huge;
    external_timeout_1e300_is_refused => config::external_timeout_huge;
    external_robot_range_to_1e11_is_refused => config::external_range_huge;
    waypoints_1e5_m_apart_are_refused_at_once => config::waypoints_far;
    waypoints_1e308_are_refused_at_once => config::waypoints_huge;
    self_intersecting_tube_is_refused => config::self_intersecting;
    scenario_name_with_dot_dot_slash_is_refused => config::name_escape;
    scenario_name_with_control_characters_is_refused => config::name_control;
    scenario_name_of_50_mb_is_refused => config::name_huge;
    waypoint_with_3_numbers_is_refused => config::waypoint_3_numbers;
    duration_below_one_step_is_refused => config::duration_tiny;
    // 7. a run that loses data says so
    a_paused_recorder_loses_samples_and_the_run_says_so => recording::pause;
    a_forged_sequence_jump_is_not_millions_of_lost_samples => recording::forged_seq;
    a_killed_recorder_does_not_end_a_realtime_run_and_leaves_a_finished_mcap => recording::killed_realtime;
    a_killed_recorder_does_not_end_a_lockstep_run_and_leaves_a_finished_mcap => recording::killed_lockstep;
    // 8. full disk
    a_disk_full_before_the_start_is_named => disk::before_the_start;
    a_disk_filled_by_the_recording_is_named_and_the_summary_kept => disk::during_recording;
    a_disk_full_when_the_results_are_written_is_named_and_run_json_ends => disk::at_the_results;
    // 10. exit codes
    ctrl_c_exits_130 => exits::ctrl_c;
    soak_with_a_verdict_other_than_ok_exits_non_zero => exits::soak_verdict;
    sim_to_a_closed_stdout_does_not_panic => exits::closed_stdout;
}

/// A quiet scenario (no noise) of `duration_s`, generous waits for a loaded machine.
fn quiet(duration_s: f64) -> Scenario {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = duration_s;
    sc.timing.lockstep_input_timeout_s = 30.0;
    sc
}

/// Robot 0's command from the test, the rest simulated, lock-step.
fn command_hil(tag: &str, sc: Scenario) -> Hil {
    support::hil(sc, RobotTopic::Command, 0, &support::domain(tag))
}

fn command(t_ns: u64, a_c: [f64; 2]) -> Cmd {
    Cmd { header: Header { sample_time_ns: t_ns, ..Default::default() }, a_c, ..Default::default() }
}

mod cases {
    use super::*;

    /// The good command of the runs below (m/s²).
    const GOOD: [f64; 2] = [0.3, 0.1];

    /// Steps `ticks` control ticks as robot 0's agent: `GOOD` every tick but tick `bad_at`, where
    /// `bad(t)` is published instead. Returns the truth of every tick and the outcome.
    fn drive(tag: &str, ticks: u64, bad_at: u64, bad: impl Fn(u64) -> Cmd) -> (Vec<Truth>, HilOutcome, String) {
        let hil = command_hil(tag, quiet(3.0));
        let domain = hil.domain().to_string();
        let mut truths = Vec::new();
        for k in 0..ticks {
            let truth = hil.next_tick().unwrap_or_else(|e| panic!("tick {k}: {e}"));
            let t = truth.header.sample_time_ns;
            let c = if k == bad_at { bad(t) } else { command(t, GOOD) };
            hil.publish_command(0, c).unwrap();
            truths.push(truth);
        }
        let out = hil.finish().unwrap();
        (truths, out, domain)
    }

    /// The robot never saw the bad command: its state stays finite, it held the last good
    /// command over the bad tick, the world counted one rejection of `reason` and said so.
    fn assert_rejected(truths: &[Truth], out: &HilOutcome, bad_at: usize, reason: &str) {
        for (k, t) in truths.iter().enumerate() {
            let r = t.robots[0];
            assert!(r.p.iter().chain(&r.v).chain(&r.a).all(|x| x.is_finite()), "tick {k}: {r:?}");
        }
        // the truth of the tick after the bad one shows the command held over it
        assert_eq!(truths[bad_at + 1].robots[0].a, GOOD, "the robot did not keep its last good command");
        let w = out.stats("world").expect("world stats").world().expect("world figures").clone();
        let r = w.plant.commands_rejected[0];
        let by_reason = r.reasons().iter().find(|(k, _)| k.replace(' ', "_") == reason).unwrap().1;
        assert_eq!((r.total, by_reason), (1, 1), "{r:?}");
        assert!(w.plant.commands_rejected[1..].iter().all(|r| r.total == 0));
        let report = out.run.input_report.join("\n");
        assert!(report.contains("robot 0: 1 command(s) rejected by the world"), "{report}");
        assert!(out.run.events.iter().any(|e| e.event.as_str() == "command_rejected" && e.robot == Some(0)));
        let s = &out.run.summary;
        assert!(s.dt_all_integral.is_finite() && s.trajectory_digest.len() > 8, "{s:?}");
    }

    pub fn nan_command() {
        let (truths, out, domain) = drive("nan-cmd", 12, 5, |t| command(t, [f64::NAN, 0.0]));
        assert_rejected(&truths, &out, 5, "nonfinite");
        assert_clean(&domain);
    }

    pub fn inf_command() {
        let (truths, out, domain) = drive("inf-cmd", 12, 5, |t| command(t, [0.0, f64::INFINITY]));
        assert_rejected(&truths, &out, 5, "nonfinite");
        assert_clean(&domain);
    }

    pub fn huge_command() {
        // 1e6 m/s² for one control period would throw the robot 200 m out of the tube
        let (truths, out, domain) = drive("huge-cmd", 12, 5, |t| command(t, [1e6, 0.0]));
        assert_rejected(&truths, &out, 5, "too_large");
        assert_clean(&domain);
    }

    pub fn off_tick_command() {
        // before: "lockstep: robot 0 answered t = … for tick t = …", the world exited, the run failed
        let (truths, out, domain) = drive("off-tick", 12, 5, |t| command(t + 1, GOOD));
        assert_rejected(&truths, &out, 5, "wrong_tick");
        assert!(out.run.interrupted, "the run went on until the harness stopped it");
        assert_clean(&domain);
    }
}

mod stamps {
    use super::*;
    use std::time::Duration;

    /// Robot 0's neighbours from the test, lock-step; at tick `bad_at` first a sample stamped
    /// `bad_time(t)` (source 0, valid numbers), then the honest one. Every command of robot 0
    /// must be controlled (no brake); one `ahead` rejection is counted.
    pub fn run(tag: &str, bad_time: impl Fn(u64) -> u64) {
        let domain = support::domain(tag);
        // before: a 10 s stamp made the agent wait for odometry of a tick 10 s away; a short
        // harness timeout turns that into a failure instead of a 10 s stall per tick
        let hil = Hil::builder(quiet(3.0))
            .replace(RobotTopic::Neighbors, 0)
            .bin_dir(support::bin_dir())
            .domain(&domain)
            .timeout(Duration::from_secs(20))
            .launch()
            .unwrap();
        let cmd0 = hil.command_subscriber(0).unwrap();
        let bad_at = 3;
        for k in 0..12u64 {
            let truth = hil.next_tick().unwrap_or_else(|e| panic!("tick {k}: {e}"));
            let t = truth.header.sample_time_ns;
            let nb = hil.sense(&truth, 0);
            if k == bad_at {
                let mut bad = nb;
                bad.header = Header { seq: 1 << 40, sample_time_ns: bad_time(t), source: 0, ..Default::default() };
                hil.publish_neighbors_raw(0, bad).unwrap();
            }
            hil.publish_neighbors(0, nb).unwrap();
            let c = hil.wait_for(&cmd0, t).unwrap_or_else(|e| panic!("tick {k}: {e}"));
            assert_eq!(c.flags & FLAG_FALLBACK_BRAKE, 0, "tick {k}: robot 0 brakes: {c:?}");
            assert_eq!(c.nbr_sample_time_ns, t, "tick {k}");
        }
        drop(cmd0);
        let out = hil.finish().unwrap();
        let a0 = &out.stats("robot_agent-0").unwrap().agent().unwrap().counters;
        assert_eq!((a0.neighbors.rejected, a0.neighbors.rejected_ahead), (1, 1), "{:?}", a0.neighbors);
        assert_eq!((a0.neighbors.rejected_backwards, a0.fallback_brake_ticks), (0, 0), "{a0:?}");
        let report = out.run.input_report.join("\n");
        assert!(report.contains("robot 0: 1 neighbors sample(s) rejected (1 ahead)"), "{report}");
        assert_clean(&domain);
    }
}

mod cases2 {
    pub fn stamp_u64_max() {
        super::stamps::run("stamp-max", |_| u64::MAX);
    }

    pub fn stamp_10s_ahead() {
        super::stamps::run("stamp-10s", |t| t + 10_000_000_000);
    }
}

mod config {
    use std::path::PathBuf;
    use std::process::Stdio;
    use std::time::{Duration, Instant};

    use super::support;
    use swarm_runtime::model::scenario::Scenario;

    /// `swarm run --mode lockstep` of `args` (a domain and run directory of its own), at most
    /// 60 s: it must fail at once with a message containing every one of `want`, no panic,
    /// nothing left in the domain.
    fn refused(tag: &str, args: &[&str], want: &[&str]) {
        let domain = support::domain(tag);
        let out = support::run_dir(tag);
        let mut child = support::swarm_command()
            .args(["run", "--mode", "lockstep", "--no-record", "--domain", &domain, "--out"])
            .arg(&out)
            .args(args)
            .current_dir(support::temp_dir(tag))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let began = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if began.elapsed() > Duration::from_secs(60) {
                let _ = child.kill();
                let _ = child.wait();
                support::assert_clean(&domain);
                panic!("`swarm run {args:?}` still ran after 60 s");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted: {err}");
        // 1: `swarm: error: …`; 2: a command-line usage error (clap)
        assert!(matches!(o.status.code(), Some(1 | 2)), "{:?}: {err}", o.status);
        assert!(!err.contains("panicked"), "{err}");
        for w in want {
            assert!(err.contains(w), "{args:?}: no `{w}` in: {err}");
        }
        support::assert_clean(&domain);
    }

    /// paper-sim as TOML with the line `key = …` set to `value`, written to a file of its own.
    fn file(tag: &str, edit: impl FnOnce(String) -> String) -> PathBuf {
        let text = edit(Scenario::paper_sim().to_toml());
        let p = support::temp_dir(tag).join("scenario.toml");
        std::fs::write(&p, text).unwrap();
        p
    }

    fn refused_file(tag: &str, edit: impl FnOnce(String) -> String, want: &[&str]) {
        let p = file(tag, edit);
        refused(tag, &[p.to_str().unwrap()], want);
    }

    pub fn lockstep_wait_huge() {
        refused_file(
            "cfg-wait",
            |t| support::set_toml_line(t, "lockstep_wait_s", "1e300"),
            &["watchdog.lockstep_wait_s", "86400"],
        );
    }

    pub fn input_timeout_huge() {
        refused_file(
            "cfg-input",
            |t| support::set_toml_line(t, "lockstep_input_timeout_s", "1e300"),
            &["timing.lockstep_input_timeout_s", "86400"],
        );
    }

    pub fn external_timeout_huge() {
        refused(
            "cfg-ext-timeout",
            &["--external", "neighbors:0", "--external-timeout", "1e300"],
            &["--external-timeout"],
        );
    }

    pub fn external_range_huge() {
        refused("cfg-ext-range", &["--external", "neighbors:0-99999999999"], &["99999999999", "at most 1024 robots"]);
    }

    fn waypoints(t: String, wps: &str) -> String {
        support::set_toml_line(t, "waypoints", wps)
    }

    pub fn waypoints_far() {
        refused_file(
            "cfg-wp-far",
            |t| waypoints(t, "[[0.0, 0.0], [100000.0, 0.0]]"),
            &["tube.waypoints", "at most 5000 m"],
        );
    }

    pub fn waypoints_huge() {
        refused_file(
            "cfg-wp-huge",
            |t| waypoints(t, "[[0.0, 0.0], [1e308, 0.0]]"),
            &["tube.waypoints[1]", "±1000000 m"],
        );
    }

    pub fn self_intersecting() {
        // a loop whose end crosses its beginning (the curvature is fine everywhere)
        let wps = "[[0.0, 0.0], [10.0, 0.0], [20.0, 8.0], [14.0, 16.0], [8.0, 8.0], [12.0, -8.0]]";
        refused_file("cfg-cross", |t| waypoints(t, wps), &["tube", "overlaps itself"]);
    }

    pub fn name_escape() {
        refused_file("cfg-name-dots", |t| support::set_toml_line(t, "name", "\"../../escaped\""), &["name", "\'/\'"]);
        let escaped = support::temp_dir("cfg-name-dots").join("../../escaped");
        assert!(!escaped.exists(), "{} was written", escaped.display());
    }

    pub fn name_control() {
        refused_file("cfg-name-ctl", |t| support::set_toml_line(t, "name", "\"a\\u001bb\""), &["name", "\\u{1b}"]);
    }

    pub fn name_huge() {
        let long = "n".repeat(50 << 20);
        refused_file(
            "cfg-name-big",
            |t| support::set_toml_line(t, "name", &format!("\"{long}\"")),
            &["name", "at most 64 bytes"],
        );
    }

    pub fn waypoint_3_numbers() {
        refused_file(
            "cfg-wp-3",
            |t| waypoints(t, "[[0.0, 0.0, 5.0], [6.5, 1.2], [13.0, -0.8], [19.5, 0.8], [26.0, 0.0]]"),
            &["entry 0: expected 2 numbers [x, y], got 3"],
        );
    }

    pub fn duration_tiny() {
        refused("cfg-duration", &["--duration", "1e-7"], &["duration_s", "at least one physics step"]);
    }
}

mod exits {
    use std::os::fd::{FromRawFd, OwnedFd};
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;

    use super::support;

    pub fn ctrl_c() {
        let (domain, out) = (support::domain("sigint"), support::run_dir("sigint"));
        let mut child = support::swarm_command()
            .args(["run", "--duration", "30", "--no-record", "--domain", &domain, "--out"])
            .arg(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        support::wait_until_stepping(&out, &mut child);
        // SAFETY: kill(2) with a child's pid
        assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
        let o = child.wait_with_output().unwrap();
        let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert_eq!(o.status.code(), Some(130), "{stdout}\n{stderr}");
        assert!(stdout.contains("stopped early by a signal"), "{stdout}");
        assert_eq!(support::json(&out.join("run.json"))["status"], "interrupted");
        support::assert_clean(&domain);
    }

    pub fn soak_verdict() {
        // fewer than 3 windows are too short to judge growth and drift: the verdict is not `ok`
        let (domain, out) = (support::domain("soak-verdict"), support::run_dir("soak-verdict"));
        let o = support::swarm_command()
            .args(["soak", "--duration", "1", "--every", "1", "--domain", &domain, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(stdout.contains("verdict: only "), "{stdout}\n{stderr}");
        assert_eq!(o.status.code(), Some(3), "{stdout}\n{stderr}");
        assert!(stderr.contains("swarm: soak verdict: only "), "{stderr}");
        support::assert_clean(&domain);
    }

    pub fn closed_stdout() {
        // a pipe whose reading end is closed before swarm writes: every write fails (EPIPE)
        let mut fds = [0i32; 2];
        // SAFETY: pipe(2) fills two fresh descriptors, owned below
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
        let (read_end, write_end) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
        drop(read_end);
        let o = support::swarm_command()
            .args(["sim", "--duration", "0.5"])
            .stdout(Stdio::from(write_end))
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!stderr.contains("panicked"), "{stderr}");
        // ended by SIGPIPE's default action, like any Unix filter
        assert_eq!(o.status.signal(), Some(libc::SIGPIPE), "{:?}: {stderr}", o.status);
    }
}

mod recording {
    use std::collections::BTreeMap;
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output, Stdio};
    use std::time::{Duration, Instant};

    use super::*;
    use swarm_record::{repair, Recording, RECORD_FILE};

    /// A realtime run whose recorder is paused (SIGSTOP) 1.5 s: its 64-sample queues overflow.
    fn paused_run(tag: &str, extra: &[&str]) -> std::process::Output {
        let (domain, out) = (support::domain(tag), support::run_dir(tag));
        let mut child = support::swarm_command()
            .args(["run", "--duration", "4", "--domain", &domain, "--out"])
            .arg(&out)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        support::wait_until_stepping(&out, &mut child);
        let pid = support::child_pid(&out, "recorder").expect("the recorder runs") as i32;
        // SAFETY: kill(2) on the recorder's pid
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(1500));
        unsafe { libc::kill(pid, libc::SIGCONT) };
        let o = child.wait_with_output().unwrap();
        support::assert_clean(&domain);
        o
    }

    pub fn pause() {
        // before: 0 on the console and exit 0
        let o = paused_run("rec-pause", &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{err}");
        assert!(err.contains("the recording lost") && err.contains("--allow-loss"), "{err}");
        let o = paused_run("rec-pause-ok", &["--allow-loss"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(err.contains("warning: the recording lost"), "{err}");
    }

    pub fn forged_seq() {
        let domain = support::domain("rec-forged");
        let hil = Hil::builder(quiet(3.0))
            .replace(RobotTopic::Neighbors, 0)
            .record(true)
            .bin_dir(support::bin_dir())
            .domain(&domain)
            .launch()
            .unwrap();
        let cmd0 = hil.command_subscriber(0).unwrap();
        for k in 0..10u64 {
            let truth = hil.next_tick().unwrap();
            let t = truth.header.sample_time_ns;
            let mut nb = hil.sense(&truth, 0);
            if k == 4 {
                nb.header.seq = 10_000_000;
                hil.publish_neighbors_raw(0, nb).unwrap();
            } else {
                hil.publish_neighbors(0, nb).unwrap();
            }
            hil.wait_for(&cmd0, t).unwrap();
        }
        drop(cmd0);
        let out = hil.finish().unwrap();
        let rec = out.stats("recorder").expect("recorder stats").recorder().unwrap().recorded.clone();
        assert_eq!((rec.lost, rec.neighbors.lost), (0, 0), "{rec:?}");
        assert!(rec.neighbors.messages >= 10, "{rec:?}");
        assert_clean(&domain);
    }

    /// Messages in the readable prefix of the recording in `out` so far.
    fn recorded_so_far(out: &Path) -> u64 {
        let Ok(buf) = std::fs::read(out.join(RECORD_FILE)) else { return 0 };
        repair::rewrite_prefix(&buf, &BTreeMap::new()).map_or(0, |(_, r)| r.messages)
    }

    /// A `duration_s` run in `mode` whose recorder is SIGKILLed once its file holds messages,
    /// while the world still runs. Returns the run's output and directory.
    fn killed_recorder_run(tag: &str, mode: &str, duration_s: f64, extra: &[&str]) -> (Output, PathBuf) {
        let (domain, out) = (support::domain(tag), support::run_dir(tag));
        let child = support::swarm_command()
            .args(["run", "--mode", mode, "--duration", &duration_s.to_string(), "--domain", &domain, "--out"])
            .arg(&out)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let began = Instant::now();
        while recorded_so_far(&out) == 0 {
            assert!(began.elapsed() < Duration::from_secs(120), "the recorder never wrote a chunk");
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(!out.join("summary.json").exists(), "the run ended before the kill: make it longer");
        let pid = support::child_pid(&out, "recorder").expect("the recorder runs") as i32;
        // SAFETY: kill(2) on the recorder's pid
        unsafe { libc::kill(pid, libc::SIGKILL) };
        let o = child.wait_with_output().unwrap();
        support::assert_clean(&domain);
        (o, out)
    }

    /// The run went on to its end after the kill, and record.mcap is a finished file holding
    /// the samples from the start until the kill (Rust and Python readers). Returns its truth.
    fn went_on_and_file_is_finished(o: &Output, out: &Path, duration_s: f64) -> Vec<swarm_record::TruthSample> {
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{err}");
        assert!(err.contains("the recorder was killed by signal 9") && err.contains("the run goes on"), "{err}");
        assert!(err.contains("the recording is incomplete"), "{err}");
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains("recording           INCOMPLETE"), "{stdout}");
        assert_eq!(support::json(&out.join("run.json"))["status"], "finished");
        let summary = support::json(&out.join("summary.json"));
        assert_eq!(summary["duration_s"].as_f64(), Some(duration_s), "the world ran to its end");
        let path = out.join(RECORD_FILE);
        let rec = Recording::read(&path, |_, _| {}).expect("the recording is a finished MCAP file");
        assert_eq!(rec.metadata["recorder"]["incomplete"], "true");
        assert!(rec.metadata["recorder"]["ended"].contains("killed by signal 9"), "{:?}", rec.metadata);
        let t: Vec<u64> = rec.truth.iter().map(|s| s.header.sample_time_ns).collect();
        assert!(!t.is_empty() && t[0] == 0, "the samples from the start: {:?}", &t[..t.len().min(3)]);
        assert!(t.windows(2).all(|w| w[0] < w[1]), "in order");
        assert!(*t.last().unwrap() < (duration_s * 1e9) as u64, "only until the kill");
        let py = support::python_with_mcap();
        let script = r#"
import sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as fh:
    print(sum(1 for _ in make_reader(fh).iter_messages(topics=["swarm/world/truth"])))
"#;
        let p = Command::new(&py).arg("-c").arg(script).arg(&path).output().unwrap();
        assert!(p.status.success(), "python reader failed:\n{}", String::from_utf8_lossy(&p.stderr));
        assert_eq!(String::from_utf8_lossy(&p.stdout).trim(), t.len().to_string());
        rec.truth
    }

    pub fn killed_realtime() {
        // before: the recorder's death failed the whole run and left an MCAP without summary
        let (o, out) = killed_recorder_run("rec-killed-rt", "realtime", 4.0, &[]);
        went_on_and_file_is_finished(&o, &out, 4.0);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{err}");
        assert!(err.contains("--allow-loss"), "{err}");
    }

    pub fn killed_lockstep() {
        // before: the lockstep world waited 10 s for the dead recorder and failed the run
        let (o, out) = killed_recorder_run("rec-killed-ls", "lockstep", 33.0, &["--allow-loss"]);
        let truth = went_on_and_file_is_finished(&o, &out, 33.0);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(err.contains("warning: the recording is incomplete"), "{err}");
        // lockstep loses nothing before the kill: every step from 0 on
        let dt = Scenario::paper_sim().timing.dt_ns();
        assert!(truth.iter().enumerate().all(|(k, s)| s.header.sample_time_ns == k as u64 * dt));
    }
}

/// Item 8: a full disk, for real: a small tmpfs mounted (as root; skipped, saying so, where
/// mounting is not permitted) as the run directory's file system.
mod disk {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    use std::path::{Path, PathBuf};
    use std::process::{Output, Stdio};
    use std::time::{Duration, Instant};

    use super::support;

    /// A tmpfs of `kib` KiB on a directory of its own, unmounted when dropped.
    struct Tmpfs(PathBuf);

    impl Tmpfs {
        fn mount(tag: &str, kib: u32) -> Option<Tmpfs> {
            let dir = support::fresh_dir(tag);
            let c = |s: &[u8]| CString::new(s).unwrap();
            let (target, opts) = (c(dir.as_os_str().as_bytes()), c(format!("size={kib}k").as_bytes()));
            // SAFETY: mount(2) with NUL-terminated strings we own.
            let r = unsafe {
                libc::mount(c(b"tmpfs").as_ptr(), target.as_ptr(), c(b"tmpfs").as_ptr(), 0, opts.as_ptr().cast())
            };
            if r != 0 {
                let e = std::io::Error::last_os_error();
                eprintln!("SKIPPED: cannot mount a tmpfs on {} ({e}); a full-disk test needs root", dir.display());
                return None;
            }
            Some(Tmpfs(dir))
        }

        /// Fills what is left of it (a file of zeros, written until ENOSPC).
        fn fill(&self) {
            use std::io::Write;
            let mut f = std::fs::File::create(self.0.join("filler")).unwrap();
            let block = [0u8; 4096];
            while f.write_all(&block).is_ok() {}
            let _ = f.sync_all();
        }
    }

    impl Drop for Tmpfs {
        fn drop(&mut self) {
            let target = CString::new(self.0.as_os_str().as_bytes()).unwrap();
            // SAFETY: umount2(2) on the mount point we made.
            unsafe { libc::umount2(target.as_ptr(), libc::MNT_DETACH) };
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            if e.path().is_dir() {
                files_under(&e.path(), out);
            } else {
                out.push(e.path());
            }
        }
    }

    fn run(domain: &str, out: &Path, args: &[&str]) -> std::process::Child {
        support::swarm_command()
            .args(["run", "--domain", domain, "--out"])
            .arg(out)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }

    /// A clear message naming the full disk, a non-zero exit, no panic, `run.json` not left
    /// `running`, no temporary file, nothing left in the domain; `summary.json` when `summary`.
    fn ended_cleanly(o: &Output, domain: &str, fs: &Tmpfs, out: &Path, summary: bool) {
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{err}");
        assert!(!o.status.success() && o.status.code() != Some(101), "{:?}: {err}", o.status);
        assert!(err.to_lowercase().contains("no space left on device"), "the full disk is named: {err}");
        assert!(err.contains(&out.display().to_string()), "the file or directory is named: {err}");
        if out.join("run.json").exists() {
            let status = support::json(&out.join("run.json"))["status"].as_str().unwrap_or_default().to_string();
            assert!(status.starts_with("failed"), "run.json says {status}");
        }
        let mut files = Vec::new();
        files_under(&fs.0, &mut files);
        let tmp: Vec<_> = files.iter().filter(|f| f.to_string_lossy().contains(".tmp")).collect();
        assert!(tmp.is_empty(), "temporary files left: {tmp:?}");
        for log in files.iter().filter(|f| f.extension().is_some_and(|e| e == "log")) {
            let text = std::fs::read_to_string(log).unwrap_or_default();
            assert!(!text.contains("panicked"), "{}: {text}", log.display());
        }
        if summary {
            let s = support::json(&out.join("summary.json"));
            assert!(s["duration_s"].as_f64().is_some(), "{s}");
        }
        support::assert_clean(domain);
    }

    pub fn before_the_start() {
        let Some(fs) = Tmpfs::mount("disk-before", 256) else { return };
        fs.fill();
        let (domain, out) = (support::domain("disk-before"), fs.0.join("run"));
        let o = run(&domain, &out, &["--duration", "1"]).wait_with_output().unwrap();
        ended_cleanly(&o, &domain, &fs, &out, false);
    }

    pub fn during_recording() {
        // the start's files fit; the recording fills the disk (lockstep records every step)
        let Some(fs) = Tmpfs::mount("disk-rec", 1024) else { return };
        let (domain, out) = (support::domain("disk-rec"), fs.0.join("run"));
        let o = run(&domain, &out, &["--mode", "lockstep"]).wait_with_output().unwrap();
        ended_cleanly(&o, &domain, &fs, &out, true);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("the recorder exited with status 1 (the disk holding"), "{err}");
        assert!(err.contains("the recording is incomplete"), "{err}");
    }

    pub fn at_the_results() {
        // the run starts on a disk with room, which fills while it runs: everything written
        // at the end meets a full disk
        let Some(fs) = Tmpfs::mount("disk-results", 1024) else { return };
        let (domain, out) = (support::domain("disk-results"), fs.0.join("run"));
        let child = run(&domain, &out, &["--duration", "3", "--no-record"]);
        let began = Instant::now();
        while !out.join("summary.partial.json").exists() {
            assert!(began.elapsed() < Duration::from_secs(120), "the run never started");
            std::thread::sleep(Duration::from_millis(20));
        }
        fs.fill();
        let o = child.wait_with_output().unwrap();
        ended_cleanly(&o, &domain, &fs, &out, true);
    }
}
