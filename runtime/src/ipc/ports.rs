//! Port bundles: a topic's publisher paired with its wake-up notifier, and its subscriber paired
//! with its wake-up listener.
//!
//! `ipc::Service` ports are `!Send` and `!Sync` (iceoryx2 keeps them in `Rc`): create a bundle
//! on the thread that uses it. The [`iceoryx2::prelude::Node`] itself is `Send`.

use std::cell::{Cell, RefCell};
use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::identifiers::UniqueSubscriberId;
use iceoryx2::node::NodeView as _;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::error::{IpcError, IpcErrorKind};
use super::pacing::monotonic_ns;
use super::services::{self, EventFactory, PubSubFactory, RobotTopic};
use crate::wire::msg::{Command, Neighbors, Odometry, RecorderProgress, RunInfo, Truth, SOURCE_SWARM};

pub use crate::wire::msg::Message;

mod connect;
mod used;

/// Publisher + notifier of one topic. [`TopicPublisher::publish`] stamps the header, sends,
/// then wakes the topic's listeners.
#[derive(Debug)]
pub struct TopicPublisher<T: Message> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    topic: PubSubFactory<T>,
    service: String,
    robot: Option<usize>,
    seq: Cell<u64>,
    /// The service's subscribers at the last [`TopicPublisher::serve_late_subscribers`].
    served: RefCell<Vec<UniqueSubscriberId>>,
    /// High-water mark of the bytes written into this publisher's chunks: past it every chunk
    /// is still zero as iceoryx2 created it (a send writes only the used bytes,
    /// [`Message::used_len`], and zeroes the rest up to this mark).
    dirty: Cell<usize>,
}

impl<T: Message> TopicPublisher<T> {
    /// Creates the publisher on `topic` and a notifier on `event` (the same-named event
    /// service). `robot` is used for the header's `source` (`None`: [`SOURCE_SWARM`]) and for
    /// error context. Fails with [`IpcErrorKind::Port`] (naming the service) if the topic already
    /// has its one publisher.
    pub fn create(topic: PubSubFactory<T>, event: &EventFactory, robot: Option<usize>) -> Result<Self, IpcError> {
        let service = topic.name().as_str().to_string();
        let publisher = topic
            .publisher_builder()
            .max_loaned_samples(services::PUBLISHER_MAX_LOANED_SAMPLES)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| {
                let err = IpcError::new(IpcErrorKind::Port, "creating the publisher").on_service(&service).for_robot(robot);
                if matches!(e, PublisherCreateError::ExceedsMaxSupportedPublishers) {
                    // the exclusive-publisher rule: a second one (misconfiguration or intruder)
                    err.detail(
                        "another process already publishes on it (ExceedsMaxSupportedPublishers): each swarm service accepts one publisher",
                    )
                } else {
                    err.caused_by(e)
                }
            })?;
        let notifier = event.notifier_builder().create().map_err(|e| {
            IpcError::new(IpcErrorKind::Port, "creating the notifier")
                .on_service(&service)
                .for_robot(robot)
                .caused_by(e)
        })?;
        Ok(Self {
            publisher,
            notifier,
            topic,
            service,
            robot,
            seq: Cell::new(0),
            served: RefCell::new(Vec::new()),
            dirty: Cell::new(0),
        })
    }

    /// Publishes `value` with its header stamped: `seq` (this publisher's counter, from 0),
    /// `publish_time_ns` (CLOCK_MONOTONIC now) and `source` (the robot index, or
    /// [`SOURCE_SWARM`]); `sample_time_ns` is the caller's. Loans a chunk, writes, sends, then
    /// notifies. Returns how many subscribers got the sample. Never blocks (safe overflow).
    pub fn publish(&self, value: T) -> Result<usize, IpcError> {
        self.publish_with(value, true)
    }

    /// [`Self::publish`], waking the listeners only if `notify` (a lock-step world publishes
    /// every physics step but wakes the other processes only at control ticks). The data is
    /// sent either way; a later notification makes it visible to waiters.
    pub fn publish_with(&self, value: T, notify: bool) -> Result<usize, IpcError> {
        self.publish_ref(&value, notify)
    }

    /// [`Self::publish_with`] of a borrowed value: writes only its used bytes into the loaned
    /// chunk ([`Message::used_len`]: a `Truth`'s header and `count` entries, not its whole
    /// table) and stamps the header there.
    pub fn publish_ref(&self, value: &T, notify: bool) -> Result<usize, IpcError> {
        let seq = self.seq.get();
        let source = self.robot.map_or(SOURCE_SWARM, |r| r as u32);
        let n = self.send(value, |h| {
            h.seq = seq;
            h.source = source;
            h.publish_time_ns = monotonic_ns();
        })?;
        self.seq.set(seq + 1);
        if notify {
            self.notify()?;
        }
        Ok(n)
    }

    /// Publishes `value` exactly as given (no stamping; for replays, foreign-publisher tests and
    /// tools), then notifies. Returns how many subscribers got it.
    pub fn publish_raw(&self, value: T) -> Result<usize, IpcError> {
        let n = self.send(&value, |_| {})?;
        self.notify()?;
        Ok(n)
    }

    /// Publishes a recorded `value` as its original publisher did (`swarm play`): its `seq`,
    /// `source` and `sample_time_ns` as recorded, `publish_time_ns` re-stamped with
    /// CLOCK_MONOTONIC now (the replay's clock); wakes the listeners only if `notify`. Returns
    /// the new publish stamp.
    pub fn publish_replayed(&self, value: &T, notify: bool) -> Result<u64, IpcError> {
        let now = monotonic_ns();
        self.send(value, |h| h.publish_time_ns = now)?;
        if notify {
            self.notify()?;
        }
        Ok(now)
    }

    /// The ids of the service's subscribers right now, into `ids` (cleared first).
    fn subscriber_ids(&self, ids: &mut Vec<UniqueSubscriberId>) {
        ids.clear();
        self.topic.dynamic_config().list_subscribers(|d| {
            ids.push(d.subscriber_id);
            CallbackProgression::Continue
        });
    }

    /// Subscribers of the service right now.
    pub fn subscribers(&self) -> usize {
        self.topic.dynamic_config().number_of_subscribers()
    }

    /// Repeats the newest sample to subscribers that joined since it went out (a late outside
    /// program): connects them, which delivers the service's history (the newest sample), and
    /// wakes the listeners. A publisher that waits (the lock-step world at a control tick) calls
    /// it between its waits. Returns whether the service has subscribers not known at the last
    /// send or call; for one that a send connected after all, the connecting does nothing and
    /// the wake-up is spurious (listeners find no new sample). No sample goes twice to a
    /// subscriber.
    pub fn serve_late_subscribers(&self) -> Result<bool, IpcError> {
        let mut now = Vec::new();
        self.subscriber_ids(&mut now);
        let joined = now.iter().any(|id| !self.served.borrow().contains(id));
        if joined {
            self.update_connections()?;
            self.notify()?;
        }
        *self.served.borrow_mut() = now;
        Ok(joined)
    }

    /// Wakes the topic's listeners without sending data. Returns how many were notified.
    pub fn notify(&self) -> Result<usize, IpcError> {
        self.notifier.notify().map_err(|e| self.err(IpcErrorKind::Notify, "notifying the listeners", e))
    }

    /// Connects subscribers that joined since the last send and delivers their history sample
    /// (done implicitly by every send).
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher.update_connections().map_err(|e| self.err(IpcErrorKind::Send, "updating the connections", e))
    }

    /// Sequence number the next [`TopicPublisher::publish`] will stamp.
    pub fn next_seq(&self) -> u64 {
        self.seq.get()
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// The underlying publisher. What is written through it directly is not tracked: from
    /// then on every send zeroes each chunk's unused bytes.
    pub fn publisher(&self) -> &Publisher<ipc::Service, T, ()> {
        self.dirty.set(core::mem::size_of::<T>());
        &self.publisher
    }

    fn err(&self, kind: IpcErrorKind, what: &str, e: impl Debug) -> IpcError {
        IpcError::new(kind, what).on_service(&self.service).for_robot(self.robot).caused_by(e)
    }
}

/// Samples a guarded subscriber ([`TopicSubscriber::guarded`]) set aside since the last
/// [`TopicSubscriber::take_refused`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Refused {
    /// From a process never admitted on this topic (a stranger; `None` pid: its publisher was
    /// already gone when the sample was looked at).
    pub strangers: u64,
    /// The process id of the newest stranger.
    pub stranger_pid: Option<u32>,
    /// From a process admitted before and retired since (a dead agent's last samples).
    pub retired: u64,
}

/// Who may publish on a guarded topic: the process id of the publisher's node (iceoryx2 writes
/// a sample's origin, the publisher's id, into its header; the service lists each publisher's
/// node, whose id carries its process id). None admitted: nobody.
#[derive(Debug)]
struct Guard<T: Message> {
    factory: PubSubFactory<T>,
    admitted: Cell<Option<u32>>,
    retired: RefCell<Vec<u32>>,
    /// publisher id → process id (None: not listed any more when first seen).
    pids: RefCell<Vec<(u128, Option<u32>)>>,
    refused: Cell<Refused>,
}

impl<T: Message> Guard<T> {
    /// The process id of the publisher `origin` (looked up once per publisher).
    fn pid_of(&self, origin: u128) -> Option<u32> {
        if let Some(&(_, pid)) = self.pids.borrow().iter().find(|(id, _)| *id == origin) {
            return pid;
        }
        let mut pid = None;
        self.factory.dynamic_config().list_publishers(|d| {
            if d.publisher_id.value() == origin {
                pid = d.node_id.pid::<ipc::Service>().ok().map(|p| p.value() as u32);
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        self.pids.borrow_mut().push((origin, pid));
        pid
    }

    /// Is a sample from publisher `origin` taken? Counts it in [`Refused`] if not.
    fn admits(&self, origin: u128) -> bool {
        let pid = self.pid_of(origin);
        if pid.is_some() && pid == self.admitted.get() {
            return true;
        }
        let mut r = self.refused.get();
        if pid.is_some_and(|p| self.retired.borrow().contains(&p)) {
            r.retired += 1;
        } else {
            r.strangers += 1;
            r.stranger_pid = pid;
        }
        self.refused.set(r);
        false
    }
}

/// Subscriber + listener of one topic, keeping a copy of the newest sample it received.
/// A guarded one ([`Self::guarded`]) takes samples of one publishing process only.
#[derive(Debug)]
pub struct TopicSubscriber<T: Message> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    topic: PubSubFactory<T>,
    service: String,
    robot: Option<usize>,
    /// The newest sample taken (valid if `has_last`); boxed, a `Truth` is 74 KB.
    last: RefCell<Box<T>>,
    has_last: Cell<bool>,
    /// Bytes of `last` that may not be zero (past them it is zero).
    last_dirty: Cell<usize>,
    guard: Option<Guard<T>>,
}

impl<T: Message> TopicSubscriber<T> {
    /// Creates the subscriber on `topic` (buffer: the service maximum, history: the service's)
    /// and a listener on `event` (the same-named event service).
    pub fn create(topic: PubSubFactory<T>, event: &EventFactory, robot: Option<usize>) -> Result<Self, IpcError> {
        let service = topic.name().as_str().to_string();
        let subscriber = topic.subscriber_builder().create().map_err(|e| {
            IpcError::new(IpcErrorKind::Port, "creating the subscriber")
                .on_service(&service)
                .for_robot(robot)
                .caused_by(e)
        })?;
        let listener = event.listener_builder().create().map_err(|e| {
            IpcError::new(IpcErrorKind::Port, "creating the listener")
                .on_service(&service)
                .for_robot(robot)
                .caused_by(e)
        })?;
        Ok(Self {
            subscriber,
            listener,
            topic,
            service,
            robot,
            last: RefCell::new(Box::default()),
            has_last: Cell::new(false),
            last_dirty: Cell::new(core::mem::size_of::<T>()),
            guard: None,
        })
    }

    /// This subscriber guarded: it takes only samples whose publisher's node belongs to the
    /// process [`Self::admit`] names (none at first); the others are set aside, never returned
    /// nor kept as [`Self::last`], and counted ([`Self::take_refused`]). `topic` is the topic's
    /// service (it lists the publishers).
    pub fn guarded(mut self, topic: PubSubFactory<T>) -> Self {
        self.guard = Some(Guard {
            factory: topic,
            admitted: Cell::new(None),
            retired: RefCell::new(Vec::new()),
            pids: RefCell::new(Vec::new()),
            refused: Cell::new(Refused::default()),
        });
        self
    }

    /// A guarded subscriber takes the samples of process `pid` from now on (`None`: of nobody).
    /// The process admitted so far is retired: its later samples are refused (counted apart from
    /// strangers'), and its newest sample is forgotten ([`Self::last`] is `None`). No effect
    /// on an unguarded subscriber.
    pub fn admit(&self, pid: Option<u32>) {
        let Some(g) = &self.guard else { return };
        if let Some(old) = g.admitted.get().filter(|old| Some(*old) != pid) {
            g.retired.borrow_mut().push(old);
            self.has_last.set(false);
        }
        g.retired.borrow_mut().retain(|p| Some(*p) != pid);
        g.admitted.set(pid);
    }

    /// The process a guarded subscriber takes samples from.
    pub fn admitted(&self) -> Option<u32> {
        self.guard.as_ref().and_then(|g| g.admitted.get())
    }

    /// What a guarded subscriber set aside since the last call (zero when unguarded).
    pub fn take_refused(&self) -> Refused {
        self.guard.as_ref().map(|g| g.refused.take()).unwrap_or_default()
    }

    /// Is `s` taken (no guard, or its publisher is the admitted process)?
    fn admits(&self, s: &iceoryx2::sample::Sample<ipc::Service, T, ()>) -> bool {
        self.guard.as_ref().is_none_or(|g| g.admits(s.origin().value()))
    }

    /// Receives every available sample and returns a copy of the newest one, or `None` if no
    /// new sample arrived since the last call. Only the newest is copied (it holds at most two
    /// samples at once, within `subscriber_max_borrowed_samples`). Does not touch the listener.
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut newest = None;
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) if self.admits(&s) => newest = Some(s),
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => return Err(self.err(IpcErrorKind::Receive, "receiving a sample", e)),
            }
        }
        match newest {
            Some(s) => {
                self.keep(s.payload());
                Ok(self.last())
            }
            None => Ok(None),
        }
    }

    /// Calls `f` with every available sample, oldest first; returns how many there were. The
    /// subscriber queue holds at most `subscriber_max_buffer_size` samples: older ones were
    /// overwritten (safe overflow).
    pub fn drain<F: FnMut(&T)>(&self, mut f: F) -> Result<usize, IpcError> {
        let mut n = 0;
        // Only the newest is copied into `last` (a truth sample is up to 74 KB, its used bytes
        // are copied): hold the previous sample until the next arrives, at most two borrowed at
        // once.
        let mut newest = None;
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) if self.admits(&s) => {
                    f(s.payload());
                    newest = Some(s);
                    n += 1;
                }
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => return Err(self.err(IpcErrorKind::Receive, "receiving a sample", e)),
            }
        }
        if let Some(s) = newest {
            self.keep(s.payload());
        }
        Ok(n)
    }

    /// Receives what is available, then tells whether the newest sample so far has
    /// `header.sample_time_ns >= t_ns`.
    pub fn has_sample_time(&self, t_ns: u64) -> Result<bool, IpcError> {
        self.latest()?;
        Ok(self.last_ref().is_some_and(|v| v.header().sample_time_ns >= t_ns))
    }

    /// Waits up to `timeout` for a wake-up notification on this topic (returns at once if one is
    /// pending) and consumes all pending ones. Returns whether any arrived. Does not receive data.
    /// A zero timeout only polls. An interrupting signal counts as "nothing arrived".
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        match super::listener::listener_timed_wait(&self.listener, timeout) {
            Ok(n) => Ok(n > 0),
            Err(ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(self.err(IpcErrorKind::Wait, "waiting for a notification", e)),
        }
    }

    /// Does the topic have a publisher whose process lives? False when it has none (it left)
    /// or only one whose node is dead (its process was killed and nobody cleaned up yet:
    /// iceoryx2 still counts such a publisher). A node whose state cannot be read counts as
    /// alive. Reads the service's publisher list and its nodes' liveness (a file lock each):
    /// no waiting, for a waiter to call between its waits.
    /// A guarded subscriber counts only the admitted process's publisher: a stranger's living
    /// publisher in the freed slot does not make the stream alive.
    pub fn publisher_alive(&self) -> bool {
        let admitted = self.guard.as_ref().map(|g| g.admitted.get());
        let mut owners = Vec::new();
        self.topic.dynamic_config().list_publishers(|p| {
            let pid = || p.node_id.pid::<ipc::Service>().ok().map(|x| x.value() as u32);
            if admitted.is_none_or(|a| a.is_some() && a == pid()) {
                owners.push(p.node_id);
            }
            CallbackProgression::Continue
        });
        if owners.is_empty() {
            return false;
        }
        let mut alive = false;
        let listed = self.topic.nodes(|state| {
            let live = match &state {
                NodeState::Alive(v) => owners.contains(v.id()),
                NodeState::Inaccessible(id) | NodeState::Undefined(id) => owners.contains(id),
                NodeState::Dead(_) => false,
            };
            alive |= live;
            if live {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        alive || listed.is_err()
    }

    /// The listener, to wait with [`super::wait_until_all`], [`super::wait_any`] or a WaitSet.
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// The underlying subscriber.
    pub fn subscriber(&self) -> &Subscriber<ipc::Service, T, ()> {
        &self.subscriber
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    fn err(&self, kind: IpcErrorKind, what: &str, e: impl Debug) -> IpcError {
        IpcError::new(kind, what).on_service(&self.service).for_robot(self.robot).caused_by(e)
    }
}

fn event_of(node: &Node<ipc::Service>, name: &ServiceName) -> Result<EventFactory, IpcError> {
    services::open_event(node, name)
}

/// Publisher bundle of `swarm/world/truth` (the world).
pub fn truth_publisher(node: &Node<ipc::Service>) -> Result<TopicPublisher<Truth>, IpcError> {
    TopicPublisher::create(services::open_truth(node)?, &event_of(node, &services::truth_service()?)?, None)
}

/// Subscriber bundle of `swarm/world/truth`.
pub fn truth_subscriber(node: &Node<ipc::Service>) -> Result<TopicSubscriber<Truth>, IpcError> {
    TopicSubscriber::create(services::open_truth(node)?, &event_of(node, &services::truth_service()?)?, None)
}

/// Publisher bundle of `swarm/robot/{i}/odometry` (the world, or a real odometry).
pub fn odometry_publisher(node: &Node<ipc::Service>, robot: usize) -> Result<TopicPublisher<Odometry>, IpcError> {
    let ev = event_of(node, &services::odometry_service(robot)?)?;
    TopicPublisher::create(services::open_odometry(node, robot)?, &ev, Some(robot))
}

/// Subscriber bundle of `swarm/robot/{i}/odometry`.
pub fn odometry_subscriber(node: &Node<ipc::Service>, robot: usize) -> Result<TopicSubscriber<Odometry>, IpcError> {
    let ev = event_of(node, &services::odometry_service(robot)?)?;
    TopicSubscriber::create(services::open_odometry(node, robot)?, &ev, Some(robot))
}

/// Publisher bundle of `swarm/robot/{i}/neighbors` (the relative sensor, or a real sensor).
pub fn neighbors_publisher(node: &Node<ipc::Service>, robot: usize) -> Result<TopicPublisher<Neighbors>, IpcError> {
    let ev = event_of(node, &services::neighbors_service(robot)?)?;
    TopicPublisher::create(services::open_neighbors(node, robot)?, &ev, Some(robot))
}

/// Subscriber bundle of `swarm/robot/{i}/neighbors`.
pub fn neighbors_subscriber(node: &Node<ipc::Service>, robot: usize) -> Result<TopicSubscriber<Neighbors>, IpcError> {
    let ev = event_of(node, &services::neighbors_service(robot)?)?;
    TopicSubscriber::create(services::open_neighbors(node, robot)?, &ev, Some(robot))
}

/// Publisher bundle of `swarm/robot/{i}/command` (robot_agent i).
pub fn command_publisher(node: &Node<ipc::Service>, robot: usize) -> Result<TopicPublisher<Command>, IpcError> {
    let ev = event_of(node, &services::command_service(robot)?)?;
    TopicPublisher::create(services::open_command(node, robot)?, &ev, Some(robot))
}

/// Subscriber bundle of `swarm/robot/{i}/command` (the world).
pub fn command_subscriber(node: &Node<ipc::Service>, robot: usize) -> Result<TopicSubscriber<Command>, IpcError> {
    let ev = event_of(node, &services::command_service(robot)?)?;
    TopicSubscriber::create(services::open_command(node, robot)?, &ev, Some(robot))
}

/// [`command_subscriber`], guarded ([`TopicSubscriber::guarded`]): the world's, which takes
/// robot i's commands only from the process the launcher registered for it.
pub fn guarded_command_subscriber(
    node: &Node<ipc::Service>,
    robot: usize,
) -> Result<TopicSubscriber<Command>, IpcError> {
    Ok(command_subscriber(node, robot)?.guarded(services::open_command(node, robot)?))
}

/// The process ids of the nodes that publish on robot `robot`'s command topic now.
pub fn command_publisher_pids(node: &Node<ipc::Service>, robot: usize) -> Result<Vec<u32>, IpcError> {
    publisher_pids(node, RobotTopic::Command, robot)
}

/// The process ids of the nodes that publish on robot `robot`'s `stream` now.
pub fn publisher_pids(node: &Node<ipc::Service>, stream: RobotTopic, robot: usize) -> Result<Vec<u32>, IpcError> {
    let mut pids = Vec::new();
    let mut add = |d: &iceoryx2::service::dynamic_config::publish_subscribe::PublisherDetails| {
        pids.extend(d.node_id.pid::<ipc::Service>().ok().map(|p| p.value() as u32));
        CallbackProgression::Continue
    };
    match stream {
        RobotTopic::Odometry => services::open_odometry(node, robot)?.dynamic_config().list_publishers(&mut add),
        RobotTopic::Neighbors => services::open_neighbors(node, robot)?.dynamic_config().list_publishers(&mut add),
        RobotTopic::Command => services::open_command(node, robot)?.dynamic_config().list_publishers(&mut add),
    }
    Ok(pids)
}

/// Publisher bundle of `swarm/recorder/progress` (the recorder).
pub fn recorder_progress_publisher(node: &Node<ipc::Service>) -> Result<TopicPublisher<RecorderProgress>, IpcError> {
    let ev = event_of(node, &services::recorder_progress_service()?)?;
    TopicPublisher::create(services::open_recorder_progress(node)?, &ev, None)
}

/// Subscriber bundle of `swarm/recorder/progress` (a lockstep world).
pub fn recorder_progress_subscriber(node: &Node<ipc::Service>) -> Result<TopicSubscriber<RecorderProgress>, IpcError> {
    let ev = event_of(node, &services::recorder_progress_service()?)?;
    TopicSubscriber::create(services::open_recorder_progress(node)?, &ev, None)
}

/// Publisher bundle of `swarm/run/info` (the launcher).
pub fn run_info_publisher(node: &Node<ipc::Service>) -> Result<TopicPublisher<RunInfo>, IpcError> {
    let ev = event_of(node, &services::run_info_service()?)?;
    TopicPublisher::create(services::open_run_info(node)?, &ev, None)
}

/// Subscriber bundle of `swarm/run/info`.
pub fn run_info_subscriber(node: &Node<ipc::Service>) -> Result<TopicSubscriber<RunInfo>, IpcError> {
    let ev = event_of(node, &services::run_info_service()?)?;
    TopicSubscriber::create(services::open_run_info(node)?, &ev, None)
}
