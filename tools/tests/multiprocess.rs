//! `swarm run` with the real processes over iceoryx2.

mod support;

use std::time::Duration;

use support::{assert_clean, opts, NO_STOP};
use swarm_runtime::ipc;
use swarm_runtime::model::scenario::{ControllerKind, Scenario};
use swarm_runtime::model::Stepping;

#[test]
fn lockstep_is_bit_identical_to_the_reference_simulation() {
    for kind in [ControllerKind::Original, ControllerKind::Robust] {
        for seed in [1, 2] {
            let mut sc = Scenario::paper_sim();
            sc.controller.kind = kind;
            sc.seed = seed;
            sc.duration_s = 3.0;
            let prep = sc.prepare().unwrap();
            let (reference, _) = swarm_sim::run(&prep, None, false).unwrap();
            let tag = format!("ls-{}-{seed}", kind.as_str());
            let o = opts(Stepping::Lockstep, &tag);
            let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{tag}: {e}"));
            assert_eq!(out.summary.mode, "lockstep");
            assert_eq!(out.summary.trajectory_digest, reference.trajectory_digest, "{tag}: lockstep differs from sim");
            assert_eq!(out.summary.dt_all_integral, reference.dt_all_integral);
            assert_clean(&o.domain);
        }
    }
}

/// Beyond the 128 robots the truth table once held: 200 robots of the thousand-robot example
/// (`examples/scenarios/thousand.toml`) in lock-step, 0.2 s, equal `swarm sim` bit for bit.
/// (The 1000-robot run itself is the manual command in docs/PERFORMANCE.md.)
#[test]
fn two_hundred_robots_in_lockstep_equal_the_reference_simulation() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenarios/thousand.toml");
    let sc = Scenario { robots: 200, duration_s: 0.2, ..Scenario::load(path).unwrap() };
    let prep = sc.prepare().unwrap();
    let (reference, _) = swarm_sim::run(&prep, None, false).unwrap();
    let o = support::quiet_opts(Stepping::Lockstep, "ls-200");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("200 robots: {e}"));
    assert_eq!(out.summary.robots, 200);
    assert_eq!(out.summary.trajectory_digest, reference.trajectory_digest, "200 robots: lockstep differs from sim");
    assert_clean(&o.domain);
}

#[test]
fn realtime_without_noise_moves_down_the_tube_safely() {
    let mut sc = Scenario::paper_sim();
    sc.noise.enabled = false;
    sc.duration_s = 4.0;
    let prep = sc.prepare().unwrap();
    let o = opts(Stepping::Realtime, "rt");
    let out = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_or_else(|e| panic!("{e}"));
    let s = &out.summary;
    assert_eq!(s.mode, "realtime");
    assert_eq!(s.collisions, 0);
    assert_eq!(s.dt_all_min, 0.0, "boundary contact");
    assert!((s.duration_s - 4.0).abs() < 1e-9);
    // Every agent's commands reached the world.
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.run_dir.join("stats.json")).unwrap()).unwrap();
    let procs = stats["processes"].as_array().unwrap();
    let world = procs.iter().find(|p| p["name"] == "world").expect("world stats");
    for i in 0..sc.robots {
        let a = procs.iter().find(|p| p["name"] == format!("robot_agent-{i}")).expect("agent stats");
        let n = a["published"].as_f64().unwrap();
        let got = world["node"]["commands_from"][i].as_f64().unwrap();
        let last = world["node"]["last_command_seq"][i].as_f64().expect("world got commands");
        // Every command from the first to the last one the world saw arrived (sequence numbers
        // 0..=last, no gap); the agent may publish a few more after the world's final step.
        assert!(got >= 1.0, "world got no command from agent {i}");
        assert_eq!(got, last + 1.0, "world missed commands of agent {i}: got {got}, last seq {last}");
        assert!(got <= n, "world got {got} commands but agent {i} published {n}");
    }
    // Robots moved down the tube: compare with the start.
    let moved = s.min_separation_m.is_some();
    assert!(moved);
    // As far as the reference simulation of the same 4 s goes, give or take what the realtime
    // schedule changes (late commands on a loaded machine): at least half of it.
    let progress = world["node"]["mean_progress_m"].as_f64().unwrap();
    let (reference, _) = swarm_sim::run(&prep, None, false).unwrap();
    let ref_mean = reference.progress.iter().map(|p| p.progress_m).sum::<f64>() / sc.robots as f64;
    assert!(ref_mean > 1.0, "the reference swarm itself advanced only {ref_mean} m");
    assert!(
        progress > 0.5 * ref_mean,
        "robots advanced only {progress} m along the tube in 4 s (simulation: {ref_mean} m)"
    );
    assert_clean(&o.domain);
}

#[test]
fn two_domains_run_side_by_side_and_a_busy_domain_is_refused() {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 2.0;
    let prep = sc.prepare().unwrap();
    let (reference, _) = swarm_sim::run(&prep, None, false).unwrap();
    let a = opts(Stepping::Lockstep, "dom-a");
    let b = opts(Stepping::Lockstep, "dom-b");
    let (ra, rb) = std::thread::scope(|s| {
        let ha = s.spawn(|| swarm_launch::run(&prep, &a, &NO_STOP));
        let hb = s.spawn(|| swarm_launch::run(&prep, &b, &NO_STOP));
        (ha.join().unwrap(), hb.join().unwrap())
    });
    assert_eq!(ra.unwrap().summary.trajectory_digest, reference.trajectory_digest);
    assert_eq!(rb.unwrap().summary.trajectory_digest, reference.trajectory_digest);
    assert_clean(&a.domain);
    assert_clean(&b.domain);

    // a realtime run occupies a domain; a second run there is refused with a clear message
    let mut long = Scenario::paper_sim();
    long.duration_s = 6.0;
    let long = long.prepare().unwrap();
    let busy = opts(Stepping::Realtime, "busy");
    let cfg = ipc::domain_config(&busy.domain).unwrap();
    std::thread::scope(|s| {
        let h = s.spawn(|| swarm_launch::run(&long, &busy, &NO_STOP));
        let t = std::time::Instant::now();
        while !ipc::domain_is_busy(&cfg).unwrap() {
            assert!(t.elapsed() < Duration::from_secs(30), "first run never came up");
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut second = busy.clone();
        second.out = support::run_dir("busy-2");
        let err = swarm_launch::run(&prep, &second, &NO_STOP).unwrap_err().to_string();
        assert!(err.contains("in use"), "{err}");
        h.join().unwrap().unwrap();
    });
    assert_clean(&busy.domain);
}

#[test]
fn a_child_that_cannot_start_fails_the_run_and_leaves_nothing() {
    // A bin dir whose robot_agent cannot start (it rejects its scenario and exits 3).
    let dir = support::run_dir("fake-bins");
    std::fs::create_dir_all(&dir).unwrap();
    let real = support::bin_dir();
    for b in ["world", "relative_sensor", "swarm"] {
        std::os::unix::fs::symlink(real.join(b), dir.join(b)).unwrap();
    }
    let fake = dir.join("robot_agent");
    std::fs::write(&fake, "#!/bin/sh\necho 'robot_agent: error: tube.half_width: cannot start' >&2\nexit 3\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();

    let prep = Scenario::paper_sim().prepare().unwrap();
    let mut o = opts(Stepping::Realtime, "nostart");
    o.bin_dir = dir;
    let err = swarm_launch::run(&prep, &o, &NO_STOP).unwrap_err().to_string();
    assert!(err.contains("robot_agent-") && err.contains("status 3"), "{err}");
    assert!(err.contains("cannot start"), "the child's reason is not shown: {err}");
    assert_clean(&o.domain);
}

#[test]
fn swarm_run_refuses_a_bad_scenario_before_spawning() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["run", "--robots", "0", "--domain", &support::domain("bad")])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robots"), "{err}");
    assert!(!err.contains("panicked"));
}
