//! Each task type through both runners: the in-process simulation and the processes in lockstep
//! run the same world, sensor and agent tasks on the same scenario, and every message each task
//! published — truth and odometry (world), neighbour sets (sensor), commands (agents) — is
//! compared one by one, so a divergence names the stream, the tick and the field.

mod support;

use std::sync::atomic::AtomicBool;

use swarm_launch::RunOptions;
use swarm_record::{Recording, RECORD_FILE};
use swarm_runtime::model::scenario::{ControllerKind, Scenario};
use swarm_runtime::model::Stepping;
use swarm_sim::{compare, Sim};

fn scenario(kind: ControllerKind, faults: bool) -> Scenario {
    let mut sc = Scenario::paper_sim();
    sc.controller.kind = kind;
    if faults {
        // long enough for the injected windows (until 2.3 s)
        Scenario { duration_s: 2.6, ..support::with_injected_faults(sc) }
    } else {
        Scenario { duration_s: 2.0, ..sc }
    }
}

fn both_runners_agree(sc: Scenario, tag: &str) {
    let prep = sc.prepare().unwrap();
    let mut sim = Sim::new(&prep, false).with_log();
    while !sim.done() {
        sim.step(None).unwrap();
    }
    let log = sim.log().expect("kept");
    let o = RunOptions { record: true, ..support::opts(Stepping::Lockstep, tag) };
    let out = swarm_launch::run(&prep, &o, &AtomicBool::new(false)).unwrap_or_else(|e| panic!("{e}"));
    support::assert_clean(&o.domain);
    let rec = Recording::read(&out.run_dir.join(RECORD_FILE), |_, _| {}).unwrap();
    // the comparison must have something to compare: every stream is there
    assert_eq!(rec.commands.len(), prep.starts.len());
    assert!(log.commands.iter().all(|c| !c.is_empty()) && log.neighbors.iter().all(|n| !n.is_empty()));
    if let Some(d) = compare::first_difference(log, &rec) {
        panic!("{d}");
    }
    assert_eq!(out.summary.trajectory_digest, sim.summary("sim").trajectory_digest);
}

#[test]
fn original_controller_tick_by_tick() {
    both_runners_agree(scenario(ControllerKind::Original, false), "tbt-orig");
}

#[test]
fn robust_controller_tick_by_tick() {
    both_runners_agree(scenario(ControllerKind::Robust, false), "tbt-rob");
}

#[test]
fn with_injected_faults_tick_by_tick() {
    both_runners_agree(scenario(ControllerKind::Robust, true), "tbt-flt");
}
