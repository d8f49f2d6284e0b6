//! [`IpcError`]: the one error type of the IPC layer, with enough context to act on.

use std::fmt;

/// What kind of operation failed (for matching; the [`IpcError`] carries the details).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IpcErrorKind {
    /// A domain name is not valid (see [`super::domain_config`]).
    InvalidDomain,
    /// An argument is out of range (robot index, period, node or service name).
    InvalidArgument,
    /// Building the iceoryx2 configuration failed.
    Config,
    /// Creating a node failed.
    Node,
    /// Listing nodes or cleaning up dead nodes failed.
    NodeList,
    /// Opening or creating a service failed (QoS or type mismatch, limits, corrupted state).
    Service,
    /// Creating a port (publisher, subscriber, notifier, listener) failed; also the refusal of
    /// a second publisher on a single-publisher service.
    Port,
    /// Loaning or sending a sample failed.
    Send,
    /// Receiving a sample failed.
    Receive,
    /// Sending a wake-up notification failed.
    Notify,
    /// Waiting on listeners (or a WaitSet) failed.
    Wait,
    /// Installing the stop (signal) handler failed.
    Signal,
    /// A file system operation failed.
    Io,
}

/// An error of the IPC layer.
///
/// Carries what failed ([`IpcError::what`]), on which service and for which robot (when known),
/// and the underlying error's `Debug` text (the iceoryx2 error variant, e.g.
/// `ExceedsMaxSupportedPublishers`). `Display` renders all of it on one line, e.g.
/// `creating the publisher failed on service 'swarm/robot/3/odometry' (robot 3): ExceedsMaxSupportedPublishers`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IpcError {
    kind: IpcErrorKind,
    what: String,
    service: Option<String>,
    robot: Option<usize>,
    detail: String,
}

impl IpcError {
    /// A new error of `kind`; `what` says what was attempted ("creating the publisher").
    pub fn new(kind: IpcErrorKind, what: impl Into<String>) -> Self {
        Self { kind, what: what.into(), service: None, robot: None, detail: String::new() }
    }

    /// Adds the service the operation was on.
    pub fn on_service(mut self, service: impl Into<String>) -> Self {
        self.service = Some(service.into());
        self
    }

    /// Adds the robot index the operation was for.
    pub fn for_robot(mut self, robot: Option<usize>) -> Self {
        self.robot = robot;
        self
    }

    /// Adds the underlying error (its `Debug` text is kept).
    pub fn caused_by(mut self, cause: impl fmt::Debug) -> Self {
        self.detail = format!("{cause:?}");
        self
    }

    /// Adds a free-text detail.
    pub fn detail(mut self, detail: impl Into<String>) -> Self {
        self.detail = detail.into();
        self
    }

    /// The kind of operation that failed.
    pub fn kind(&self) -> IpcErrorKind {
        self.kind
    }

    /// What was attempted.
    pub fn what(&self) -> &str {
        &self.what
    }

    /// The service name, if the error concerns one service.
    pub fn service(&self) -> Option<&str> {
        self.service.as_deref()
    }

    /// The robot index, if the error concerns one robot.
    pub fn robot(&self) -> Option<usize> {
        self.robot
    }

    /// The underlying error's `Debug` text (empty if none).
    pub fn cause(&self) -> &str {
        &self.detail
    }
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} failed", self.what)?;
        if let Some(s) = &self.service {
            write!(f, " on service '{s}'")?;
        }
        if let Some(r) = self.robot {
            write!(f, " (robot {r})")?;
        }
        if !self.detail.is_empty() {
            write!(f, ": {}", self.detail)?;
        }
        Ok(())
    }
}

impl std::error::Error for IpcError {}

impl From<IpcError> for std::io::Error {
    fn from(e: IpcError) -> Self {
        std::io::Error::other(e)
    }
}
