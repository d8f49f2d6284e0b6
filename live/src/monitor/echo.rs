//! `swarm echo SERVICE`: the decoded samples of a service as they arrive (like
//! `ros2 topic echo`), as YAML-like text or JSON lines. Creates no service.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{anyhow, bail};
use iceoryx2::node::Node;
use iceoryx2::prelude::ServiceName;
use iceoryx2::service::ipc::Service as IpcService;
use iceoryx2::service::port_factory::PortFactory;
use serde_json::{json, Value};
use swarm_runtime::ipc::services;
use swarm_runtime::ipc::{self, Message, TopicSubscriber};
use swarm_runtime::wire::msg::{Command, Header, Neighbors, Odometry, Truth, MAX_ROBOTS, NEIGHBOR_CAPACITY};

use super::list::qos_for;

/// The payload a swarm service carries, from its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServiceKind {
    Truth,
    Odometry(usize),
    Neighbors(usize),
    Command(usize),
}

impl ServiceKind {
    /// `swarm/world/truth` or `swarm/robot/{i}/{odometry,neighbors,command}`.
    pub fn of(service: &str) -> anyhow::Result<Self> {
        let unknown = || {
            anyhow!(
                "`{service}` is not a swarm service: `swarm echo` decodes {} and swarm/robot/I/odometry|neighbors|command",
                ipc::TRUTH_SERVICE
            )
        };
        if service == ipc::TRUTH_SERVICE {
            return Ok(Self::Truth);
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
}

fn header(h: &Header) -> Value {
    json!({"seq": h.seq, "sample_time_ns": h.sample_time_ns, "publish_time_ns": h.publish_time_ns, "source": h.source})
}

/// A payload as JSON (valid entries only).
pub trait Decode: Message {
    fn decode(&self) -> Value;
}

impl Decode for Truth {
    fn decode(&self) -> Value {
        let n = (self.count as usize).min(MAX_ROBOTS);
        let robots: Vec<Value> = self.robots[..n]
            .iter()
            .map(|r| json!({"p": r.p, "v": r.v, "a": r.a, "drift": r.drift, "active": r.active}))
            .collect();
        json!({"header": header(&self.header), "count": self.count, "robots": robots})
    }
}

impl Decode for Odometry {
    fn decode(&self) -> Value {
        json!({"header": header(&self.header), "p_hat": self.p_hat, "v_hat": self.v_hat, "flags": self.flags})
    }
}

impl Decode for Neighbors {
    fn decode(&self) -> Value {
        let n = (self.count as usize).min(NEIGHBOR_CAPACITY);
        let rel: Vec<Value> = self.rel[..n].iter().map(|r| json!({"p": r.p, "v": r.v})).collect();
        json!({"header": header(&self.header), "count": self.count, "truncated": self.truncated, "rel": rel})
    }
}

impl Decode for Command {
    fn decode(&self) -> Value {
        json!({
            "header": header(&self.header), "a_c": self.a_c, "v_c": self.v_c,
            "odom_seq": self.odom_seq, "odom_sample_time_ns": self.odom_sample_time_ns,
            "odom_publish_time_ns": self.odom_publish_time_ns, "nbr_seq": self.nbr_seq,
            "nbr_sample_time_ns": self.nbr_sample_time_ns, "nbr_publish_time_ns": self.nbr_publish_time_ns,
            "compute_ns": self.compute_ns, "flags": self.flags,
        })
    }
}

fn inline(v: &Value) -> String {
    match v {
        Value::Array(a) => format!("[{}]", a.iter().map(inline).collect::<Vec<_>>().join(", ")),
        Value::Object(o) => {
            format!("{{{}}}", o.iter().map(|(k, v)| format!("{k}: {}", inline(v))).collect::<Vec<_>>().join(", "))
        }
        other => other.to_string(),
    }
}

/// A decoded sample as YAML-like text (`ros2 topic echo` style): one key per line, nested
/// records indented, table rows as `- {…}`.
pub fn yaml(v: &Value, indent: usize) -> String {
    let pad = " ".repeat(indent);
    let mut out = String::new();
    if let Value::Object(o) = v {
        for (k, val) in o {
            match val {
                Value::Object(_) => out.push_str(&format!("{pad}{k}:\n{}", yaml(val, indent + 2))),
                Value::Array(a) if a.iter().any(Value::is_object) => {
                    out.push_str(&format!("{pad}{k}:\n"));
                    for row in a {
                        out.push_str(&format!("{pad}  - {}\n", inline(row)));
                    }
                }
                _ => out.push_str(&format!("{pad}{k}: {}\n", inline(val))),
            }
        }
    }
    out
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
}

/// The part of `v` at the dotted `path` (object keys, list indexes); an error naming the keys
/// there are when a step is missing.
pub fn select(v: &Value, path: &str) -> anyhow::Result<Value> {
    let mut cur = v;
    for step in path.split('.') {
        let next = match cur {
            Value::Object(o) => o.get(step),
            Value::Array(a) => step.parse::<usize>().ok().and_then(|i| a.get(i)),
            _ => None,
        };
        cur = next.ok_or_else(|| {
            let there = match cur {
                Value::Object(o) => o.keys().cloned().collect::<Vec<_>>().join(", "),
                Value::Array(a) => format!("indexes 0..{}", a.len()),
                _ => "nothing (a plain value)".into(),
            };
            anyhow!("--field {path}: no `{step}` here; there is {there}")
        })?;
    }
    Ok(cur.clone())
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

fn echo_loop<T: Decode>(
    node: &Node<IpcService>,
    service: &str,
    robot: Option<usize>,
    o: &EchoOptions,
    stop: &AtomicBool,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<u64> {
    let sub = open_sub::<T>(node, service, &o.domain, robot)?;
    let name = ServiceName::new(service).expect("checked");
    let topic = services::open_existing_pubsub::<T>(node, &name, &qos_for(service))?;
    let mut printed = 0u64;
    let mut had_publisher = false;
    while !stop.load(Ordering::SeqCst) && o.count.is_none_or(|c| printed < c) {
        sub.wait(Duration::from_millis(100))?;
        let mut err = None;
        sub.drain(|s| {
            if o.count.is_some_and(|c| printed >= c) || err.is_some() {
                return;
            }
            let mut v = s.decode();
            v.as_object_mut().expect("object").insert("service".into(), service.into());
            let text = match &o.field {
                Some(path) => match select(&v, path) {
                    Ok(x) => format!("{}\n", if o.json { x.to_string() } else { inline(&x) }),
                    Err(e) => {
                        err = Some(std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string()));
                        return;
                    }
                },
                None if o.json => v.to_string(),
                None => format!("---\n{}", yaml(&v, 0)),
            };
            let nl = if o.json && o.field.is_none() { "\n" } else { "" };
            if let Err(e) = write!(out, "{text}{nl}") {
                err = Some(e);
            }
            printed += 1;
        })?;
        if let Some(e) = err {
            // a closed pipe (`swarm echo … | head`) ends the echo quietly
            return if e.kind() == std::io::ErrorKind::BrokenPipe { Ok(printed) } else { Err(e.into()) };
        }
        let publishers = topic.dynamic_config().number_of_publishers();
        had_publisher |= publishers > 0;
        if had_publisher && publishers == 0 {
            eprintln!("swarm echo: the publisher of {service} left");
            break;
        }
    }
    let _ = out.flush();
    Ok(printed)
}

/// `swarm echo SERVICE`: prints the decoded samples of a swarm service as they arrive (until
/// `count` samples, the stop flag, or the publisher leaves). Returns how many were printed.
///
/// A lock-step world publishes truth and odometry every physics step but wakes its listeners
/// only at control ticks; a subscriber's queue holds 16 samples, so older steps may be dropped
/// (safe overflow) — echo shows what arrives.
pub fn echo(service: &str, o: &EchoOptions, stop: &AtomicBool, out: &mut dyn std::io::Write) -> anyhow::Result<u64> {
    let kind = ServiceKind::of(service)?;
    let cfg = ipc::domain_config(&o.domain)?;
    let node = ipc::create_node(&cfg, "swarm-echo")?;
    match kind {
        ServiceKind::Truth => echo_loop::<Truth>(&node, service, None, o, stop, out),
        ServiceKind::Odometry(i) => echo_loop::<Odometry>(&node, service, Some(i), o, stop, out),
        ServiceKind::Neighbors(i) => echo_loop::<Neighbors>(&node, service, Some(i), o, stop, out),
        ServiceKind::Command(i) => echo_loop::<Command>(&node, service, Some(i), o, stop, out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_kinds_from_names() {
        assert_eq!(ServiceKind::of("swarm/world/truth").unwrap(), ServiceKind::Truth);
        assert_eq!(ServiceKind::of("swarm/robot/3/neighbors").unwrap(), ServiceKind::Neighbors(3));
        assert_eq!(ServiceKind::of("swarm/robot/0/odometry").unwrap(), ServiceKind::Odometry(0));
        assert_eq!(ServiceKind::of("swarm/robot/12/command").unwrap(), ServiceKind::Command(12));
        for bad in ["swarm/robot/x/command", "swarm/robot/1/lidar", "foo", "swarm/robot/1"] {
            assert!(ServiceKind::of(bad).unwrap_err().to_string().contains("not a swarm service"), "{bad}");
        }
        assert!(ServiceKind::of("swarm/robot/128/odometry").unwrap_err().to_string().contains("out of range"));
    }

    #[test]
    fn decoding_shows_only_valid_entries() {
        let mut n = Neighbors { count: 2, ..Default::default() };
        n.rel[0].p = [0.5, -0.25];
        let v = n.decode();
        assert_eq!(v["rel"].as_array().unwrap().len(), 2);
        assert_eq!(v["rel"][0]["p"][1], -0.25);
        n.count = 1000;
        assert_eq!(n.decode()["rel"].as_array().unwrap().len(), NEIGHBOR_CAPACITY);
        let t = Truth { count: 3, ..Default::default() };
        assert_eq!(t.decode()["robots"].as_array().unwrap().len(), 3);
        assert_eq!(select(&n.decode(), "rel.0.p.1").unwrap(), -0.25);
        let e = select(&n.decode(), "rel.0.q").unwrap_err().to_string();
        assert!(e.contains("no `q`") && e.contains("p, v"), "{e}");
    }
}
