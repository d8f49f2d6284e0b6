//! `swarm echo SERVICE`: the decoded samples of a service as they arrive (like
//! `ros2 topic echo`), as YAML-like text or JSON lines, fields in layout order. Creates no
//! service; waits for it to appear.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{anyhow, bail};
use iceoryx2::node::Node;
use iceoryx2::prelude::ServiceName;
use iceoryx2::service::ipc::Service as IpcService;
use swarm_runtime::ipc::services;
use swarm_runtime::ipc::{self, Message, TopicSubscriber};
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, RecorderProgress, RunInfo, Truth, MAX_ROBOTS};

use super::decode::decode;
use super::list::qos_for;
use super::wait::wait_for_service;

/// The payload a swarm service carries, from its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServiceKind {
    Truth,
    RunInfo,
    RecorderProgress,
    Odometry(usize),
    Neighbors(usize),
    Command(usize),
}

/// Something done with the payload type of a service ([`ServiceKind::visit`]).
pub trait PayloadVisitor {
    type Out;
    /// With the payload type `T` and the robot the service belongs to (`None`: swarm-wide).
    fn visit<T: Message>(self, robot: Option<usize>) -> Self::Out;
}

/// The services the monitors read, for messages.
pub const KNOWN_SERVICES: &str =
    "swarm/world/truth, swarm/run/info, swarm/recorder/progress and swarm/robot/I/odometry|neighbors|command";

impl ServiceKind {
    /// `swarm/world/truth`, `swarm/run/info`, `swarm/recorder/progress` or
    /// `swarm/robot/{i}/{odometry,neighbors,command}`.
    pub fn of(service: &str) -> anyhow::Result<Self> {
        let unknown = || anyhow!("`{service}` is not a swarm topic: the monitors read {KNOWN_SERVICES}");
        match service {
            ipc::TRUTH_SERVICE => return Ok(Self::Truth),
            services::RUN_INFO_SERVICE => return Ok(Self::RunInfo),
            services::RECORDER_PROGRESS_SERVICE => return Ok(Self::RecorderProgress),
            _ => {}
        }
        let rest = service.strip_prefix("swarm/robot/").ok_or_else(unknown)?;
        let (i, topic) = rest.split_once('/').ok_or_else(unknown)?;
        let i: usize = i.parse().map_err(|_| unknown())?;
        if i >= MAX_ROBOTS {
            bail!("`{service}`: robot index {i} is out of range (MAX_ROBOTS = {MAX_ROBOTS})");
        }
        match topic {
            "odometry" => Ok(Self::Odometry(i)),
            "neighbors" => Ok(Self::Neighbors(i)),
            "command" => Ok(Self::Command(i)),
            _ => Err(unknown()),
        }
    }

    /// Runs `v` with this service's payload type.
    pub fn visit<V: PayloadVisitor>(self, v: V) -> V::Out {
        match self {
            Self::Truth => v.visit::<Truth>(None),
            Self::RunInfo => v.visit::<RunInfo>(None),
            Self::RecorderProgress => v.visit::<RecorderProgress>(None),
            Self::Odometry(i) => v.visit::<Odometry>(Some(i)),
            Self::Neighbors(i) => v.visit::<Neighbors>(Some(i)),
            Self::Command(i) => v.visit::<Command>(Some(i)),
        }
    }
}

/// Options of `swarm echo`.
#[derive(Debug, Clone)]
pub struct EchoOptions {
    pub domain: String,
    /// Stop after this many samples.
    pub count: Option<u64>,
    /// One JSON object per line instead of `---`-separated pretty JSON.
    pub json: bool,
    /// Only this dotted path of each sample.
    pub field: Option<String>,
    /// Wait at most this long for the service to appear (`None`: until stopped).
    pub timeout: Option<Duration>,
}

/// Subscribes to the existing service `service` of a run in `domain` (an error saying so when
/// no run is there).
pub fn open_sub<T: Message>(
    node: &Node<IpcService>,
    service: &str,
    domain: &str,
    robot: Option<usize>,
) -> anyhow::Result<TopicSubscriber<T>> {
    let name = ServiceName::new(service).map_err(|e| anyhow!("`{service}` is not a valid service name: {e:?}"))?;
    let missing = |e: ipc::IpcError| {
        anyhow!("cannot open {service} in domain `{domain}` ({e}); is a run going there? see `swarm list --domain {domain}`")
    };
    let topic = services::open_existing_pubsub::<T>(node, &name, &qos_for(service)).map_err(missing)?;
    let event = services::open_existing_event(node, &name).map_err(missing)?;
    Ok(TopicSubscriber::create(topic, &event, robot)?)
}

/// A monitor's node and subscription to `service` of `domain`, once it exists (waiting at most
/// `timeout`, see [`wait_for_service`]); `None` if the stop flag ended the wait.
pub fn join<T: Message>(
    who: &str,
    domain: &str,
    service: &str,
    robot: Option<usize>,
    timeout: Option<Duration>,
    stop: &AtomicBool,
) -> anyhow::Result<Option<(Node<IpcService>, TopicSubscriber<T>)>> {
    if !wait_for_service(who, domain, service, timeout, stop)? {
        return Ok(None);
    }
    let cfg = ipc::domain_config(domain)?;
    let node = ipc::create_node(&cfg, &who.replace(' ', "-"))?;
    let sub = open_sub::<T>(&node, service, domain, robot)?;
    Ok(Some((node, sub)))
}

struct EchoVisit<'a> {
    service: &'a str,
    o: &'a EchoOptions,
    stop: &'a AtomicBool,
    out: &'a mut dyn std::io::Write,
}

impl PayloadVisitor for EchoVisit<'_> {
    type Out = anyhow::Result<u64>;
    fn visit<T: Message>(self, robot: Option<usize>) -> Self::Out {
        let Self { service, o, stop, out } = self;
        let Some((_node, sub)) = join::<T>("swarm echo", &o.domain, service, robot, o.timeout, stop)? else {
            return Ok(0);
        };
        let mut printed = 0u64;
        let mut had_publisher = false;
        while !stop.load(Ordering::SeqCst) && o.count.is_none_or(|c| printed < c) {
            sub.wait(Duration::from_millis(100))?;
            let mut err = None;
            sub.drain(|s| {
                if o.count.is_some_and(|c| printed >= c) || err.is_some() {
                    return;
                }
                let v = decode(s).with("service", service.into());
                let text = match &o.field {
                    Some(path) => match v.select(path) {
                        Ok(x) => format!("{}\n", if o.json { x.json() } else { x.inline() }),
                        Err(e) => {
                            err = Some(std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string()));
                            return;
                        }
                    },
                    None if o.json => format!("{}\n", v.json()),
                    None => format!("---\n{}", v.yaml(0)),
                };
                if let Err(e) = out.write_all(text.as_bytes()) {
                    err = Some(e);
                }
                printed += 1;
            })?;
            if let Some(e) = err {
                // a closed pipe (`swarm echo … | head`) ends the echo quietly
                return if e.kind() == std::io::ErrorKind::BrokenPipe { Ok(printed) } else { Err(e.into()) };
            }
            let alive = sub.publisher_alive();
            had_publisher |= alive;
            if had_publisher && !alive {
                eprintln!("swarm echo: the publisher of {service} left");
                break;
            }
        }
        let _ = out.flush();
        Ok(printed)
    }
}

/// `swarm echo SERVICE`: waits for the service (at most `o.timeout`), then prints the decoded
/// samples of a swarm service as they arrive, fields in layout order (until `count` samples,
/// the stop flag, or the publisher leaves). Returns how many were printed.
///
/// A lock-step world publishes truth and odometry every physics step but wakes its listeners
/// only at control ticks; a subscriber's queue holds 16 samples, so older steps may be dropped
/// (safe overflow) — echo shows what arrives.
pub fn echo(service: &str, o: &EchoOptions, stop: &AtomicBool, out: &mut dyn std::io::Write) -> anyhow::Result<u64> {
    ServiceKind::of(service)?.visit(EchoVisit { service, o, stop, out })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_kinds_from_names() {
        assert_eq!(ServiceKind::of("swarm/world/truth").unwrap(), ServiceKind::Truth);
        assert_eq!(ServiceKind::of("swarm/run/info").unwrap(), ServiceKind::RunInfo);
        assert_eq!(ServiceKind::of("swarm/recorder/progress").unwrap(), ServiceKind::RecorderProgress);
        assert_eq!(ServiceKind::of("swarm/robot/3/neighbors").unwrap(), ServiceKind::Neighbors(3));
        assert_eq!(ServiceKind::of("swarm/robot/0/odometry").unwrap(), ServiceKind::Odometry(0));
        assert_eq!(ServiceKind::of("swarm/robot/12/command").unwrap(), ServiceKind::Command(12));
        for bad in ["swarm/robot/x/command", "swarm/robot/1/lidar", "foo", "swarm/robot/1", "swarm/recorder/wake"] {
            let e = ServiceKind::of(bad).unwrap_err().to_string();
            assert!(e.contains("not a swarm topic") && e.contains("swarm/run/info"), "{bad}: {e}");
        }
        assert!(ServiceKind::of(&format!("swarm/robot/{MAX_ROBOTS}/odometry"))
            .unwrap_err()
            .to_string()
            .contains("out of range"));
    }
}
