//! `swarm list`: the services of a domain with their publishers and subscribers, or notifiers
//! and listeners (like `ros2 topic list -v`). Creates no service.

use anyhow::anyhow;
use iceoryx2::node::Node;
use iceoryx2::prelude::{CallbackProgression, ServiceName};
use iceoryx2::service::ipc::Service as IpcService;
use iceoryx2::service::port_factory::PortFactory;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern;
use iceoryx2::service::Service as _;
use serde::Serialize;
use swarm_runtime::ipc::services::{self, PubSubQos};
use swarm_runtime::ipc::{self, Message, ROBOT_TOPIC_QOS, TRUTH_QOS};
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, RecorderProgress, RunInfo, Truth};

/// One service of a domain.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ServiceRow {
    pub name: String,
    /// `publish-subscribe`, `event`, `request-response` or `blackboard`.
    pub pattern: String,
    /// Payload type name (publish-subscribe only).
    pub type_name: Option<String>,
    /// Publishers (publish-subscribe) or notifiers (event); `None` if it could not be opened.
    pub publishers: Option<usize>,
    /// Subscribers (publish-subscribe) or listeners (event).
    pub subscribers: Option<usize>,
    /// Nodes that have the service open.
    pub nodes: usize,
}

fn pattern_name(p: &MessagingPattern) -> &'static str {
    match p {
        MessagingPattern::PublishSubscribe(_) => "publish-subscribe",
        MessagingPattern::Event(_) => "event",
        MessagingPattern::RequestResponse(_) => "request-response",
        MessagingPattern::Blackboard(_) => "blackboard",
        _ => "other",
    }
}

fn pubsub_counts<T: Message>(node: &Node<IpcService>, name: &ServiceName, qos: &PubSubQos) -> Option<(usize, usize)> {
    let f = services::open_existing_pubsub::<T>(node, name, qos).ok()?;
    let d = f.dynamic_config();
    Some((d.number_of_publishers(), d.number_of_subscribers()))
}

/// The QoS a swarm service was created with, from its name.
pub(super) fn qos_for(name: &str) -> PubSubQos {
    if name == ipc::TRUTH_SERVICE {
        TRUTH_QOS
    } else if name == services::RECORDER_PROGRESS_SERVICE {
        services::RECORDER_PROGRESS_QOS
    } else if name == services::RUN_INFO_SERVICE {
        services::RUN_INFO_QOS
    } else if name.ends_with("/odometry") {
        services::ODOMETRY_QOS
    } else if name.ends_with("/neighbors") {
        services::NEIGHBORS_QOS
    } else {
        ROBOT_TOPIC_QOS
    }
}

/// Every service of `domain`, sorted by name then pattern.
pub fn list_services(domain: &str) -> anyhow::Result<Vec<ServiceRow>> {
    let cfg = ipc::domain_config(domain)?;
    let root = ipc::domain_root(domain);
    if !root.exists() {
        return Ok(Vec::new());
    }
    let node = ipc::create_node(&cfg, "swarm-list")?;
    let mut found = Vec::new();
    IpcService::list(&cfg, |d| {
        let s = &d.static_details;
        let pattern = *s.messaging_pattern();
        let type_name = match &pattern {
            MessagingPattern::PublishSubscribe(p) => Some(p.message_type_details().payload.type_name().to_string()),
            _ => None,
        };
        let nodes = d.dynamic_details.as_ref().map_or(0, |dd| dd.nodes.len());
        found.push((*s.name(), pattern, type_name, nodes));
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing the services of domain `{domain}`: {e:?}"))?;
    let mut rows = Vec::new();
    for (name, pattern, type_name, nodes) in found {
        let n = name.as_str();
        let counts = match (&pattern, type_name.as_deref()) {
            (MessagingPattern::PublishSubscribe(_), Some(t)) => match t {
                "swarm::Truth" => pubsub_counts::<Truth>(&node, &name, &qos_for(n)),
                "swarm::Odometry" => pubsub_counts::<Odometry>(&node, &name, &qos_for(n)),
                "swarm::Neighbors" => pubsub_counts::<Neighbors>(&node, &name, &qos_for(n)),
                "swarm::Command" => pubsub_counts::<Command>(&node, &name, &qos_for(n)),
                "swarm::RecorderProgress" => pubsub_counts::<RecorderProgress>(&node, &name, &qos_for(n)),
                "swarm::RunInfo" => pubsub_counts::<RunInfo>(&node, &name, &qos_for(n)),
                _ => None,
            },
            (MessagingPattern::Event(_), _) => services::open_existing_event(&node, &name).ok().map(|f| {
                let d = f.dynamic_config();
                (d.number_of_notifiers(), d.number_of_listeners())
            }),
            _ => None,
        };
        rows.push(ServiceRow {
            name: n.to_string(),
            pattern: pattern_name(&pattern).into(),
            type_name,
            publishers: counts.map(|c| c.0),
            subscribers: counts.map(|c| c.1),
            nodes,
        });
    }
    rows.sort_by(|a, b| (&a.name, &a.pattern).cmp(&(&b.name, &b.pattern)));
    Ok(rows)
}

/// `swarm list` as text: one line per service.
pub fn format_list(rows: &[ServiceRow]) -> String {
    let w = rows.iter().map(|r| r.name.len()).max().unwrap_or(7).max(7);
    let mut out =
        format!("{:<w$}  {:<17}  {:<16}  {:>4}  {:>4}  {:>5}\n", "SERVICE", "PATTERN", "TYPE", "PUB", "SUB", "NODES");
    let opt = |v: Option<usize>| v.map_or("?".to_string(), |n| n.to_string());
    for r in rows {
        out.push_str(&format!(
            "{:<w$}  {:<17}  {:<16}  {:>4}  {:>4}  {:>5}\n",
            r.name,
            r.pattern,
            r.type_name.as_deref().unwrap_or("-"),
            opt(r.publishers),
            opt(r.subscribers),
            r.nodes
        ));
    }
    out.push_str("(event services: PUB = notifiers, SUB = listeners)\n");
    out
}
