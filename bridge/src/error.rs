//! What can go wrong in a bridge, each naming what to fix.

use std::time::Duration;

/// A bridge failure.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// A command-line or config value is wrong.
    #[error("{0}")]
    Invalid(String),
    /// The Zenoh configuration was refused (bad endpoint, bad JSON5 file, bad key).
    #[error("Zenoh configuration: {0}")]
    Config(String),
    /// The Zenoh session could not be opened (an endpoint cannot be listened on or reached).
    #[error("cannot open the Zenoh session ({endpoints}): {why}")]
    Open { endpoints: String, why: String },
    /// No peer bridge answered in time.
    #[error(
        "no peer bridge of domain `{domain}` answered on `{key}` within {:.1} s ({endpoints}); is the other host's bridge running and reachable?",
        timeout.as_secs_f64()
    )]
    NoPeer { domain: String, key: String, timeout: Duration, endpoints: String },
    /// The peer bridge of a split run stopped answering.
    #[error(
        "the peer bridge {peer} of domain `{domain}` stopped answering (no hello for {:.1} s): its host's processes are gone or unreachable",
        silent.as_secs_f64()
    )]
    PeerLost { peer: String, domain: String, silent: Duration },
    /// The peer speaks another message contract.
    #[error(
        "refusing peer bridge {peer} (swarm {peer_version}): its message contract hash is {theirs}, ours (swarm {ours_version}) is {ours}; both hosts must run the same swarm build"
    )]
    ContractMismatch { peer: String, peer_version: String, theirs: String, ours: String, ours_version: String },
    /// The peer bridge belongs to a run of another scenario or mode.
    #[error(
        "refusing peer bridge {peer}: its run is not this one (scenario fingerprint {theirs}, ours {ours}); both hosts must run the same scenario with the same --robots/--count, --seed, --controller, --duration, --set, [link] table and --mode"
    )]
    RunMismatch { peer: String, theirs: String, ours: String },
    /// An agents host's bridge met a world host whose run has already started (`swarm agents`
    /// restarted during a split run): it cannot join.
    #[error(
        "refusing to join: the world host's run (bridge {peer}, domain `{domain}`) has already started, and a split run's agents host cannot rejoin a running run (a restarted `swarm agents`); the world host keeps those robots on the fallback: start both hosts again for a new run"
    )]
    RunStarted { peer: String, domain: String },
    /// The bridge process's own side failed: its launcher's control channel, its files.
    #[error("{0}")]
    Process(String),
    /// A local publisher already owns a service the bridge was asked to bring in.
    #[error(
        "refusing to forward `{service}` into domain `{domain}`: a local process already publishes on it (each swarm service has exactly one publisher, also across hosts)"
    )]
    LocalOwner { service: String, domain: String },
    /// Another bridge already exports the service to Zenoh.
    #[error("refusing to export `{service}`: bridge {other} already forwards it on `{key}` (one publisher per service across hosts)")]
    RemoteOwner { service: String, key: String, other: String },
    /// The iceoryx2 side failed.
    #[error(transparent)]
    Ipc(#[from] swarm_runtime::ipc::IpcError),
    /// Zenoh failed after the session was open.
    #[error("Zenoh: {0}")]
    Zenoh(String),
}

impl BridgeError {
    /// A Zenoh error as [`BridgeError::Zenoh`], with what was being done.
    pub(crate) fn zenoh(what: &str, e: impl std::fmt::Display) -> Self {
        BridgeError::Zenoh(format!("{what}: {e}"))
    }
}
