//! ROS 2 publishers as substitutes (`--ros2-external STREAM:ROBOT`): the bridge reads
//! `/swarm/robot_<i>/{neighbors_in, odom_in, cmd_in}` and publishes each sample on robot i's
//! iceoryx2 service as the stream's one outside publisher — under exactly the rules of
//! docs/CONTRACT.md "Rules for an outside publisher": the bridge opens that publisher once DDS
//! discovery shows the ROS 2 node (in lock-step: with a reader of the bridge's topics), the
//! launcher waits for the publisher and registers the bridge's process for the stream, the agent (or, for commands, the
//! world) checks every sample as it checks any outside sample (source, NaN, stamps, ticks) and
//! counts what it rejects, the lock-step barrier waits for it as for any outside stream.
//!
//! The bridge itself refuses only what the contract cannot carry, and counts it per reason:
//! `undecodable` (not the topic's type), `bad_stamp` (a negative or malformed header stamp), `second_publisher` (a DDS writer other than the first
//! one heard: one registered publisher per stream, as iceoryx2's `max_publishers = 1`). When the
//! admitted DDS writer is gone (DDS discovery no longer lists it), the bridge
//! drops its iceoryx2 publisher for good: the stream is *lost* for the agent (fallback, no
//! stall), as for an outside iceoryx2 publisher that died; a later writer is a stranger.

use std::collections::{BTreeMap, HashSet};

use ros2_client::{Gid, Node, Subscription};

use serde::Serialize;
use swarm_runtime::ipc::{self, RobotTopic, TopicPublisher};
use swarm_runtime::model::scenario::ExternalOverride;
use swarm_runtime::wire::msg as wire;

use crate::dds::{self, QosKind};
use crate::map::robot_topic;
use crate::msg::{self, RosMessage};

/// A substituted stream: `stream` of robot `robot`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stream {
    pub stream: RobotTopic,
    pub robot: usize,
}

impl Stream {
    /// The ROS 2 topic a substitute publishes on.
    pub fn topic(&self) -> String {
        robot_topic(self.robot, in_leaf(self.stream))
    }
}

/// The DDS topic name of the ROS 2 topic `topic` (`/…`): ROS 2's `rt` prefix.
pub fn dds_name(topic: &str) -> String {
    format!("rt{topic}")
}

/// `neighbors_in`, `odom_in`, `cmd_in`.
pub fn in_leaf(s: RobotTopic) -> &'static str {
    match s {
        RobotTopic::Neighbors => "neighbors_in",
        RobotTopic::Odometry => "odom_in",
        RobotTopic::Command => "cmd_in",
    }
}

/// The streams of `--ros2-external` values (each STREAM:ROBOTS, as `--external`).
pub fn streams(given: &[ExternalOverride], robots: usize) -> Result<Vec<Stream>, String> {
    let mut out = Vec::new();
    for g in given {
        let list: Vec<usize> = match &g.robots {
            swarm_runtime::model::scenario::RobotSet::All => (0..robots).collect(),
            swarm_runtime::model::scenario::RobotSet::List(v) => v.clone(),
        };
        for i in list {
            if i >= robots {
                return Err(format!("--ros2-external: robot {i} does not exist in a run of {robots} robots"));
            }
            let s = Stream { stream: g.stream, robot: i };
            if !out.contains(&s) {
                out.push(s);
            }
        }
    }
    Ok(out)
}

/// What one substitute did (`stats/ros2.json` `substitutes`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct SubstituteCount {
    /// The ROS 2 topic.
    pub topic: String,
    /// Samples read from DDS.
    pub received: u64,
    /// Published on iceoryx2 (the agent or world then checks them).
    pub forwarded: u64,
    /// Refused by the bridge, per reason.
    pub rejected: BTreeMap<String, u64>,
    /// The admitted DDS writer went away: the iceoryx2 publisher was dropped.
    pub lost: bool,
}

enum Port {
    Neighbors(Subscription<msg::Neighbors>, Option<TopicPublisher<wire::Neighbors>>),
    Odometry(Subscription<msg::Odometry>, Option<TopicPublisher<wire::Odometry>>),
    Command(Subscription<msg::AccelStamped>, Option<TopicPublisher<wire::Command>>),
}

/// One substitute: its DDS reader and its iceoryx2 publisher.
pub struct Substitute {
    s: Stream,
    port: Port,
    writer: Option<Gid>,
    /// The next iceoryx2 sequence number.
    seq: u64,
    /// Passes without a DDS writer on the topic since one was admitted.
    gone_passes: u32,
    pub count: SubstituteCount,
}

/// Passes in a row without a discovered writer before the admitted one counts as gone (DDS
/// discovery is updated by its own thread).
const GONE_AFTER_PASSES: u32 = 3;

fn reader<M: RosMessage>(node: &mut Node, topic: &str) -> anyhow::Result<Subscription<M>> {
    let t = dds::topic::<M>(node, topic, QosKind::Substitute)?;
    node.create_subscription::<M>(&t, None).map_err(|e| anyhow::anyhow!("creating the subscription on {topic}: {e:?}"))
}

impl Substitute {
    /// Its DDS reader on `node`; its iceoryx2 publisher comes later ([`Self::open_publisher`]).
    pub fn open(s: Stream, node: &mut Node) -> anyhow::Result<Self> {
        let topic = s.topic();
        let port = match s.stream {
            RobotTopic::Neighbors => Port::Neighbors(reader(node, &topic)?, None),
            RobotTopic::Odometry => Port::Odometry(reader(node, &topic)?, None),
            RobotTopic::Command => Port::Command(reader(node, &topic)?, None),
        };
        let count = SubstituteCount { topic, ..Default::default() };
        Ok(Substitute { s, port, writer: None, seq: 0, gone_passes: 0, count })
    }

    /// Does the iceoryx2 publisher exist (opened and not lost)?
    /// Readers of its iceoryx2 publisher (0 before it opened or once it dropped it): the
    /// agent (commands: the world) and the recorder, while they still run.
    pub fn readers(&self) -> usize {
        match &self.port {
            Port::Neighbors(_, Some(p)) => p.subscribers(),
            Port::Odometry(_, Some(p)) => p.subscribers(),
            Port::Command(_, Some(p)) => p.subscribers(),
            _ => 0,
        }
    }

    fn has_publisher(&self) -> bool {
        match &self.port {
            Port::Neighbors(_, p) => p.is_some(),
            Port::Odometry(_, p) => p.is_some(),
            Port::Command(_, p) => p.is_some(),
        }
    }

    /// Opens the iceoryx2 publisher on `ipc_node` once a ROS 2 node is there to feed it: DDS
    /// discovery (`ctx`) lists a writer on the substitute's topic and — in lock-step
    /// (`lockstep`) — that writer's participant has a reader on one of the topics the bridge
    /// writes (`ours`: their DDS names), so that the node hears the first tick's inputs (a
    /// volatile reader discovered after they were written would never get them, and the tick
    /// would wait for an answer that cannot come). The launcher waits for this publisher before
    /// the start, as for any outside publisher, so the wait for DDS discovery is its
    /// `--external-timeout`. Returns whether the publisher exists (false: not yet, or lost).
    pub fn open_publisher(
        &mut self,
        ctx: &ros2_client::Context,
        ipc_node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
        ours: &HashSet<String>,
        lockstep: bool,
    ) -> anyhow::Result<bool> {
        if self.has_publisher() || self.count.lost {
            return Ok(self.has_publisher());
        }
        let dp = ctx.domain_participant();
        let name = dds_name(&self.count.topic);
        let peers: HashSet<_> = dp
            .discovered_writers()
            .iter()
            .filter(|w| *w.publication_topic_data.topic_name() == name)
            .map(|w| w.writer_proxy.remote_writer_guid.prefix)
            .collect();
        let ready = !peers.is_empty()
            && (!lockstep
                || dp.discovered_readers().iter().any(|r| {
                    peers.contains(&r.reader_proxy.remote_reader_guid.prefix)
                        && ours.contains(r.subscription_topic_data.topic_name())
                }));
        if !ready {
            return Ok(false);
        }
        let i = self.s.robot;
        match &mut self.port {
            Port::Neighbors(_, p) => *p = Some(ipc::neighbors_publisher(ipc_node, i)?),
            Port::Odometry(_, p) => *p = Some(ipc::odometry_publisher(ipc_node, i)?),
            Port::Command(_, p) => *p = Some(ipc::command_publisher(ipc_node, i)?),
        }
        Ok(true)
    }

    fn reject(&mut self, why: &str) {
        *self.count.rejected.entry(why.into()).or_default() += 1;
    }

    /// Is `gid` the admitted writer (the first one heard)? Counts a stranger.
    fn admitted(&mut self, gid: Gid) -> bool {
        match self.writer {
            None => {
                self.writer = Some(gid);
                true
            }
            Some(w) if w == gid => true,
            Some(_) => {
                self.reject("second_publisher");
                false
            }
        }
    }

    /// Takes every sample DDS holds, forwards the good ones; then checks that the admitted
    /// writer is still there (`ctx`: the bridge's, whose discovery lists the writers).
    pub fn pass(&mut self, ctx: &ros2_client::Context) {
        if !self.has_publisher() && !self.count.lost {
            return; // not open yet: the samples wait in the DDS reader
        }
        loop {
            let got = match &self.port {
                Port::Neighbors(sub, _) => take(sub).map(|o| o.map(|(m, g)| (Sample::Neighbors(m), g))),
                Port::Odometry(sub, _) => take(sub).map(|o| o.map(|(m, g)| (Sample::Odometry(m), g))),
                Port::Command(sub, _) => take(sub).map(|o| o.map(|(m, g)| (Sample::Command(m), g))),
            };
            let (sample, gid) = match got {
                Ok(Some(x)) => x,
                Ok(None) => break,
                Err(()) => {
                    self.count.received += 1;
                    self.reject("undecodable");
                    continue;
                }
            };
            self.count.received += 1;
            if !self.admitted(gid) {
                continue;
            }
            if let Err(why) = self.forward(sample) {
                self.reject(why);
            }
        }
        if let (Some(w), false) = (self.writer, self.count.lost) {
            let alive = ctx
                .domain_participant()
                .discovered_writers()
                .iter()
                .any(|d| Gid::from(d.writer_proxy.remote_writer_guid) == w);
            if !alive {
                self.gone_passes += 1;
            } else {
                self.gone_passes = 0;
            }
            if self.gone_passes >= GONE_AFTER_PASSES {
                self.lose();
            }
        }
    }

    /// The admitted writer is gone: the iceoryx2 publisher goes too, for good.
    fn lose(&mut self) {
        self.count.lost = true;
        match &mut self.port {
            Port::Neighbors(_, p) => *p = None,
            Port::Odometry(_, p) => *p = None,
            Port::Command(_, p) => *p = None,
        }
        eprintln!(
            "{}: the ROS 2 publisher of {} is gone: robot {}'s stream is lost",
            crate::ROS2,
            self.count.topic,
            self.s.robot
        );
    }

    /// Publishes the sample on iceoryx2 as it came (stamped with this publisher's `seq` and
    /// CLOCK_MONOTONIC `publish_time_ns`; `source` as the message says for neighbours, robot i
    /// for the others, whose standard types name no robot).
    fn forward(&mut self, sample: Sample) -> Result<(), &'static str> {
        let (seq, now, i) = (self.seq, ipc::monotonic_ns(), self.s.robot as u32);
        let stamp = |h: &mut wire::Header, source: u32| {
            (h.seq, h.publish_time_ns, h.source) = (seq, now, source);
        };
        let sent = match (&self.port, sample) {
            (Port::Neighbors(_, Some(p)), Sample::Neighbors(m)) => {
                let mut w = neighbors_in(&m)?;
                stamp(&mut w.header, m.robot);
                p.publish_raw(w).is_ok()
            }
            (Port::Odometry(_, Some(p)), Sample::Odometry(m)) => {
                let mut w = odometry_in(&m)?;
                stamp(&mut w.header, i);
                p.publish_raw(w).is_ok()
            }
            (Port::Command(_, Some(p)), Sample::Command(m)) => {
                let mut w = command_in(&m)?;
                stamp(&mut w.header, i);
                p.publish_raw(w).is_ok()
            }
            _ => return Err("after_loss"),
        };
        if !sent {
            return Err("send_failed");
        }
        self.seq += 1;
        self.count.forwarded += 1;
        Ok(())
    }
}

enum Sample {
    Neighbors(msg::Neighbors),
    Odometry(msg::Odometry),
    Command(msg::AccelStamped),
}

/// One sample and its writer; `Err` for one that does not decode as the topic's type.
fn take<M: RosMessage>(sub: &Subscription<M>) -> Result<Option<(M, Gid)>, ()> {
    match sub.take() {
        Ok(Some((m, info))) => Ok(Some((m, info.publisher_gid()))),
        Ok(None) => Ok(None),
        Err(_) => Err(()),
    }
}

/// The sample time of a ROS 2 header stamp (the run's clock).
fn stamp_ns(h: &msg::Header) -> Result<u64, &'static str> {
    h.stamp.to_ns().ok_or("bad_stamp")
}

/// swarm_msgs/Neighbors → the contract's Neighbors: `count` = the number of entries (more
/// than 32 stays more, and the agent rejects it as over capacity, as any outside sample; the
/// first 32 fill the table), `source` = the message's `robot` (the agent checks it); seq and
/// publish time are the publisher's.
pub fn neighbors_in(m: &msg::Neighbors) -> Result<wire::Neighbors, &'static str> {
    let mut n = wire::Neighbors {
        header: wire::Header { sample_time_ns: stamp_ns(&m.header)?, ..Default::default() },
        count: u32::try_from(m.neighbors.len()).unwrap_or(u32::MAX),
        truncated: m.truncated,
        ..Default::default()
    };
    for (slot, x) in n.rel.iter_mut().zip(&m.neighbors) {
        *slot = wire::NeighborRel { p: x.p, v: x.v };
    }
    Ok(n)
}

/// nav_msgs/Odometry → the contract's Odometry: p̂ = pose position (x, y), v̂ = twist linear
/// (x, y), active.
pub fn odometry_in(m: &msg::Odometry) -> Result<wire::Odometry, &'static str> {
    let (p, v) = (m.pose.pose.position, m.twist.twist.linear);
    Ok(wire::Odometry {
        header: wire::Header { sample_time_ns: stamp_ns(&m.header)?, ..Default::default() },
        p_hat: [p.x, p.y],
        v_hat: [v.x, v.y],
        flags: wire::FLAG_ACTIVE,
        ..Default::default()
    })
}

/// geometry_msgs/AccelStamped → the contract's Command: a_c = linear (x, y) for the tick of
/// the header stamp; no v_c, no input stamps (a ROS 2 controller's are its own).
pub fn command_in(m: &msg::AccelStamped) -> Result<wire::Command, &'static str> {
    let a = m.accel.linear;
    Ok(wire::Command {
        header: wire::Header { sample_time_ns: stamp_ns(&m.header)?, ..Default::default() },
        a_c: [a.x, a.y],
        ..Default::default()
    })
}
