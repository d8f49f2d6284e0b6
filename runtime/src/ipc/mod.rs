//! The inter-process communication layer: iceoryx2 0.10 (`ipc::Service`, zero-copy shared
//! memory) domains, nodes, the swarm's services and their QoS, port bundles, pacing and waiting.
//!
//! # Domains
//! A run lives in one *domain* ([`domain_config`]): its own shm prefix (`swarm_<domain>.`) and
//! root directory (`/dev/shm/iox2/swarm_<domain>/`, on tmpfs), so two runs never see each other even with
//! the same service names. [`domain_is_busy`] / [`cleanup_stale`] deal with living and dead
//! nodes; [`remove_domain_files`] / [`leftover_files`] clean up after all processes exited.
//!
//! # Signal policy (one for the whole project)
//! * Every `NodeBuilder` and `WaitSetBuilder` uses `SignalHandlingMode::Disabled`
//!   ([`create_node`], [`wait_any`]): iceoryx2 never installs its own signal handler (which
//!   would otherwise, on the first `wait`, capture SIGINT/SIGTERM and also swallow SIGTSTP,
//!   SIGCONT, SIGUSR1 …, and fight with `ctrlc`).
//! * `ctrlc` (feature `termination`: SIGINT, SIGTERM, SIGHUP) is the single owner of signals:
//!   [`install_stop_handler`] sets a process-global flag, read with [`stop_requested`].
//!   Binaries call it first thing in `main`. Nothing else in the project may install signal
//!   handlers. Other signals keep their default action (Ctrl-Z suspends, SIGKILL kills).
//! * Loops check the flag: [`Pacer::wait_next`] returns `None`, the wait helpers return with
//!   `stopped`, and every blocking sleep or wait is cut into slices of at most [`STOP_POLL`]
//!   (the signal may land on another thread and not interrupt it). An interrupted wait
//!   (EINTR, iceoryx2 `Interrupt`) is treated as "check the flag", never as an error.
//! * On stop, a process returns from its loop and drops its ports and node, which removes its
//!   resources; a process that is killed (SIGKILL) leaves stale resources that the next
//!   [`cleanup_stale`] / [`domain_is_busy`] / node creation in the domain removes.
//!
//! # Services
//! docs/MODEL.md §6 names (`swarm/world/truth`, `swarm/robot/{i}/{odometry,neighbors,command}`), each
//! with a same-named event service for wake-ups. QoS is set only in [`services`]
//! ([`open_truth`], [`open_odometry`], [`open_neighbors`], [`open_command`], [`open_event`]):
//! one publisher per service, history 1, safe overflow (latest value, a publisher never blocks),
//! queues of 64 on the per-step topics (truth, odometry, neighbours) and 16 on commands. See
//! [`TRUTH_QOS`], [`ODOMETRY_QOS`], [`NEIGHBORS_QOS`], [`ROBOT_TOPIC_QOS`], [`EVENT_QOS`]. A recorder reports its
//! progress on `swarm/recorder/progress`, on which a lockstep world waits ([`RecorderGate`]).
//!
//! # Ports
//! [`TopicPublisher`] (publisher + notifier: stamp, send, notify) and [`TopicSubscriber`]
//! (subscriber + listener: newest copy, drain, wait). `ipc::Service` ports are `!Send` and
//! `!Sync`: create them on the thread that uses them.
//!
//! # Time
//! [`monotonic_ns`] (CLOCK_MONOTONIC) and [`Pacer`] (absolute deadlines with
//! `clock_nanosleep(TIMER_ABSTIME)`, deadline-miss counting, [`LatePolicy`]).

#![warn(missing_docs)]

mod domain;
mod error;
mod listener;
mod node;
mod pacing;
mod ports;
mod record_gate;
pub mod services;
mod wait;

pub use domain::{
    alive_nodes, cleanup_stale, domain_config, domain_is_busy, domain_prefix, domain_root, launched_config,
    leftover_files, remove_domain_files, validate_domain, AliveNode, CleanupReport, DEFAULT_DOMAIN, DOMAIN_ROOT_BASE,
    MAX_DOMAIN_LEN, SHM_DIR,
};
pub use error::{IpcError, IpcErrorKind};
pub use listener::listener_timed_wait;
pub use node::{create_node, install_stop_handler, request_stop, stop_flag, stop_requested};
pub use pacing::{
    monotonic_ns, set_min_timer_slack, sleep_until, unix_ns_at, LatePolicy, Pacer, Sleep, Tick, STOP_POLL,
};
pub use ports::{
    command_publisher, command_publisher_pids, command_subscriber, guarded_command_subscriber, neighbors_publisher,
    neighbors_subscriber, odometry_publisher, odometry_subscriber, publisher_pids, recorder_progress_publisher,
    recorder_progress_subscriber, run_info_publisher, run_info_subscriber, truth_publisher, truth_subscriber, Message,
    Refused, TopicPublisher, TopicSubscriber,
};
pub use record_gate::{GateSync, RecorderGate, RECORDER_TIMEOUT};
pub use services::{
    command_service, data_segment_bytes, estimated_shm_bytes, neighbors_service, odometry_service, open_command,
    open_event, open_neighbors, open_odometry, open_recorder_progress, open_run_info, open_truth,
    recorder_progress_service, recorder_wake_service, robot_service, run_info_service, sample_bytes, truth_service,
    EventFactory, EventQos, PubSubFactory, PubSubQos, RobotTopic, EVENT_QOS, NEIGHBORS_QOS, ODOMETRY_QOS,
    RECORDER_PROGRESS_QOS, RECORDER_PROGRESS_SERVICE, RECORDER_WAKE_SERVICE, RECORDER_WINDOW_STEPS, ROBOT_TOPIC_QOS,
    RUN_INFO_QOS, RUN_INFO_SERVICE, STEP_TOPIC_BUFFER, TRUTH_QOS, TRUTH_SERVICE,
};
pub use wait::{
    wait_all_fired, wait_any, wait_for_sample_time, wait_until_all, wait_until_all_with_stop, AnyWaitSet,
    AttachedListeners, WaitAll,
};

#[cfg(test)]
mod tests;
