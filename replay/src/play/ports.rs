//! The player's ports: one publisher per played service, made by runtime's port functions
//! (the services' QoS are set there and nowhere else), and the command subscribers of a
//! lock-step replay. A service that already has a living publisher is refused before anything
//! is published (the exclusive-publisher rule: one publisher per service).

use iceoryx2::prelude::ipc::Service as Ipc;
use iceoryx2::prelude::*;
use swarm_runtime::ipc::{self, PubSubFactory, TopicPublisher, TopicSubscriber};
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, Truth};

use super::plan::Kind;
use super::PlayError;

/// Processes that publish on the service of `topic` now.
fn publishers<T: std::fmt::Debug + ZeroCopySend>(topic: &PubSubFactory<T>) -> Vec<u32> {
    let mut pids = Vec::new();
    topic.dynamic_config().list_publishers(|d| {
        pids.extend(d.node_id.pid::<Ipc>().ok().map(|p| p.value() as u32));
        CallbackProgression::Continue
    });
    pids
}

fn refuse_taken<T: std::fmt::Debug + ZeroCopySend>(topic: &PubSubFactory<T>, domain: &str) -> Result<(), PlayError> {
    match publishers(topic).first() {
        Some(&pid) => Err(PlayError::Taken { service: topic.name().as_str().to_string(), pid, domain: domain.into() }),
        None => Ok(()),
    }
}

/// The publishers of the played services (`None` where a stream is not played).
pub struct Publishers {
    pub truth: Option<TopicPublisher<Truth>>,
    pub odometry: Vec<Option<TopicPublisher<Odometry>>>,
    pub neighbors: Vec<Option<TopicPublisher<Neighbors>>>,
    pub commands: Vec<Option<TopicPublisher<Command>>>,
}

impl Publishers {
    /// Publishers of `kinds` for `robots` (0..n, those selected), after checking that none of
    /// their services has a living publisher.
    pub fn create(node: &Node<Ipc>, domain: &str, kinds: &[Kind], robots: &[bool]) -> Result<Self, PlayError> {
        let err = PlayError::Ipc;
        let want = |k| kinds.contains(&k);
        // every service checked before the first publisher exists: a refusal publishes nothing
        if want(Kind::Truth) {
            refuse_taken(&ipc::open_truth(node).map_err(err)?, domain)?;
        }
        for (i, _) in robots.iter().enumerate().filter(|(_, on)| **on) {
            if want(Kind::Odometry) {
                refuse_taken(&ipc::open_odometry(node, i).map_err(err)?, domain)?;
            }
            if want(Kind::Neighbors) {
                refuse_taken(&ipc::open_neighbors(node, i).map_err(err)?, domain)?;
            }
            if want(Kind::Command) {
                refuse_taken(&ipc::open_command(node, i).map_err(err)?, domain)?;
            }
        }
        let mk = |k: Kind, i: usize, on: bool| on && want(k) && i < robots.len();
        let mut p = Publishers {
            truth: want(Kind::Truth).then(|| ipc::truth_publisher(node)).transpose().map_err(err)?,
            odometry: Vec::new(),
            neighbors: Vec::new(),
            commands: Vec::new(),
        };
        for (i, &on) in robots.iter().enumerate() {
            p.odometry
                .push(mk(Kind::Odometry, i, on).then(|| ipc::odometry_publisher(node, i)).transpose().map_err(err)?);
            p.neighbors
                .push(mk(Kind::Neighbors, i, on).then(|| ipc::neighbors_publisher(node, i)).transpose().map_err(err)?);
            p.commands
                .push(mk(Kind::Command, i, on).then(|| ipc::command_publisher(node, i)).transpose().map_err(err)?);
        }
        Ok(p)
    }
}

/// Command subscribers of the robots a lock-step replay waits for.
pub fn command_subscribers(
    node: &Node<Ipc>,
    robots: &[usize],
) -> Result<Vec<(usize, TopicSubscriber<Command>)>, PlayError> {
    robots.iter().map(|&i| Ok((i, ipc::command_subscriber(node, i).map_err(PlayError::Ipc)?))).collect()
}
