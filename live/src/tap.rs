//! The live views' window onto a running swarm: an iceoryx2 node in the run's domain that
//! subscribes to the truth (and, for the pictures, each robot's odometry and command, and the
//! recorder's progress) and hands out the newest of each. It creates no service, and it leaves
//! the domain as soon as the world's truth publisher does, so the launcher's domain clean-up
//! finds it empty.

use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use iceoryx2::node::Node;
use iceoryx2::service::ipc::Service as IpcService;
use iceoryx2::service::port_factory::PortFactory;
use swarm_runtime::ipc::{self, TopicSubscriber};
use swarm_runtime::wire::msg::{Command, Odometry, RecorderProgress, Truth};

use crate::monitor::open_sub;
use swarm_launch::RunRecord;
use swarm_record::view::frame::Frame;

/// How long a tap opened on a truth service without a publisher waits for one before it takes
/// the world for gone (the world creates the service and its publisher together).
const NO_PUBLISHER_GRACE: Duration = Duration::from_millis(500);

/// Subscriptions to a running swarm.
pub struct Tap {
    _node: Node<IpcService>,
    truth: TopicSubscriber<Truth>,
    truth_topic: ipc::PubSubFactory<Truth>,
    /// Robot i's odometry and command subscribers (`None`: no such robot in the run, or its
    /// service is not there).
    odom: Vec<Option<TopicSubscriber<Odometry>>>,
    cmd: Vec<Option<TopicSubscriber<Command>>>,
    recorder: Option<TopicSubscriber<RecorderProgress>>,
    had_publisher: bool,
    opened: std::time::Instant,
}

impl Tap {
    /// Joins `domain` and subscribes to the truth, the recorder's progress (if there is a
    /// recorder) and, with `robots` > 0, the odometry and command of those of robots
    /// `0..robots` the run has.
    pub fn open(domain: &str, robots: usize) -> anyhow::Result<Self> {
        let cfg = ipc::domain_config(domain)?;
        // no node before the world's truth exists: a node of ours in a domain nobody runs in
        // yet would make a starting launcher think the domain is taken
        let name = ipc::truth_service()?;
        let pattern = iceoryx2::service::messaging_pattern::MessagingPattern::PublishSubscribe;
        if !<IpcService as iceoryx2::service::Service>::does_exist(&name, &cfg, pattern).unwrap_or(false) {
            anyhow::bail!("no {} in domain `{domain}` yet", ipc::TRUTH_SERVICE);
        }
        let node = ipc::create_node(&cfg, "swarm-live")?;
        let truth = open_sub::<Truth>(&node, ipc::TRUTH_SERVICE, domain, None)?;
        let truth_topic = ipc::services::open_existing_pubsub::<Truth>(&node, &name, &ipc::TRUTH_QOS)?;
        let recorder = open_sub::<RecorderProgress>(&node, ipc::RECORDER_PROGRESS_SERVICE, domain, None).ok();
        let mut odom = Vec::new();
        let mut cmd = Vec::new();
        for i in 0..robots {
            odom.push(open_sub::<Odometry>(&node, &format!("swarm/robot/{i}/odometry"), domain, Some(i)).ok());
            cmd.push(open_sub::<Command>(&node, &format!("swarm/robot/{i}/command"), domain, Some(i)).ok());
        }
        let had_publisher = truth_topic.dynamic_config().number_of_publishers() > 0;
        Ok(Tap {
            _node: node,
            truth,
            truth_topic,
            odom,
            cmd,
            recorder,
            had_publisher,
            opened: std::time::Instant::now(),
        })
    }

    /// Waits up to `timeout` for new truth, then receives the newest of everything; the frame
    /// of the newest truth, or `None` if none arrived.
    pub fn next(&mut self, timeout: Duration, r_s: f64) -> anyhow::Result<Option<Frame>> {
        self.truth.wait(timeout)?;
        let Some(t) = self.truth.latest()? else { return Ok(None) };
        self.had_publisher = true;
        for s in self.odom.iter().flatten() {
            s.latest()?;
        }
        for s in self.cmd.iter().flatten() {
            s.latest()?;
        }
        let odom: Vec<_> = self.odom.iter().map(|s| s.as_ref().and_then(TopicSubscriber::last)).collect();
        let cmd: Vec<_> = self.cmd.iter().map(|s| s.as_ref().and_then(TopicSubscriber::last)).collect();
        Ok(Some(Frame::build(&t, &odom, &cmd, r_s)))
    }

    /// Samples the recorder lost so far, from its newest progress report.
    pub fn recorder_lost(&self) -> Option<u64> {
        let r = self.recorder.as_ref()?;
        let _ = r.latest();
        r.last().map(|p| p.lost)
    }

    /// The world's truth publisher has left: after having been there (at the open or in a
    /// sample), or — a world that stopped before this tap saw it — none came within
    /// [`NO_PUBLISHER_GRACE`] of the open. The tap must not outstay the world: the launcher
    /// removes the domain's files only once no node is left.
    pub fn world_left(&self) -> bool {
        let seen = self.had_publisher || self.opened.elapsed() > NO_PUBLISHER_GRACE;
        seen && self.truth_topic.dynamic_config().number_of_publishers() == 0
    }
}

/// The common start time if `run_dir/run.json` says the run is going and was started at or
/// after `since_unix_s` (not a `run.json` left by an earlier run in the same directory).
pub fn start_time(run_dir: &Path, since_unix_s: u64) -> Option<u64> {
    let text = std::fs::read_to_string(run_dir.join("run.json")).ok()?;
    let rec: RunRecord = serde_json::from_str(&text).ok()?;
    if rec.status == "running" && rec.started_unix_s >= since_unix_s {
        rec.t0_ns
    } else {
        None
    }
}

/// Opens a [`Tap`] with a readable error.
pub fn open_tap(domain: &str, robots: usize) -> anyhow::Result<Tap> {
    Tap::open(domain, robots).with_context(|| format!("the live view cannot join domain `{domain}`"))
}
