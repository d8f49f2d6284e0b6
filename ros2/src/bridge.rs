//! The `swarm ros2` process: subscribes to the run's iceoryx2 services, maps each sample
//! ([`crate::map::Mapper`]) and publishes it on DDS as ROS 2 topics; writes
//! `stats/ros2.json` (counts per topic) at the end.

use std::collections::{BTreeMap, HashSet};
use std::net::IpAddr;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::anyhow;
use ros2_client::{Node, Publisher};
use serde::Serialize;
use swarm_runtime::ipc::{self, TopicSubscriber};
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;
use swarm_runtime::protocol::{self, ChildArgs};
use swarm_runtime::report;
use swarm_runtime::wire::msg as wire;

use crate::dds::{self, QosKind};
use crate::map::{robot_topic, Mapper, Out, Rates, ROBOT_STATES_TOPIC};
use crate::msg::{self, RosMessage};
use crate::substitute::{dds_name, Stream, Substitute, SubstituteCount};

/// The bridge's name among the run's processes (`ros2.log`, `stats/ros2.json`).
pub const ROS2: &str = "ros2";

/// How the bridge is set up beyond the child arguments.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// `--ros2-rate` (Hz) of the state topics.
    pub rate_hz: f64,
    /// DDS domain (`ROS_DOMAIN_ID`).
    pub ros_domain_id: u16,
    /// Interfaces DDS may use (empty: all).
    pub interfaces: Vec<IpAddr>,
    /// Streams taken from ROS 2 publishers (`--ros2-external`).
    pub substitutes: Vec<Stream>,
}

/// Counts of one ROS 2 topic.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct TopicCount {
    /// Messages written.
    pub published: u64,
    /// Writes DDS refused (a full reliable window): the message was dropped.
    pub failed: u64,
}

/// `stats/ros2.json`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BridgeStats {
    pub name: String,
    pub ros_domain_id: u16,
    pub rate_hz: f64,
    pub period_ns: u64,
    pub markers_period_ns: u64,
    /// iceoryx2 samples taken, per service kind (`truth`, `odometry`, `neighbors`, `command`).
    pub received: BTreeMap<String, u64>,
    /// Per ROS 2 topic.
    pub topics: BTreeMap<String, TopicCount>,
    /// Per substitute (`--ros2-external`).
    pub substitutes: Vec<SubstituteCount>,
    /// Wall time from the start to the end of the loop (s).
    pub wall_s: f64,
    /// CPU (user + system, every thread: the DDS ones included) of the bridge process from the
    /// start to the end of the loop (s): what the run cost it (`swarm bench --ros2`).
    pub loop_cpu_s: f64,
    /// CPU (user + system, every thread) of the bridge process over its whole life (s).
    pub cpu_s: f64,
}

/// The DDS publishers, one per topic.
struct Pubs {
    odom: Vec<Publisher<msg::Odometry>>,
    estimate: Vec<Publisher<msg::Odometry>>,
    cmd: Vec<Publisher<msg::AccelStamped>>,
    neighbors: Vec<Publisher<msg::Neighbors>>,
    tf: Publisher<msg::TFMessage>,
    clock: Publisher<msg::Clock>,
    markers: Publisher<msg::MarkerArray>,
    states: Publisher<msg::RobotStates>,
    /// The DDS names of every topic above.
    dds_names: HashSet<String>,
}

fn per_robot<M: RosMessage>(node: &mut Node, n: usize, leaf: &str, k: QosKind) -> anyhow::Result<Vec<Publisher<M>>> {
    (0..n).map(|i| Ok(dds::publisher::<M>(node, &robot_topic(i, leaf), k)?)).collect()
}

impl Pubs {
    fn create(node: &mut Node, n: usize) -> anyhow::Result<Self> {
        let leaves = ["odom", "odom_estimate", "cmd", "neighbors"];
        let mut dds_names: HashSet<String> =
            (0..n).flat_map(|i| leaves.map(|l| dds_name(&robot_topic(i, l)))).collect();
        dds_names.extend(["/tf", "/clock", "/swarm/markers", ROBOT_STATES_TOPIC].map(dds_name));
        Ok(Pubs {
            dds_names,
            odom: per_robot(node, n, "odom", QosKind::State)?,
            estimate: per_robot(node, n, "odom_estimate", QosKind::State)?,
            cmd: per_robot(node, n, "cmd", QosKind::Default)?,
            neighbors: per_robot(node, n, "neighbors", QosKind::State)?,
            tf: dds::publisher(node, "/tf", QosKind::Tf)?,
            clock: dds::publisher(node, "/clock", QosKind::Clock)?,
            markers: dds::publisher(node, "/swarm/markers", QosKind::Default)?,
            states: dds::publisher(node, ROBOT_STATES_TOPIC, QosKind::State)?,
        })
    }

    /// Writes `out`; counts it under its topic.
    fn publish(&self, out: Out, topics: &mut BTreeMap<String, TopicCount>) {
        let topic = out.topic();
        count(topic, self.write(out), topics);
    }

    fn write(&self, out: Out) -> bool {
        match out {
            Out::Odom(i, m) => self.odom[i].publish(m).is_ok(),
            Out::Estimate(i, m) => self.estimate[i].publish(m).is_ok(),
            Out::Cmd(i, m) => self.cmd[i].publish(m).is_ok(),
            Out::Neighbors(i, m) => self.neighbors[i].publish(m).is_ok(),
            Out::Tf(m) => self.tf.publish(m).is_ok(),
            Out::Clock(m) => self.clock.publish(m).is_ok(),
            Out::Markers(m) => self.markers.publish(m).is_ok(),
            Out::States(m) => self.states.publish(m).is_ok(),
        }
    }
}

fn count(topic: String, ok: bool, topics: &mut BTreeMap<String, TopicCount>) {
    let c = topics.entry(topic).or_default();
    if ok {
        c.published += 1;
    } else {
        c.failed += 1;
    }
}

/// The iceoryx2 side: every service the bridge reads.
struct Ports {
    truth: TopicSubscriber<wire::Truth>,
    odom: Vec<TopicSubscriber<wire::Odometry>>,
    nbrs: Vec<TopicSubscriber<wire::Neighbors>>,
    cmds: Vec<TopicSubscriber<wire::Command>>,
    node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
}

impl Ports {
    fn open(args: &ChildArgs, n: usize) -> anyhow::Result<Self> {
        let cfg = args.ipc_config()?;
        let node = ipc::create_node(&cfg, ROS2)?;
        Ok(Ports {
            truth: ipc::truth_subscriber(&node)?,
            odom: (0..n).map(|i| ipc::odometry_subscriber(&node, i)).collect::<Result<_, _>>()?,
            nbrs: (0..n).map(|i| ipc::neighbors_subscriber(&node, i)).collect::<Result<_, _>>()?,
            cmds: (0..n).map(|i| ipc::command_subscriber(&node, i)).collect::<Result<_, _>>()?,
            node,
        })
    }

    /// One pass: every waiting sample through the mapper, out to DDS.
    fn pass(&self, m: &mut Mapper, pubs: &Pubs, stats: &mut BridgeStats) -> anyhow::Result<()> {
        let mut outs = Vec::new();
        let mut push = |o: Out| outs.push(o);
        let got = self.truth.drain(|t| m.truth(t, &mut push))?;
        *stats.received.entry("truth".into()).or_default() += got as u64;
        for i in 0..self.odom.len() {
            let got = self.odom[i].drain(|o| m.odometry(i, o, &mut push))?;
            *stats.received.entry("odometry".into()).or_default() += got as u64;
            let got = self.nbrs[i].drain(|o| m.neighbors(i, o, &mut push))?;
            *stats.received.entry("neighbors".into()).or_default() += got as u64;
            let got = self.cmds[i].drain(|o| m.command(i, o, &mut push))?;
            *stats.received.entry("command".into()).or_default() += got as u64;
        }
        // in the mapper's order: a truth's robot states before its odometry
        for o in outs {
            pubs.publish(o, &mut stats.topics);
        }
        Ok(())
    }
}

/// How long the bridge sleeps on the truth's or a command's wake-up between passes at most (with substitutes:
/// how long a ROS 2 sample may wait for the bridge).
const PASS_WAIT: Duration = Duration::from_millis(5);
const SUBSTITUTE_PASS_WAIT: Duration = Duration::from_millis(1);
/// How long the substitutes' publishers outlive the world at most, for their readers to leave.
const LINGER: Duration = Duration::from_secs(5);

/// The `swarm ros2` process (see the module documentation).
pub fn run_bridge(args: &ChildArgs, o: &BridgeOptions) -> anyhow::Result<()> {
    let stop = ipc::install_stop_handler()?;
    let prep = Scenario::load(&args.scenario)?.prepare()?;
    let sc = &prep.scenario;
    let n = sc.robots;
    let dt_ns = (sc.timing.physics_dt_s * 1e9).round() as u64;
    let rates = Rates::new(o.rate_hz, dt_ns).map_err(|e| anyhow!(e))?;
    let ports = Ports::open(args, n)?;
    let ctx = dds::context(o.ros_domain_id, &o.interfaces)?;
    let mut node = dds::node(&ctx)?;
    let pubs = Pubs::create(&mut node, n)?;
    let mut subs = o.substitutes.iter().map(|&s| Substitute::open(s, &mut node)).collect::<anyhow::Result<Vec<_>>>()?;
    let ours = pubs.dds_names.clone();
    let lockstep = args.stepping == Stepping::Lockstep;
    let open = |subs: &mut Vec<Substitute>| -> anyhow::Result<()> {
        for s in subs.iter_mut() {
            s.open_publisher(&ctx, &ports.node, &ours, lockstep)?;
        }
        Ok(())
    };
    let wait = if subs.is_empty() { PASS_WAIT } else { SUBSTITUTE_PASS_WAIT };
    let mut mapper = Mapper::new(rates, n, &prep.tube, sc.controller.r_s);
    eprintln!(
        "{ROS2}: {n} robots to ROS 2 domain {} every {} ms (markers every {} ms), interfaces {:?}",
        o.ros_domain_id,
        rates.period_ns as f64 * 1e-6,
        rates.markers_ns as f64 * 1e-6,
        o.interfaces
    );
    let mut stats = BridgeStats {
        name: ROS2.into(),
        ros_domain_id: o.ros_domain_id,
        rate_hz: 1e9 / rates.period_ns as f64,
        period_ns: rates.period_ns,
        markers_period_ns: rates.markers_ns,
        ..Default::default()
    };
    ready_and_wait_start(args, || open(&mut subs))?;
    let started = ipc::monotonic_ns();
    let loop_cpu = report::cpu_times();
    let mut seen_world = false;
    // woken by the truth and by every command (a command goes out at once, not at the next
    // truth: `swarm bench --ros2` measures that hop)
    let mut listeners = vec![ports.truth.listener()];
    listeners.extend(ports.cmds.iter().map(|c| c.listener()));
    let waitset = ipc::AnyWaitSet::new()?;
    let woken = waitset.attach(&listeners)?;
    loop {
        let stopping = stop.load(Ordering::SeqCst);
        if !stopping {
            woken.wait(wait)?;
        }
        ports.pass(&mut mapper, &pubs, &mut stats)?;
        open(&mut subs)?; // standalone: no start to wait for
        for s in &mut subs {
            s.pass(&ctx);
        }
        // the end rule: the world that published the truth has left
        let alive = ports.truth.publisher_alive();
        seen_world |= alive;
        if stopping || (seen_world && !alive) {
            break;
        }
    }
    // the world left (the run ended, e.g. every robot passed): an agent may still be at its
    // last tick, reading a substitute's stream — leave only once its readers have (at most
    // LINGER), or the agent would take the end for a lost outside publisher
    let until = std::time::Instant::now() + LINGER;
    while !stop.load(Ordering::SeqCst) && subs.iter().any(|s| s.readers() > 0) && std::time::Instant::now() < until {
        for s in &mut subs {
            s.pass(&ctx);
        }
        std::thread::sleep(SUBSTITUTE_PASS_WAIT);
    }
    stats.wall_s = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    stats.loop_cpu_s = report::cpu_since(loop_cpu);
    stats.cpu_s = report::cpu_since((0.0, 0.0));
    stats.substitutes = subs.into_iter().map(|s| s.count).collect();
    write_stats(&args.stats_path(ROS2), &stats)
}

/// How often the substitutes' ROS 2 nodes are looked for while the start is awaited.
const DISCOVERY_POLL: Duration = Duration::from_millis(5);

/// Ready, then the start — and meanwhile `open` (the substitutes' iceoryx2 publishers, which
/// the launcher waits for before it sends the start) every [`DISCOVERY_POLL`].
fn ready_and_wait_start(args: &ChildArgs, mut open: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<()> {
    if args.standalone {
        return Ok(());
    }
    protocol::announce_ready().map_err(|e| anyhow!("telling the launcher we are ready: {e}"))?;
    let start = std::thread::spawn(protocol::wait_start);
    while !start.is_finished() {
        open()?;
        std::thread::sleep(DISCOVERY_POLL);
    }
    start.join().map_err(|_| anyhow!("the thread waiting for the start panicked"))??;
    Ok(())
}

fn write_stats(path: &std::path::Path, s: &BridgeStats) -> anyhow::Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| anyhow!("cannot create {}: {e}", d.display()))?;
    }
    let text = serde_json::to_string_pretty(s)?;
    std::fs::write(path, text).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}
