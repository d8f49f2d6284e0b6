//! libswarm: the C ABI of the swarm runtime, for C and C++ programs that take part in a run (a
//! real sensor driver publishing a robot's neighbours or odometry, an outside controller
//! publishing its commands, a listener).
//!
//! Everything goes through the runtime's own iceoryx2 code (`swarm_runtime::ipc`), so a C caller
//! gets the contract's rules without re-implementing them (docs/CONTRACT.md, "What the libraries
//! enforce"): the domain's prefix and root path ([`swarm_domain_open`]); the service names and
//! each service's QoS; one publisher per service (a second one is refused,
//! `SWARM_STATUS_TAKEN`); the header stamps `seq`, `source` and `publish_time_ns`
//! (the caller gives `sample_time_ns`); the wake-up `notify` after each sample; checked samples
//! (no NaN or infinity, `count ≤ 32`, known flags, the unused table and padding zeroed); waiting
//! for `swarm/run/info` and for the truth of the next control tick, and the end rule.
//!
//! Every function returns a [`SwarmStatus`] (0 = ok) and never unwinds into the caller: each
//! body runs under `catch_unwind`, a panic is `SWARM_STATUS_PANIC`.
//! [`swarm_last_error`] says what failed, in one line. Null pointers, wrong sizes, NaN and
//! out-of-range arguments are errors, never a crash of the caller. Handles are used on the thread
//! that created them (iceoryx2 ports are not thread-safe); another thread gets
//! `SWARM_STATUS_WRONG_THREAD`.
//!
//! The header `contract/swarm.h` is generated from this crate by cbindgen and includes
//! `contract/swarm_msgs.h` (the payload structs, generated from the runtime's layout table):
//! one table for both.

use std::cell::RefCell;
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

mod ports;
mod sample;

pub use ports::*;

/// What a libswarm call returns: `SWARM_STATUS_OK` (0) or why it failed (negative);
/// [`swarm_last_error`] has the details.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SwarmStatus {
    /// Done.
    Ok = 0,
    /// A pointer argument was NULL.
    NullPointer = -1,
    /// An argument is not valid: a size that is not the payload's, a NaN or infinite number, a
    /// count or robot index out of range, unknown flags, a name that is not UTF-8 or too long.
    InvalidArgument = -2,
    /// The wait ran out before what it waited for came (not an error of the run).
    Timeout = -3,
    /// The service already has its one publisher (another process publishes this stream).
    Taken = -4,
    /// The run is over: the truth service had a publisher and has none any more (the end rule).
    Ended = -5,
    /// The handle was used on another thread than the one that created it.
    WrongThread = -6,
    /// iceoryx2 failed (a service of another version or QoS, no shared memory left, ...).
    Ipc = -7,
    /// A bug in libswarm (a Rust panic, caught at the boundary).
    Panic = -8,
}

/// An error: its status and its one-line message.
#[derive(Debug)]
pub(crate) struct Error {
    pub(crate) status: SwarmStatus,
    pub(crate) message: String,
}

impl Error {
    pub(crate) fn new(status: SwarmStatus, message: impl Into<String>) -> Self {
        Self { status, message: message.into() }
    }
    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        Self::new(SwarmStatus::InvalidArgument, message)
    }
    pub(crate) fn null(what: &str) -> Self {
        Self::new(SwarmStatus::NullPointer, format!("{what} is NULL"))
    }
}

impl From<swarm_runtime::ipc::IpcError> for Error {
    fn from(e: swarm_runtime::ipc::IpcError) -> Self {
        use swarm_runtime::ipc::IpcErrorKind as K;
        let status = match e.kind() {
            K::InvalidDomain | K::InvalidArgument => SwarmStatus::InvalidArgument,
            K::Port if e.cause().contains("ExceedsMaxSupportedPublishers") => SwarmStatus::Taken,
            _ => SwarmStatus::Ipc,
        };
        Self::new(status, e.to_string())
    }
}

pub(crate) type Result<T> = std::result::Result<T, Error>;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    // a message with a NUL in it (it never has one) is cut there
    let c = CString::new(message.split('\0').next().unwrap_or("")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// Runs `f` as the body of an exported function: its error is recorded for
/// [`swarm_last_error`], a panic is caught (never unwinds into C).
pub(crate) fn ffi(f: impl FnOnce() -> Result<()>) -> SwarmStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_last_error("");
            SwarmStatus::Ok
        }
        Ok(Err(e)) => {
            set_last_error(&e.message);
            e.status
        }
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            set_last_error(&format!("libswarm bug (panic caught at the C boundary): {what}"));
            SwarmStatus::Panic
        }
    }
}

/// The message of the last failed call on this thread, one line ("" after a call that
/// succeeded). Never NULL; valid until the next libswarm call on this thread.
#[no_mangle]
pub extern "C" fn swarm_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// The name of a status (`"SWARM_STATUS_TIMEOUT"`, ...), a static string; `"SWARM_STATUS_UNKNOWN"`
/// for a value that is none.
#[no_mangle]
pub extern "C" fn swarm_status_name(status: i32) -> *const c_char {
    let s: &'static CStr = match status {
        0 => c"SWARM_STATUS_OK",
        -1 => c"SWARM_STATUS_NULL_POINTER",
        -2 => c"SWARM_STATUS_INVALID_ARGUMENT",
        -3 => c"SWARM_STATUS_TIMEOUT",
        -4 => c"SWARM_STATUS_TAKEN",
        -5 => c"SWARM_STATUS_ENDED",
        -6 => c"SWARM_STATUS_WRONG_THREAD",
        -7 => c"SWARM_STATUS_IPC",
        -8 => c"SWARM_STATUS_PANIC",
        _ => c"SWARM_STATUS_UNKNOWN",
    };
    s.as_ptr()
}

/// The version of libswarm (the workspace's), a static string.
#[no_mangle]
pub extern "C" fn swarm_version() -> *const c_char {
    static V: &CStr = match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
        Ok(v) => v,
        Err(_) => c"?",
    };
    V.as_ptr()
}

/// CLOCK_MONOTONIC now (ns): the clock of `publish_time_ns` and of `SwarmRunInfo.t0_ns`.
#[no_mangle]
pub extern "C" fn swarm_monotonic_ns() -> u64 {
    catch_unwind(swarm_runtime::ipc::monotonic_ns).unwrap_or(0)
}

/// Longest C string argument (bytes) libswarm reads.
const MAX_NAME_BYTES: usize = 256;

/// A NUL-terminated UTF-8 argument of at most [`MAX_NAME_BYTES`] bytes.
pub(crate) fn c_str<'a>(p: *const c_char, what: &str) -> Result<&'a str> {
    if p.is_null() {
        return Err(Error::null(what));
    }
    // bounded: never read past MAX_NAME_BYTES + 1 bytes looking for the NUL
    let mut n = 0usize;
    while n <= MAX_NAME_BYTES {
        // SAFETY: the caller passes a readable C string; read byte by byte up to its NUL or
        // the bound.
        if unsafe { *p.add(n) } == 0 {
            break;
        }
        n += 1;
    }
    if n > MAX_NAME_BYTES {
        return Err(Error::invalid(format!("{what} is longer than {MAX_NAME_BYTES} bytes (or not NUL-terminated)")));
    }
    // SAFETY: n bytes before the NUL were readable.
    let s = unsafe { std::slice::from_raw_parts(p as *const u8, n) };
    std::str::from_utf8(s).map_err(|_| Error::invalid(format!("{what} is not UTF-8")))
}
