//! The check every outside controller example passes (Python, C, C++): a lock-step run whose
//! robot 0 is commanded by it.

use std::process::{Command, Stdio};
use std::time::Duration;

use swarm_launch::RunOptions;
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::model::Stepping;

use super::{assert_clean, opts, NO_STOP};

/// A 4 s lock-step run of paper-sim without noise whose robot 0 is commanded by the outside
/// controller `controller(domain)` (started first; it writes `<sent>N …` to stderr at the end):
/// it answered every tick (200), the world applied its brake commands (robot 0 stayed where it
/// started) while the other robots, on their built-in agents, went on; nothing is left behind.
pub fn brakes_robot_0(tag: &str, sent: &str, controller: impl Fn(&str) -> Command) {
    let mut sc = Scenario::paper_sim();
    sc.duration_s = 4.0;
    sc.noise.enabled = false; // exact odometry: braking from rest keeps robot 0 where it is
    sc.timing.lockstep_input_timeout_s = 60.0;
    sc.set_source(RobotTopic::Command, 0, Source::External);
    let prep = sc.prepare().unwrap();
    let o = RunOptions { external_timeout: Duration::from_secs(60), record: false, ..opts(Stepping::Lockstep, tag) };
    let mut child = controller(&o.domain).stderr(Stdio::piped()).spawn().unwrap();
    let out = swarm_launch::run(&prep, &o, &NO_STOP);
    let st = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    let out = out.unwrap_or_else(|e| panic!("{e}\ncontroller: {err}"));
    assert!(st.success(), "the controller failed ({st}): {err}");
    // it answered every tick of the run (200 in 4 s; lock-step, the world waited for each)
    let sent: u64 = err
        .lines()
        .find_map(|l| l.strip_prefix(sent))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{err}"));
    assert!(sent >= 199, "{sent}: {err}");
    assert_eq!(out.faults.commands_rejected, 0, "{:?}", out.input_report);
    assert!(out.input_report.is_empty(), "{:?}", out.input_report);
    let p = &out.summary.progress;
    assert!(p[0].progress_m.abs() < 1e-9, "{p:?}");
    assert!(p[1..].iter().all(|r| r.progress_m > 0.3), "{p:?}");
    assert_clean(&o.domain);
}
