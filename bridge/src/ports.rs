//! The iceoryx2 side of a bridge: one typed port per forwarded service behind a byte-level
//! trait, so the forwarding loops never name a payload type. Layouts, service names and QoS are
//! the runtime's ([`swarm_runtime::ipc`]); payload bytes cross unchanged
//! ([`swarm_runtime::wire::schema::as_bytes`] / [`swarm_runtime::wire::schema::from_bytes`]).

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::service::ipc::Service as IpcService;
use iceoryx2::service::port_factory::PortFactory;
use swarm_runtime::ipc::{self, IpcError, Message, PubSubFactory, RobotTopic, TopicPublisher, TopicSubscriber};
use swarm_runtime::model::link::LinkSample;
use swarm_runtime::wire::schema::{as_bytes, from_bytes};

use crate::keys::Service;
use crate::BridgeError;

/// A local service whose samples go out to Zenoh.
pub(crate) trait ExportPort {
    /// The listener of the service's wake-up event.
    fn listener(&self) -> &Listener<IpcService>;
    /// Every new sample's bytes, oldest first; how many there were.
    fn drain(&self, f: &mut dyn FnMut(&[u8])) -> Result<usize, IpcError>;
    /// Local publishers of the service now.
    fn publishers(&self) -> usize;
    /// The sample time the link's loss of this sample is decided by (`None`: nothing to lose).
    fn link_time(&self, bytes: &[u8]) -> Option<u64>;
    /// Bytes of one sample (the contract's payload size).
    fn sample_len(&self) -> usize;
}

/// A local service the bridge publishes what Zenoh brings.
pub(crate) trait ImportPort {
    /// Publishes the whole samples `bytes` holds, oldest first, as they are (no stamping); then
    /// wakes the listeners once if `notify`. Empty `bytes`: only the wake-up. Returns how many
    /// samples it published (a sample whose bytes are not a valid payload is skipped); refuses
    /// bytes that are not whole samples (publishing none).
    fn publish(&self, bytes: &[u8], notify: bool) -> Result<usize, BridgeError>;
}

struct Export<T: Message> {
    sub: TopicSubscriber<T>,
    factory: PubSubFactory<T>,
}

impl<T: Message + Default + LinkSample> ExportPort for Export<T> {
    fn listener(&self) -> &Listener<IpcService> {
        self.sub.listener()
    }
    fn drain(&self, f: &mut dyn FnMut(&[u8])) -> Result<usize, IpcError> {
        self.sub.drain(|s| f(as_bytes(s)))
    }
    fn publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }
    fn link_time(&self, bytes: &[u8]) -> Option<u64> {
        from_bytes::<T>(bytes).and_then(|v| v.link_time())
    }
    fn sample_len(&self) -> usize {
        core::mem::size_of::<T>()
    }
}

struct Import<T: Message> {
    publ: TopicPublisher<T>,
}

impl<T: Message + Default> ImportPort for Import<T> {
    fn publish(&self, bytes: &[u8], notify: bool) -> Result<usize, BridgeError> {
        let len = core::mem::size_of::<T>();
        if !bytes.len().is_multiple_of(len) {
            return Err(BridgeError::Zenoh(format!(
                "a message for {} has {} bytes, not a whole number of the contract's {}-byte payloads",
                self.publ.service(),
                bytes.len(),
                len
            )));
        }
        let p = self.publ.publisher();
        let err = |e: &dyn std::fmt::Debug| {
            IpcError::new(swarm_runtime::ipc::IpcErrorKind::Send, "forwarding a sample")
                .on_service(self.publ.service())
                .detail(format!("{e:?}"))
        };
        let mut n = 0;
        for b in bytes.chunks_exact(len) {
            let Some(v) = from_bytes::<T>(b) else { continue };
            n += 1;
            let sample = p.loan_uninit().map_err(|e| err(&e))?;
            sample.write_payload(v).send().map_err(|e| err(&e))?;
        }
        if notify {
            self.publ.notify()?;
        }
        Ok(n)
    }
}

fn export<T: Message + Default + LinkSample>(
    sub: TopicSubscriber<T>,
    factory: PubSubFactory<T>,
) -> Box<dyn ExportPort> {
    Box::new(Export { sub, factory })
}

/// Subscribes to `s` in the node's domain.
pub(crate) fn open_export(node: &Node<IpcService>, s: Service) -> Result<Box<dyn ExportPort>, IpcError> {
    Ok(match s {
        Service::Truth => export(ipc::truth_subscriber(node)?, ipc::open_truth(node)?),
        Service::Robot(RobotTopic::Odometry, i) => {
            export(ipc::odometry_subscriber(node, i)?, ipc::open_odometry(node, i)?)
        }
        Service::Robot(RobotTopic::Neighbors, i) => {
            export(ipc::neighbors_subscriber(node, i)?, ipc::open_neighbors(node, i)?)
        }
        Service::Robot(RobotTopic::Command, i) => {
            export(ipc::command_subscriber(node, i)?, ipc::open_command(node, i)?)
        }
    })
}

/// Local publishers of `s` now.
pub(crate) fn local_publishers(node: &Node<IpcService>, s: Service) -> Result<usize, IpcError> {
    Ok(match s {
        Service::Truth => ipc::open_truth(node)?.dynamic_config().number_of_publishers(),
        Service::Robot(RobotTopic::Odometry, i) => ipc::open_odometry(node, i)?.dynamic_config().number_of_publishers(),
        Service::Robot(RobotTopic::Neighbors, i) => {
            ipc::open_neighbors(node, i)?.dynamic_config().number_of_publishers()
        }
        Service::Robot(RobotTopic::Command, i) => ipc::open_command(node, i)?.dynamic_config().number_of_publishers(),
    })
}

fn import<T: Message + Default>(publ: Result<TopicPublisher<T>, IpcError>) -> Result<Box<dyn ImportPort>, IpcError> {
    Ok(Box::new(Import { publ: publ? }))
}

/// The bridge's publisher of `s` in `domain`; refused if a local process already publishes on it.
pub(crate) fn open_import(
    node: &Node<IpcService>,
    s: Service,
    domain: &str,
) -> Result<Box<dyn ImportPort>, BridgeError> {
    let owner = || BridgeError::LocalOwner { service: s.name(), domain: domain.to_string() };
    if local_publishers(node, s)? > 0 {
        return Err(owner());
    }
    let port = match s {
        Service::Truth => import(ipc::truth_publisher(node)),
        Service::Robot(RobotTopic::Odometry, i) => import(ipc::odometry_publisher(node, i)),
        Service::Robot(RobotTopic::Neighbors, i) => import(ipc::neighbors_publisher(node, i)),
        Service::Robot(RobotTopic::Command, i) => import(ipc::command_publisher(node, i)),
    };
    // a local publisher that came between the check and the creation
    port.map_err(|e| if e.to_string().contains("ExceedsMaxSupportedPublishers") { owner() } else { e.into() })
}

/// Bytes of one sample of `s` (the contract's payload size).
pub(crate) fn sample_len(s: Service) -> usize {
    use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, Truth};
    match s {
        Service::Truth => core::mem::size_of::<Truth>(),
        Service::Robot(RobotTopic::Odometry, _) => core::mem::size_of::<Odometry>(),
        Service::Robot(RobotTopic::Neighbors, _) => core::mem::size_of::<Neighbors>(),
        Service::Robot(RobotTopic::Command, _) => core::mem::size_of::<Command>(),
    }
}
