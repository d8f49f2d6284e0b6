//! Outside publishers in a run (scenario `[[streams]]`, `swarm run --external`): the launcher's
//! wait for them at start, its domain checks, and the report of what the agents saw of their
//! inputs (rejected samples, silent streams, fallback ticks).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::service::ipc::Service as IpcService;
use swarm_runtime::ipc::{self, IpcError, RobotTopic};

use super::LaunchError;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::protocol::InputPids;
use swarm_runtime::report::ProcessStats;

/// How long `swarm run` waits by default for each outside publisher at start.
pub const DEFAULT_EXTERNAL_TIMEOUT: Duration = Duration::from_secs(30);

/// Name of the launcher's own node (while it waits for outside publishers).
pub const LAUNCHER_NODE: &str = "swarm-launcher";

/// True if `name` is the node name of a process `swarm run` starts (or of the launcher).
pub fn is_run_node(name: &str) -> bool {
    matches!(name, "world" | "relative_sensor" | crate::RECORDER | LAUNCHER_NODE)
        || name.strip_prefix("robot_agent-").is_some_and(|i| !i.is_empty() && i.bytes().all(|b| b.is_ascii_digit()))
}

/// Is the domain taken by another run? Only the nodes of a run's own processes count: an outside
/// program, a monitor (`swarm hz`, `swarm echo`) or a HIL test may be in the domain before
/// `swarm run` starts (a monitor started a moment before the run made it refuse), and two runs
/// are kept apart by the domain lock (`domain_lock`) anyway.
pub fn domain_taken(cfg: &iceoryx2::config::Config) -> Result<Option<String>, IpcError> {
    let run: Vec<String> = ipc::alive_nodes(cfg)?
        .into_iter()
        .filter(|n| is_run_node(&n.name))
        .map(|n| format!("{} (pid {})", n.name, n.pid))
        .collect();
    Ok((!run.is_empty()).then(|| format!("live nodes of a run found: {}", run.join(", "))))
}

/// The service name of robot `robot`'s `stream`.
pub fn service_of(stream: RobotTopic, robot: usize) -> String {
    ipc::services::robot_service_str(stream, robot)
}

/// Publishers on robot `robot`'s `stream` right now (opens the service with `node`).
pub fn publisher_count(node: &Node<IpcService>, stream: RobotTopic, robot: usize) -> Result<usize, IpcError> {
    use iceoryx2::service::port_factory::PortFactory;
    let n = match stream {
        RobotTopic::Odometry => ipc::open_odometry(node, robot).map(|f| f.dynamic_config().number_of_publishers()),
        RobotTopic::Neighbors => ipc::open_neighbors(node, robot).map(|f| f.dynamic_config().number_of_publishers()),
        RobotTopic::Command => ipc::open_command(node, robot).map(|f| f.dynamic_config().number_of_publishers()),
    };
    n
}

/// Waits until every external stream of `scenario` has its publisher in `domain`, at most
/// `timeout` for all of them (polling every 20 ms; the launcher's stop flag ends the wait).
/// The error names every service still without a publisher.
pub fn wait_for_publishers(
    domain: &str,
    scenario: &Scenario,
    timeout: Duration,
    stop: &AtomicBool,
) -> Result<(), LaunchError> {
    let streams = scenario.external_streams();
    if streams.is_empty() {
        return Ok(());
    }
    let cfg = ipc::domain_config(domain)?;
    let node = ipc::create_node(&cfg, LAUNCHER_NODE)?;
    let names: Vec<String> = streams.iter().map(|&(s, r)| service_of(s, r)).collect();
    eprintln!(
        "swarm: waiting up to {:.0} s for the external publisher(s) of {} in domain `{domain}`",
        timeout.as_secs_f64(),
        names.join(", ")
    );
    let deadline = Instant::now() + timeout;
    loop {
        let mut missing = Vec::new();
        for (k, &(s, r)) in streams.iter().enumerate() {
            if publisher_count(&node, s, r)? == 0 {
                missing.push(k);
            }
        }
        if missing.is_empty() {
            return Ok(());
        }
        if stop.load(Ordering::SeqCst) {
            return Err(LaunchError::Interrupted { during: "while waiting for the external publishers" });
        }
        if Instant::now() >= deadline {
            let missing: Vec<String> = missing
                .iter()
                .map(|&k| {
                    let (s, r) = streams[k];
                    format!("{} (robot {r}'s {} stream is external)", names[k], s.suffix())
                })
                .collect();
            return Err(LaunchError::MissingPublishers {
                missing,
                timeout,
                domain: domain.to_string(),
                prefix: ipc::domain_prefix(domain),
                root: ipc::domain_root(domain),
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Per robot, the process whose commands the world takes (docs/CONTRACT.md "Who may command a
/// robot"): `agent_pid(i)` for a robot with an agent of the launcher's, else (its command is
/// external: an outside controller, a split run's bridge) the process that publishes on its
/// command topic now, at the start — none if nobody does.
pub fn command_owners(
    domain: &str,
    scenario: &Scenario,
    agent_pid: impl Fn(usize) -> Option<u32>,
) -> Result<Vec<Option<u32>>, LaunchError> {
    let external = |i| scenario.is_external(RobotTopic::Command, i);
    let node = match (0..scenario.robots).any(external) {
        true => Some(ipc::create_node(&ipc::domain_config(domain)?, LAUNCHER_NODE)?),
        false => None,
    };
    let mut owners = Vec::with_capacity(scenario.robots);
    for i in 0..scenario.robots {
        owners.push(match &node {
            Some(node) if external(i) => ipc::command_publisher_pids(node, i)?.first().copied(),
            _ => agent_pid(i),
        });
    }
    Ok(owners)
}

/// Per robot, the processes whose samples its agent takes on its input streams
/// (docs/CONTRACT.md "Who may feed an agent"): `world` for simulated odometry, `sensor` for
/// simulated neighbours, else (the stream is external: an outside program, the HIL) the process
/// that publishes on it now, at the start — none if nobody does.
pub fn input_owners(
    domain: &str,
    scenario: &Scenario,
    world: Option<u32>,
    sensor: Option<u32>,
) -> Result<Vec<InputPids>, LaunchError> {
    let node = match scenario.external_streams().is_empty() {
        true => None,
        false => Some(ipc::create_node(&ipc::domain_config(domain)?, LAUNCHER_NODE)?),
    };
    let owner = |stream, i, simulated| -> Result<Option<u32>, LaunchError> {
        Ok(match &node {
            Some(node) if scenario.is_external(stream, i) => ipc::publisher_pids(node, stream, i)?.first().copied(),
            _ => simulated,
        })
    };
    (0..scenario.robots)
        .map(|i| {
            Ok(InputPids {
                odometry: owner(RobotTopic::Odometry, i, world)?,
                neighbors: owner(RobotTopic::Neighbors, i, sensor)?,
            })
        })
        .collect()
}

/// After the run's processes ended: waits up to `timeout` for the outside programs to leave the
/// domain. Returns the nodes still alive (their files must not be removed under them).
pub fn wait_until_domain_empty(domain: &str, timeout: Duration) -> Vec<ipc::AliveNode> {
    let Ok(cfg) = ipc::domain_config(domain) else { return Vec::new() };
    let deadline = Instant::now() + timeout;
    loop {
        let alive = ipc::alive_nodes(&cfg).unwrap_or_default();
        if alive.is_empty() || Instant::now() >= deadline {
            return alive;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Removes `domain`'s files once nobody is left in it (waiting at most `leave` for outside
/// programs, which leave once the world is gone); files under a living node are never removed
/// (a monitor or an echo tool may outlive the run): the error then names who stayed.
pub fn remove_domain_files_when_empty(domain: &str, leave: Duration) -> std::io::Result<usize> {
    let staying = wait_until_domain_empty(domain, leave);
    if staying.is_empty() {
        return ipc::remove_domain_files(domain);
    }
    let who: Vec<String> = staying.iter().map(|n| format!("{} (pid {})", n.name, n.pid)).collect();
    Err(std::io::Error::other(format!("outside node(s) {} still in the domain; their files were left", who.join(", "))))
}

/// After a monitor (`swarm list`, `echo`, `hz`, `bw`) left `domain`: removes the files it made
/// there when the domain has no run (no domain lock: `swarm run` and `swarm agents` take it
/// before they create anything, and a crashed run's lock is kept for the next run to find) and
/// nobody else lives in it; otherwise leaves everything. A monitor of an empty domain no longer
/// leaves its directories and iceoryx2 management file behind.
pub fn tidy_after_monitor(domain: &str) {
    let lock = super::domain_lock::lock_path(domain);
    let Ok(cfg) = ipc::domain_config(domain) else { return };
    if lock.exists() || !ipc::alive_nodes(&cfg).is_ok_and(|a| a.is_empty()) {
        return;
    }
    // once more just before: a run that took the lock during the look at the nodes is left alone
    // (its children create their nodes only after its preflight; a run locking between this look
    // and the removal below is not excluded)
    if !lock.exists() {
        let _ = ipc::remove_domain_files(domain);
    }
}

/// What the agents reported about their inputs, one line per robot with a problem: rejected
/// samples per stream and reason, silent streams (and when), fallback ticks; then the commands
/// the world rejected, one line per robot.
pub fn input_report(stats: &[ProcessStats]) -> Vec<String> {
    let mut out = agent_input_report(stats);
    for w in stats.iter().filter_map(ProcessStats::world) {
        for (robot, r) in w.plant.commands_rejected.iter().enumerate().filter(|(_, r)| r.total > 0) {
            let why: Vec<String> =
                r.reasons().iter().filter(|(_, n)| *n > 0).map(|(k, n)| format!("{n} {k}")).collect();
            out.push(format!("robot {robot}: {} command(s) rejected by the world ({})", r.total, why.join(", ")));
        }
        for (robot, n) in w.plant.commands_link_lost.iter().enumerate().filter(|(_, n)| **n > 0) {
            out.push(format!(
                "robot {robot}: {n} command(s) lost on the link (taken as no command; the watchdog ages the held one)"
            ));
        }
    }
    out
}

fn agent_input_report(stats: &[ProcessStats]) -> Vec<String> {
    let mut out = Vec::new();
    for s in stats {
        let Some(robot) = s.name.strip_prefix("robot_agent-") else { continue };
        let Some(a) = s.agent() else { continue };
        let c = &a.counters;
        let mut parts = Vec::new();
        for (stream, st) in [("odometry", &c.odometry), ("neighbors", &c.neighbors)] {
            if st.rejected > 0 {
                let why: Vec<String> = st
                    .rejections()
                    .iter()
                    .filter(|(_, n)| *n > 0)
                    .map(|(r, n)| format!("{n} {}", r.replace('_', " ")))
                    .collect();
                parts.push(format!("{} {stream} sample(s) rejected ({})", st.rejected, why.join(", ")));
            }
            if st.link_lost > 0 {
                parts
                    .push(format!("{} {stream} sample(s) lost on the link ({} stale tick(s))", st.link_lost, st.stale));
            }
            if st.lost > 0 {
                let first = st.lost_first_s.unwrap_or(f64::NAN);
                parts.push(format!("{stream} lost its outside publisher {}× (first at t = {first:.3} s)", st.lost));
            }
            if st.silent > 0 {
                let first = st.silent_first_s.unwrap_or(f64::NAN);
                parts.push(format!("{stream} went silent {}× (first at t = {first:.3} s)", st.silent));
            }
        }
        let (brake, hold) = (c.fallback_brake_ticks, c.fallback_hold_ticks);
        if brake > 0 || hold > 0 {
            parts.push(format!("{brake} braking and {hold} holding fallback tick(s)"));
        }
        if !parts.is_empty() {
            out.push(format!("robot {robot}: {}", parts.join("; ")));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::report::stats::{AgentStats, NodeStats, WorldStats};

    #[test]
    fn run_node_names() {
        for n in ["world", "relative_sensor", "robot_agent-0", "robot_agent-127", "recorder", LAUNCHER_NODE] {
            assert!(is_run_node(n), "{n}");
        }
        for n in ["robot_agent-", "robot_agent-x", "neighbor_sensor", "hil", ""] {
            assert!(!is_run_node(n), "{n}");
        }
    }

    #[test]
    fn report_names_robot_stream_and_reason() {
        let mut a = AgentStats::default();
        let c = &mut a.counters;
        c.neighbors.rejected = 3;
        c.neighbors.rejected_nonfinite = 2;
        c.neighbors.rejected_backwards = 1;
        c.odometry.silent = 1;
        c.odometry.silent_first_s = Some(0.5);
        c.neighbors.lost = 1;
        c.neighbors.lost_first_s = Some(0.26);
        c.fallback_brake_ticks = 4;
        c.neighbors.link_lost = 5;
        c.neighbors.stale = 6;
        let s = ProcessStats::new("robot_agent-0", NodeStats::Agent(a));
        let quiet = ProcessStats::new("robot_agent-1", NodeStats::Agent(AgentStats::default()));
        let mut w = WorldStats::default();
        w.plant.commands_link_lost = vec![0, 0, 3];
        let world = ProcessStats::new("world", NodeStats::World(w));
        let r = input_report(&[world, s, quiet]);
        assert_eq!(r.len(), 2, "{r:?}");
        assert!(r[0].contains("5 neighbors sample(s) lost on the link (6 stale tick(s))"), "{}", r[0]);
        assert!(r[1].starts_with("robot 2: 3 command(s) lost on the link"), "{}", r[1]);
        assert!(r[0].starts_with("robot 0: "), "{}", r[0]);
        assert!(r[0].contains("3 neighbors sample(s) rejected (2 nonfinite, 1 backwards)"), "{}", r[0]);
        assert!(r[0].contains("odometry went silent 1× (first at t = 0.500 s)"), "{}", r[0]);
        assert!(r[0].contains("neighbors lost its outside publisher 1× (first at t = 0.260 s)"), "{}", r[0]);
        assert!(r[0].contains("4 braking and 0 holding"), "{}", r[0]);
    }
}
