//! Clocks and absolute-deadline pacing.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::error::{IpcError, IpcErrorKind};

/// Longest single sleep: waits and pacing sleeps are cut into slices of at most this, so a stop
/// request whose signal was delivered to another thread is noticed within this time (a process
/// told to stop by the launcher ends within it: the end of a run waits for the slowest).
pub const STOP_POLL: Duration = Duration::from_millis(20);

/// CLOCK_MONOTONIC now, in nanoseconds. The same clock on every process of the host, so
/// timestamps of different processes compare (docs/MODEL.md §6 publish times).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64).saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec as u64)
}

/// The Unix time (ns) of the CLOCK_MONOTONIC instant `mono_ns` (the wall clock now, shifted by
/// how long ago or ahead `mono_ns` is).
pub fn unix_ns_at(mono_ns: u64) -> u64 {
    let unix_now =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    (unix_now + mono_ns).saturating_sub(monotonic_ns())
}

fn to_timespec(ns: u64) -> libc::timespec {
    libc::timespec { tv_sec: (ns / 1_000_000_000) as libc::time_t, tv_nsec: (ns % 1_000_000_000) as libc::c_long }
}

/// Outcome of [`sleep_until`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sleep {
    /// The deadline was reached.
    Reached,
    /// The stop flag was set before the deadline.
    Stopped,
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` with
/// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` (no drift, no spinning), in slices of at
/// most [`STOP_POLL`]; retries on EINTR; returns early with [`Sleep::Stopped`] when `stop` is set.
pub fn sleep_until(deadline_ns: u64, stop: &AtomicBool) -> Sleep {
    loop {
        if stop.load(Ordering::SeqCst) {
            return Sleep::Stopped;
        }
        let now = monotonic_ns();
        if now >= deadline_ns {
            return Sleep::Reached;
        }
        let slice_end = deadline_ns.min(now.saturating_add(STOP_POLL.as_nanos() as u64));
        let ts = to_timespec(slice_end);
        // SAFETY: valid timespec; remaining-time pointer unused with TIMER_ABSTIME.
        let rc =
            unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if rc != 0 && rc != libc::EINTR {
            // EINVAL cannot happen with a normalised timespec; fall back to a relative sleep
            // rather than spinning.
            std::thread::sleep(Duration::from_nanos(slice_end.saturating_sub(monotonic_ns())));
        }
    }
}

/// Sets the calling thread's timer slack to 1 ns (`PR_SET_TIMERSLACK`). Linux lets a normal
/// thread's timers fire up to 50 µs late by default, to batch wake-ups; on a 1 ms loop that is
/// 5 % of the period of pure added jitter. A [`Pacer`] sets it for the thread that creates it
/// (the thread that paces). Failure is harmless (the default slack stays).
pub fn set_min_timer_slack() {
    // SAFETY: prctl with PR_SET_TIMERSLACK only changes this thread's timer slack.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
}

/// What a periodic loop does when it wakes more than one period late.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LatePolicy {
    /// Run every grid slot, late ones back-to-back without sleeping, each counted as late
    /// ([`Pacer::late`]). The tick index stays equal to the grid slot, so a physics loop keeps
    /// simulated time = index · period and catches up with wall time. The world's default.
    #[default]
    CatchUp,
    /// Drop the missed grid slots: the next tick is the newest slot already due (run at once),
    /// and the dropped ones are counted ([`Pacer::skipped`], [`Tick::skipped_before`]). For
    /// loops where only the newest state matters (controllers).
    Skip,
}

/// One wake-up of a [`Pacer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Grid slot k: `scheduled_ns = start_ns + k · period`.
    pub index: u64,
    /// When the tick was due (absolute CLOCK_MONOTONIC ns).
    pub scheduled_ns: u64,
    /// When the loop actually woke.
    pub woke_ns: u64,
    /// `woke_ns − scheduled_ns` (≥ 0: an absolute sleep never ends early).
    pub jitter_ns: u64,
    /// Woke more than one period after `scheduled_ns`: a deadline miss.
    pub late: bool,
    /// Grid slots dropped just before this tick ([`LatePolicy::Skip`]); 0 otherwise.
    pub skipped_before: u64,
}

/// Absolute-deadline periodic loop: tick k is due at `start_ns + k · period` (CLOCK_MONOTONIC),
/// so there is no drift and several processes given the same `start_ns` tick on the same grid.
///
/// Sleeps with `clock_nanosleep(TIMER_ABSTIME)` (never busy-spins), retries on EINTR and checks
/// a stop flag (the process's [`super::stop_flag`] unless [`Pacer::with_stop_flag`]); a miss is
/// a wake-up more than one period after the scheduled time. Late ticks are handled by the
/// [`LatePolicy`] (default [`LatePolicy::CatchUp`]: run back-to-back, count each as late).
/// A start far in the past under `CatchUp` means a burst of late ticks: start now or in the future.
#[derive(Debug)]
pub struct Pacer {
    start_ns: u64,
    period_ns: u64,
    next_index: u64,
    policy: LatePolicy,
    stop: &'static AtomicBool,
    ticks: u64,
    late: u64,
    skipped: u64,
    max_jitter_ns: u64,
}

impl Pacer {
    /// A pacer whose tick 0 is due at `start_ns` (absolute CLOCK_MONOTONIC ns) with `period`.
    /// Fails on a zero period.
    pub fn new(start_ns: u64, period: Duration) -> Result<Self, IpcError> {
        let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX);
        if period_ns == 0 {
            return Err(IpcError::new(IpcErrorKind::InvalidArgument, "creating a pacer").detail("the period is zero"));
        }
        set_min_timer_slack();
        Ok(Self {
            start_ns,
            period_ns,
            next_index: 0,
            policy: LatePolicy::default(),
            stop: super::node::stop_flag(),
            ticks: 0,
            late: 0,
            skipped: 0,
            max_jitter_ns: 0,
        })
    }

    /// A pacer whose tick 0 is due now.
    pub fn starting_now(period: Duration) -> Result<Self, IpcError> {
        Self::new(monotonic_ns(), period)
    }

    /// Sets the late policy.
    pub fn with_policy(mut self, policy: LatePolicy) -> Self {
        self.policy = policy;
        self
    }

    /// Uses `stop` instead of the process-global stop flag (tests, or a loop with its own flag).
    pub fn with_stop_flag(mut self, stop: &'static AtomicBool) -> Self {
        self.stop = stop;
        self
    }

    /// Absolute time of grid slot `index`.
    pub fn scheduled_ns(&self, index: u64) -> u64 {
        self.start_ns.saturating_add(index.saturating_mul(self.period_ns))
    }

    /// Sleeps until the next tick is due and returns it; `None` once a stop is requested
    /// (checked before and during the sleep).
    pub fn wait_next(&mut self) -> Option<Tick> {
        if self.stop.load(Ordering::SeqCst) {
            return None;
        }
        let mut skipped_before = 0;
        if self.policy == LatePolicy::Skip {
            let now = monotonic_ns();
            let due = self.scheduled_ns(self.next_index);
            if now > due.saturating_add(self.period_ns) {
                let newest_due = (now - self.start_ns) / self.period_ns;
                skipped_before = newest_due - self.next_index;
                self.next_index = newest_due;
                self.skipped += skipped_before;
            }
        }
        let index = self.next_index;
        let scheduled_ns = self.scheduled_ns(index);
        if sleep_until(scheduled_ns, self.stop) == Sleep::Stopped {
            return None;
        }
        let woke_ns = monotonic_ns();
        let jitter_ns = woke_ns.saturating_sub(scheduled_ns);
        let late = jitter_ns > self.period_ns;
        self.next_index += 1;
        self.ticks += 1;
        self.late += late as u64;
        self.max_jitter_ns = self.max_jitter_ns.max(jitter_ns);
        Some(Tick { index, scheduled_ns, woke_ns, jitter_ns, late, skipped_before })
    }

    /// The period in nanoseconds.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// When tick 0 is due.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Ticks returned so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Ticks that woke more than one period late.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Grid slots dropped ([`LatePolicy::Skip`]).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Deadline misses: late ticks plus dropped slots.
    pub fn misses(&self) -> u64 {
        self.late + self.skipped
    }

    /// Largest jitter seen.
    pub fn max_jitter_ns(&self) -> u64 {
        self.max_jitter_ns
    }
}
