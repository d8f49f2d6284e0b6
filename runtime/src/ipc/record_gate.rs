//! Lockstep coupling of the world to a recorder, so that the recorder receives every sample.
//!
//! Topics are latest-value queues with safe overflow: a publisher never blocks, and a subscriber
//! that falls more than its queue
//! ([`STEP_TOPIC_BUFFER`](super::services::STEP_TOPIC_BUFFER)) behind loses the oldest samples. A
//! lockstep world runs far faster than real time and publishes truth and odometry every physics
//! step while waking the other processes only at control ticks, so a recorder could fall behind
//! by any amount. The [`RecorderGate`] bounds that: after publishing a step's truth the world
//!
//! * at a control tick, or once [`RECORDER_WINDOW_STEPS`] steps are unreported, notifies
//!   `swarm/recorder/wake` and waits until the recorder's report on `swarm/recorder/progress`
//!   reaches this step's sample time.
//!
//! The recorder receives the truth queue first and reports the newest truth sample time it saw
//! only after a pass over every other queue, so a report for t covers every sample that was
//! published before truth(t) — in lockstep that includes the neighbours and commands of every
//! earlier tick. At a control tick the wait overlaps with the agents' work (the truth
//! notification has already woken the sensor), so recording costs little lockstep speed.
//!
//! Realtime never waits on the recorder: it drains on its own clock, well within the queue.
//! Whether a recorder takes part is decided once, at the start ([`RecorderGate::detect`]): the
//! launcher starts everyone only after every child (the recorder included) created its ports.
//!
//! A recorder that dies does not stop the run: once a wait has lasted [`STOP_POLL`] and no
//! publisher of the progress service belongs to a living node (the recorder exited, or was
//! killed: its node is dead or was removed) the gate stops waiting for it for the rest of the
//! run ([`RecorderGate::recorder_gone`]). (A killed process's publisher stays listed in the
//! service, so the check looks at its node.)

use std::time::Duration;

use iceoryx2::node::NodeState;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use super::error::{IpcError, IpcErrorKind};
use super::pacing::{monotonic_ns, STOP_POLL};
use super::ports::{self, TopicSubscriber};
use super::services::{self, PubSubFactory, RECORDER_WINDOW_STEPS};
use super::wait::wait_until_all;
use crate::wire::msg::RecorderProgress;

/// How long a lockstep world waits for one recorder report before failing the run.
pub const RECORDER_TIMEOUT: Duration = Duration::from_secs(10);

/// Outcome of [`RecorderGate::sync`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GateSync {
    /// Nothing to wait for, or the recorder reported.
    Done,
    /// The stop flag was set while waiting.
    Stopped,
}

/// The world's side of the recorder coupling (see the module documentation).
#[derive(Debug)]
pub struct RecorderGate {
    factory: PubSubFactory<RecorderProgress>,
    progress: TopicSubscriber<RecorderProgress>,
    wake: Notifier<ipc::Service>,
    active: bool,
    acked_ns: Option<u64>,
    dt_ns: u64,
    waits: u64,
    /// Sample time of the sync during which the recorder was found gone.
    gone_at_ns: Option<u64>,
    /// The domain's configuration (to look at the progress publishers' nodes).
    cfg: iceoryx2::config::Config,
}

impl RecorderGate {
    /// Opens the progress subscriber and the wake notifier (before announcing readiness).
    /// `dt_ns` is the physics step.
    pub fn create(node: &Node<ipc::Service>, dt_ns: u64) -> Result<Self, IpcError> {
        let factory = services::open_recorder_progress(node)?;
        let progress = ports::recorder_progress_subscriber(node)?;
        let wake_service = services::recorder_wake_service()?;
        let wake = services::open_event(node, &wake_service)?.notifier_builder().create().map_err(|e| {
            IpcError::new(IpcErrorKind::Port, "creating the notifier").on_service(wake_service.as_str()).caused_by(e)
        })?;
        Ok(Self {
            factory,
            progress,
            wake,
            active: false,
            acked_ns: None,
            dt_ns: dt_ns.max(1),
            waits: 0,
            gone_at_ns: None,
            cfg: node.config().clone(),
        })
    }

    /// Decides whether a recorder takes part: one has its progress publisher open now. Call once
    /// after the common start. Returns the decision.
    pub fn detect(&mut self) -> bool {
        self.active = self.factory.dynamic_config().number_of_publishers() > 0;
        self.active
    }

    /// Whether a recorder takes part.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// The sample time at which the recorder was found gone (the gate waits no more), if it was.
    pub fn recorder_gone(&self) -> Option<u64> {
        self.gone_at_ns
    }

    /// No living node holds a progress publisher any more.
    fn publisher_gone(&self) -> bool {
        let mut owners = Vec::new();
        self.factory.dynamic_config().list_publishers(|p| {
            owners.push(p.node_id);
            CallbackProgression::Continue
        });
        owners.into_iter().all(|id| match Node::<ipc::Service>::state_of(&self.cfg, id) {
            Ok(Some(NodeState::Alive(_) | NodeState::Inaccessible(_))) | Err(_) => false,
            Ok(Some(NodeState::Dead(_) | NodeState::Undefined(_))) | Ok(None) => true,
        })
    }

    /// How many times the world waited for the recorder.
    pub fn waits(&self) -> u64 {
        self.waits
    }

    /// Call after publishing the truth of sample time `t_ns` (`tick`: a control tick). Waits for
    /// the recorder when needed (see the module documentation); a recorder that does not report
    /// within [`RECORDER_TIMEOUT`] is an error.
    pub fn sync(&mut self, t_ns: u64, tick: bool) -> Result<GateSync, IpcError> {
        if !self.active {
            return Ok(GateSync::Done);
        }
        let pending = match self.acked_ns {
            None => t_ns / self.dt_ns + 1,
            Some(a) => t_ns.saturating_sub(a) / self.dt_ns,
        };
        if !tick && pending < RECORDER_WINDOW_STEPS {
            return Ok(GateSync::Done);
        }
        self.wake.notify().map_err(|e| {
            IpcError::new(IpcErrorKind::Notify, "waking the recorder")
                .on_service(services::RECORDER_WAKE_SERVICE)
                .caused_by(e)
        })?;
        self.waits += 1;
        let (progress, mut gone, began) = (&self.progress, false, monotonic_ns());
        let w = wait_until_all(&[progress.listener()], RECORDER_TIMEOUT, |_| {
            // checked after every slice of a wait that lasts: a dead recorder ends it
            let reached = progress.has_sample_time(t_ns)?;
            let long = monotonic_ns().saturating_sub(began) >= STOP_POLL.as_nanos() as u64;
            gone = !reached && long && self.publisher_gone();
            Ok(reached || gone)
        })?;
        if w.stopped {
            return Ok(GateSync::Stopped);
        }
        if gone {
            self.active = false;
            self.gone_at_ns = Some(t_ns);
            return Ok(GateSync::Done);
        }
        if w.timed_out {
            return Err(IpcError::new(IpcErrorKind::Wait, "waiting for the recorder")
                .on_service(services::RECORDER_PROGRESS_SERVICE)
                .detail(format!(
                    "the recorder did not report t = {:.3} s within {:?} (it reported up to {})",
                    t_ns as f64 * 1e-9,
                    RECORDER_TIMEOUT,
                    self.acked_ns.map_or("nothing".to_string(), |a| format!("{:.3} s", a as f64 * 1e-9))
                )));
        }
        self.acked_ns = self.progress.last().map(|p| p.header.sample_time_ns);
        Ok(GateSync::Done)
    }
}
