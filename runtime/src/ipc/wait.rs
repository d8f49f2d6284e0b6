//! Waiting on several listeners with a timeout, without spinning.
//!
//! [`wait_until_all`] / [`wait_all_fired`] / [`wait_for_sample_time`] wait for *every* listener
//! (the lock-step world: all N commands of step k; an agent: odometry and neighbours of sample
//! time T). They block on one listener at a time with `Listener::timed_wait` against one common
//! deadline (the last one not ready yet, re-checking all after each wake-up): the total wait is
//! that of the last arrival, since waiting for all needs no multiplexing. [`wait_any`] returns as soon as *one* fires (a WaitSet over all of them).
//! Every blocking wait is cut into slices of at most [`STOP_POLL`] to check the stop flag.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetGuard;

use super::error::{IpcError, IpcErrorKind};
use super::listener::listener_timed_wait;
use super::pacing::{monotonic_ns, STOP_POLL};
use super::ports::{Message, TopicSubscriber};

/// Result of waiting for several listeners.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WaitAll {
    /// Per listener: its condition held (or it fired) before the deadline.
    pub ready: Vec<bool>,
    /// The deadline passed before all were ready.
    pub timed_out: bool,
    /// The stop flag was set; waiting was abandoned.
    pub stopped: bool,
}

impl WaitAll {
    /// Every listener is ready.
    pub fn all_ready(&self) -> bool {
        self.ready.iter().all(|r| *r)
    }

    /// Indices of the listeners that are not ready.
    pub fn missing(&self) -> Vec<usize> {
        self.ready.iter().enumerate().filter(|(_, r)| !**r).map(|(i, _)| i).collect()
    }
}

fn wait_err(i: usize, e: impl std::fmt::Debug) -> IpcError {
    IpcError::new(IpcErrorKind::Wait, format!("waiting on listener #{i}")).caused_by(e)
}

/// One bounded wait on `l`: returns the number of notifications consumed (0 on timeout or an
/// interrupting signal).
fn timed_wait_slice(l: &Listener<ipc::Service>, i: usize, slice: Duration) -> Result<u64, IpcError> {
    match listener_timed_wait(l, slice) {
        Ok(n) => Ok(n),
        Err(ListenerWaitError::InterruptSignal) => Ok(0),
        Err(e) => Err(wait_err(i, e)),
    }
}

/// Waits until `ready(i)` holds for every listener `i`, or `timeout` passes, or the process's
/// stop flag is set.
///
/// `ready(i)` is checked first (no wait if the data is already there) and again after each
/// wake-up of listener `i`; it typically receives from the topic and checks the sample's time
/// (see [`wait_for_sample_time`]). Pending notifications are consumed. No lost wake-ups: a
/// publisher notifies after sending, so a sample arriving between the check and the wait leaves
/// a pending notification.
pub fn wait_until_all<F>(
    listeners: &[&Listener<ipc::Service>],
    timeout: Duration,
    ready: F,
) -> Result<WaitAll, IpcError>
where
    F: FnMut(usize) -> Result<bool, IpcError>,
{
    wait_until_all_with_stop(listeners, timeout, super::node::stop_flag(), ready)
}

/// [`wait_until_all`] with an explicit stop flag.
pub fn wait_until_all_with_stop<F>(
    listeners: &[&Listener<ipc::Service>],
    timeout: Duration,
    stop: &AtomicBool,
    mut ready: F,
) -> Result<WaitAll, IpcError>
where
    F: FnMut(usize) -> Result<bool, IpcError>,
{
    let deadline = monotonic_ns().saturating_add(u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX));
    let mut out = WaitAll { ready: vec![false; listeners.len()], timed_out: false, stopped: false };
    loop {
        // Check every listener not ready yet; block only on the last of those. Arrivals tend to
        // come in index order (the sensor wakes agents 0, 1, …), so this wakes the waiter about
        // once instead of once per listener; the ones that arrive meanwhile are found here.
        let mut blocking_on = None;
        for i in 0..listeners.len() {
            if !out.ready[i] {
                if ready(i)? {
                    out.ready[i] = true;
                } else {
                    blocking_on = Some(i);
                }
            }
        }
        let Some(i) = blocking_on else { return Ok(out) };
        if stop.load(Ordering::SeqCst) {
            out.stopped = true;
            return Ok(out);
        }
        let now = monotonic_ns();
        if now >= deadline {
            out.timed_out = true;
            return Ok(out);
        }
        let slice = Duration::from_nanos(deadline - now).min(STOP_POLL);
        timed_wait_slice(listeners[i], i, slice)?;
    }
}

/// Waits until every listener has received at least one notification during this call (a
/// notification already pending counts), or `timeout` passes, or a stop is requested.
/// Consumes the notifications.
pub fn wait_all_fired(listeners: &[&Listener<ipc::Service>], timeout: Duration) -> Result<WaitAll, IpcError> {
    let mut fired = vec![false; listeners.len()];
    // Pending notifications first.
    for (i, l) in listeners.iter().enumerate() {
        fired[i] = l.try_wait(|_| {}).map_err(|e| wait_err(i, e))? > 0;
    }
    let deadline = monotonic_ns().saturating_add(u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX));
    let stop = super::node::stop_flag();
    let mut out = WaitAll { ready: fired, timed_out: false, stopped: false };
    for (i, l) in listeners.iter().enumerate() {
        while !out.ready[i] {
            if stop.load(Ordering::SeqCst) {
                out.stopped = true;
                return Ok(out);
            }
            let now = monotonic_ns();
            if now >= deadline {
                out.timed_out = true;
                break;
            }
            let slice = Duration::from_nanos(deadline - now).min(STOP_POLL);
            if timed_wait_slice(l, i, slice)? > 0 {
                out.ready[i] = true;
            }
        }
    }
    Ok(out)
}

/// Waits until every subscriber has received a sample with `header.sample_time_ns >= t_ns`, or
/// `timeout` passes, or a stop is requested. The samples stay available through
/// [`TopicSubscriber::last`] (the newest received, which may be newer than `t_ns`).
pub fn wait_for_sample_time<T: Message>(
    subscribers: &[&TopicSubscriber<T>],
    t_ns: u64,
    timeout: Duration,
) -> Result<WaitAll, IpcError> {
    let listeners: Vec<_> = subscribers.iter().map(|s| s.listener()).collect();
    wait_until_all(&listeners, timeout, |i| subscribers[i].has_sample_time(t_ns))
}

/// Waits until at least one listener fires, or `timeout` passes (WaitSet over all of them,
/// `SignalHandlingMode::Disabled`). Returns the indices of the listeners that fired, their
/// notifications consumed; empty on timeout, on an interrupting signal or for no listeners.
/// WaitSet timeouts have millisecond granularity (epoll). Builds a WaitSet for this one wait: a loop that waits again and again keeps one ([`AnyWaitSet`]).
pub fn wait_any(listeners: &[&Listener<ipc::Service>], timeout: Duration) -> Result<Vec<usize>, IpcError> {
    if listeners.is_empty() {
        return Ok(Vec::new());
    }
    AnyWaitSet::new()?.attach(listeners)?.wait(timeout)
}

/// A WaitSet kept for a loop's life. Building one costs more than an iceoryx2 hop (an epoll
/// instance, and iceoryx2 reads the epoll limit from `/proc/sys` at each attachment), so a loop
/// that waits on the same listeners at every tick builds it once:
/// `let ws = AnyWaitSet::new()?; let any = ws.attach(&listeners)?; loop { any.wait(t)?; … }`.
pub struct AnyWaitSet {
    ws: WaitSet<ipc::Service>,
}

/// Listeners attached to an [`AnyWaitSet`] (detached when dropped).
pub struct AttachedListeners<'w, 'l> {
    ws: &'w WaitSet<ipc::Service>,
    listeners: Vec<&'l Listener<ipc::Service>>,
    guards: Vec<WaitSetGuard<'w, 'l, ipc::Service>>,
}

impl AnyWaitSet {
    /// A WaitSet that leaves signals to the process's own handler.
    pub fn new() -> Result<Self, IpcError> {
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::new(IpcErrorKind::Wait, "creating a WaitSet").caused_by(e))?;
        Ok(Self { ws })
    }

    /// Attaches `listeners` (each at most once).
    pub fn attach<'w, 'l>(
        &'w self,
        listeners: &[&'l Listener<ipc::Service>],
    ) -> Result<AttachedListeners<'w, 'l>, IpcError> {
        let mut guards = Vec::with_capacity(listeners.len());
        for (i, l) in listeners.iter().enumerate() {
            let g = self.ws.attach_notification(*l).map_err(|e| {
                IpcError::new(IpcErrorKind::Wait, format!("attaching listener #{i} to a WaitSet")).caused_by(e)
            })?;
            guards.push(g);
        }
        Ok(AttachedListeners { ws: &self.ws, listeners: listeners.to_vec(), guards })
    }
}

impl AttachedListeners<'_, '_> {
    /// Waits until at least one listener fires (or `timeout` passes), consuming the pending
    /// notifications of those that fired; returns their indices, ascending (empty on timeout).
    pub fn wait(&self, timeout: Duration) -> Result<Vec<usize>, IpcError> {
        let mut fired = Vec::new();
        let run = self.ws.wait_and_process_once_with_timeout(
            |id| {
                for (i, g) in self.guards.iter().enumerate() {
                    if id.has_event_from(g) && !fired.contains(&i) {
                        fired.push(i);
                    }
                }
                CallbackProgression::Continue
            },
            timeout,
        );
        run.map_err(|e| IpcError::new(IpcErrorKind::Wait, "waiting on a WaitSet").caused_by(e))?;
        fired.sort_unstable();
        for &i in &fired {
            self.listeners[i].try_wait(|_| {}).map_err(|e| wait_err(i, e))?;
        }
        Ok(fired)
    }
}
