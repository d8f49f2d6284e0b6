//! The one primitive wait on an iceoryx2 listener, below both the ports ([`super::ports`]) and
//! the waits over several of them ([`super::wait`]).

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;

/// `Listener::timed_wait` made safe for tiny timeouts: iceoryx2 0.10 turns the timeout into
/// `SO_RCVTIMEO` with microsecond resolution, and a timeout below 1 µs (including
/// `Duration::ZERO`) becomes `{0, 0}`, which means *block forever*. Below 1 µs this does a
/// non-blocking `try_wait` instead. Consumes pending notifications; returns how many.
pub fn listener_timed_wait(l: &Listener<ipc::Service>, timeout: Duration) -> Result<u64, ListenerWaitError> {
    if timeout < Duration::from_micros(1) {
        l.try_wait(|_| {})
    } else {
        l.timed_wait(|_| {}, timeout)
    }
}
