//! Service names (docs/MODEL.md §6) and the one place where their QoS is set.
//!
//! Every process opens a service through the function here, so creator and openers always
//! request identical QoS whoever comes first (iceoryx2 checks an opener's values as minimums
//! against the creator's, and safe overflow must match exactly). A foreign participant (C, C++,
//! Python) must request the same numbers: they are public constants.

use std::fmt::Debug;

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use super::error::{IpcError, IpcErrorKind};
use crate::wire::msg::{Command, Neighbors, Odometry, RecorderProgress, RunInfo, Truth, MAX_ROBOTS};
pub use crate::wire::topics::{
    data_segment_bytes, estimated_shm_bytes, robot_service_str, sample_bytes, EventQos, PubSubQos, RobotTopic,
    EVENT_QOS, NEIGHBORS_QOS, ODOMETRY_QOS, PUBLISHER_MAX_LOANED_SAMPLES, RECORDER_PROGRESS_QOS,
    RECORDER_PROGRESS_SERVICE, RECORDER_WAKE_SERVICE, RECORDER_WINDOW_STEPS, ROBOT_TOPIC_QOS, RUN_INFO_QOS,
    RUN_INFO_SERVICE, RUN_MAX_NODES, STEP_TOPIC_BUFFER, TRUTH_QOS, TRUTH_SERVICE,
};

/// Port factory of a publish-subscribe service of payload `T` (no user header).
pub type PubSubFactory<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// Port factory of an event service.
pub type EventFactory = event::PortFactory<ipc::Service>;

fn check_robot(robot: usize, service: &str) -> Result<(), IpcError> {
    if robot >= MAX_ROBOTS {
        return Err(IpcError::new(IpcErrorKind::InvalidArgument, "checking the robot index")
            .on_service(service)
            .for_robot(Some(robot))
            .detail(format!("robot index {robot} is out of range (MAX_ROBOTS = {MAX_ROBOTS})")));
    }
    Ok(())
}

fn service_name(name: &str, robot: Option<usize>) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| {
        IpcError::new(IpcErrorKind::InvalidArgument, "building the service name")
            .on_service(name)
            .for_robot(robot)
            .caused_by(e)
    })
}

/// `swarm/world/truth`.
pub fn truth_service() -> Result<ServiceName, IpcError> {
    service_name(TRUTH_SERVICE, None)
}

/// `swarm/recorder/progress`.
pub fn recorder_progress_service() -> Result<ServiceName, IpcError> {
    service_name(RECORDER_PROGRESS_SERVICE, None)
}

/// `swarm/run/info`.
pub fn run_info_service() -> Result<ServiceName, IpcError> {
    service_name(RUN_INFO_SERVICE, None)
}

/// `swarm/recorder/wake`.
pub fn recorder_wake_service() -> Result<ServiceName, IpcError> {
    service_name(RECORDER_WAKE_SERVICE, None)
}

/// `swarm/robot/{i}/{topic}`; fails if `robot >= MAX_ROBOTS`.
pub fn robot_service(topic: RobotTopic, robot: usize) -> Result<ServiceName, IpcError> {
    let s = robot_service_str(topic, robot);
    check_robot(robot, &s)?;
    service_name(&s, Some(robot))
}

/// `swarm/robot/{i}/odometry`.
pub fn odometry_service(robot: usize) -> Result<ServiceName, IpcError> {
    robot_service(RobotTopic::Odometry, robot)
}

/// `swarm/robot/{i}/neighbors`.
pub fn neighbors_service(robot: usize) -> Result<ServiceName, IpcError> {
    robot_service(RobotTopic::Neighbors, robot)
}

/// `swarm/robot/{i}/command`.
pub fn command_service(robot: usize) -> Result<ServiceName, IpcError> {
    robot_service(RobotTopic::Command, robot)
}

/// Opens (or creates) the publish-subscribe service `name` of payload `T` with `qos`.
/// The typed `open_*` functions below are the ones processes use.
pub fn open_pubsub<T: Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    qos: &PubSubQos,
    robot: Option<usize>,
) -> Result<PubSubFactory<T>, IpcError> {
    node.service_builder(name)
        .publish_subscribe::<T>()
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .history_size(qos.history_size)
        .subscriber_max_buffer_size(qos.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(qos.subscriber_max_borrowed_samples)
        .enable_safe_overflow(qos.safe_overflow)
        .open_or_create()
        .map_err(|e| {
            IpcError::new(IpcErrorKind::Service, "opening the publish-subscribe service")
                .on_service(name.as_str())
                .for_robot(robot)
                .caused_by(e)
        })
}

/// Opens the existing publish-subscribe service `name` of payload `T`, requesting `qos` (for
/// inspection tools, which must not create services): fails with [`IpcErrorKind::Service`] if
/// it does not exist.
pub fn open_existing_pubsub<T: Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    qos: &PubSubQos,
) -> Result<PubSubFactory<T>, IpcError> {
    node.service_builder(name)
        .publish_subscribe::<T>()
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .history_size(qos.history_size)
        .subscriber_max_buffer_size(qos.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(qos.subscriber_max_borrowed_samples)
        .enable_safe_overflow(qos.safe_overflow)
        .open()
        .map_err(|e| {
            IpcError::new(IpcErrorKind::Service, "opening the existing publish-subscribe service")
                .on_service(name.as_str())
                .caused_by(e)
        })
}

/// Opens the existing event service `name` ([`EVENT_QOS`]); fails if it does not exist.
pub fn open_existing_event(node: &Node<ipc::Service>, name: &ServiceName) -> Result<EventFactory, IpcError> {
    node.service_builder(name)
        .event()
        .max_notifiers(EVENT_QOS.max_notifiers)
        .max_listeners(EVENT_QOS.max_listeners)
        .max_nodes(EVENT_QOS.max_nodes)
        .event_id_max_value(EVENT_QOS.event_id_max_value)
        .open()
        .map_err(|e| {
            IpcError::new(IpcErrorKind::Service, "opening the existing event service")
                .on_service(name.as_str())
                .caused_by(e)
        })
}

/// Opens `swarm/world/truth` ([`TRUTH_QOS`]).
pub fn open_truth(node: &Node<ipc::Service>) -> Result<PubSubFactory<Truth>, IpcError> {
    open_pubsub::<Truth>(node, &truth_service()?, &TRUTH_QOS, None)
}

/// Opens `swarm/robot/{i}/odometry` ([`ODOMETRY_QOS`]).
pub fn open_odometry(node: &Node<ipc::Service>, robot: usize) -> Result<PubSubFactory<Odometry>, IpcError> {
    open_pubsub::<Odometry>(node, &odometry_service(robot)?, &ODOMETRY_QOS, Some(robot))
}

/// Opens `swarm/robot/{i}/neighbors` ([`NEIGHBORS_QOS`]).
pub fn open_neighbors(node: &Node<ipc::Service>, robot: usize) -> Result<PubSubFactory<Neighbors>, IpcError> {
    open_pubsub::<Neighbors>(node, &neighbors_service(robot)?, &NEIGHBORS_QOS, Some(robot))
}

/// Opens `swarm/robot/{i}/command` ([`ROBOT_TOPIC_QOS`]).
pub fn open_command(node: &Node<ipc::Service>, robot: usize) -> Result<PubSubFactory<Command>, IpcError> {
    open_pubsub::<Command>(node, &command_service(robot)?, &ROBOT_TOPIC_QOS, Some(robot))
}

/// Opens `swarm/recorder/progress` ([`RECORDER_PROGRESS_QOS`]).
pub fn open_recorder_progress(node: &Node<ipc::Service>) -> Result<PubSubFactory<RecorderProgress>, IpcError> {
    open_pubsub::<RecorderProgress>(node, &recorder_progress_service()?, &RECORDER_PROGRESS_QOS, None)
}

/// Opens `swarm/run/info` ([`RUN_INFO_QOS`]).
pub fn open_run_info(node: &Node<ipc::Service>) -> Result<PubSubFactory<RunInfo>, IpcError> {
    open_pubsub::<RunInfo>(node, &run_info_service()?, &RUN_INFO_QOS, None)
}

/// Opens (or creates) the event service `name` ([`EVENT_QOS`]): the wake-up channel beside the
/// topic of the same name (a different messaging pattern, hence a different service).
pub fn open_event(node: &Node<ipc::Service>, name: &ServiceName) -> Result<EventFactory, IpcError> {
    node.service_builder(name)
        .event()
        .max_notifiers(EVENT_QOS.max_notifiers)
        .max_listeners(EVENT_QOS.max_listeners)
        .max_nodes(EVENT_QOS.max_nodes)
        .event_id_max_value(EVENT_QOS.event_id_max_value)
        .open_or_create()
        .map_err(|e| {
            IpcError::new(IpcErrorKind::Service, "opening the event service").on_service(name.as_str()).caused_by(e)
        })
}
