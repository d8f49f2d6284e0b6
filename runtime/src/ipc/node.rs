//! Nodes and the project's single signal policy (see the module doc of [`crate::ipc`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use super::error::{IpcError, IpcErrorKind};

/// Set by the stop handler on SIGINT, SIGTERM or SIGHUP (or by [`request_stop`]).
static STOP: AtomicBool = AtomicBool::new(false);

/// Outcome of the one attempt to install the handler (kept so later calls report the same).
static INSTALLED: OnceLock<Result<(), IpcError>> = OnceLock::new();

/// Creates an `ipc::Service` node in the domain of `cfg` (see [`super::domain_config`]), named
/// `name` (1..=128 characters, need not be unique), with
/// `SignalHandlingMode::Disabled`: iceoryx2 never installs signal handlers in this project.
pub fn create_node(cfg: &Config, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let node_name = NodeName::new(name).map_err(|e| {
        IpcError::new(IpcErrorKind::InvalidArgument, format!("using {name:?} as node name")).caused_by(e)
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IpcError::new(IpcErrorKind::Node, format!("creating node {name:?}")).caused_by(e))
}

/// Installs the process's stop handler (once; later calls return the same flag or the same
/// error): `ctrlc` with its `termination` feature catches SIGINT, SIGTERM and SIGHUP and sets
/// the returned process-global flag. The flag is never cleared.
///
/// Fails if another `ctrlc` handler was installed elsewhere in the process.
pub fn install_stop_handler() -> Result<&'static AtomicBool, IpcError> {
    let r = INSTALLED.get_or_init(|| {
        ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst)).map_err(|e| {
            IpcError::new(IpcErrorKind::Signal, "installing the SIGINT/SIGTERM/SIGHUP handler").caused_by(e)
        })
    });
    match r {
        Ok(()) => Ok(&STOP),
        Err(e) => Err(e.clone()),
    }
}

/// True once a stop was requested (a handled signal, or [`request_stop`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Requests a stop from inside the process (what the signal handler does): every loop of this
/// process that checks [`stop_requested`] ([`super::Pacer`], the wait helpers) winds down.
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// The process-global stop flag (also without a handler installed).
pub fn stop_flag() -> &'static AtomicBool {
    &STOP
}
