//! `swarm list`: the services of a domain with the processes that publish and subscribe (or
//! notify and listen) on each, by node name and pid (like `ros2 topic info -v` for every topic).
//! Creates no service.

use std::collections::HashMap;

use anyhow::anyhow;
use comfy_table::{presets, CellAlignment, ContentArrangement, Table};
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, ServiceName};
use iceoryx2::service::ipc::Service as IpcService;
use iceoryx2::service::port_factory::PortFactory;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern;
use iceoryx2::service::Service as _;
use serde::Serialize;
use swarm_runtime::ipc::services::{self, PubSubQos};
use swarm_runtime::ipc::{self, Message, ROBOT_TOPIC_QOS, TRUTH_QOS};

use super::echo::{PayloadVisitor, ServiceKind};

/// A process with a port on a service: its node's name and its pid.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct Endpoint {
    /// The node's name (`world`, `robot_agent-3`, `swarm-echo`; empty if unreadable).
    pub node: String,
    pub pid: u32,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = if self.node.is_empty() { "?" } else { &self.node };
        write!(f, "{name} ({})", self.pid)
    }
}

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
    /// The processes of the publishers (notifiers), sorted.
    pub publisher_nodes: Vec<Endpoint>,
    /// The processes of the subscribers (listeners), sorted.
    pub subscriber_nodes: Vec<Endpoint>,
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

/// The node ids of a service's two sides.
type Sides = (Vec<UniqueNodeId>, Vec<UniqueNodeId>);

/// Lists the publishers' and subscribers' nodes of an existing publish-subscribe service.
struct PubSubSides<'a> {
    node: &'a Node<IpcService>,
    name: &'a ServiceName,
}

impl PayloadVisitor for PubSubSides<'_> {
    type Out = Option<Sides>;
    fn visit<T: Message>(self, _robot: Option<usize>) -> Self::Out {
        let f = services::open_existing_pubsub::<T>(self.node, self.name, &qos_for(self.name.as_str())).ok()?;
        let (mut p, mut s) = (Vec::new(), Vec::new());
        f.dynamic_config().list_publishers(|d| {
            p.push(d.node_id);
            CallbackProgression::Continue
        });
        f.dynamic_config().list_subscribers(|d| {
            s.push(d.node_id);
            CallbackProgression::Continue
        });
        Some((p, s))
    }
}

fn event_sides(node: &Node<IpcService>, name: &ServiceName) -> Option<Sides> {
    let f = services::open_existing_event(node, name).ok()?;
    let (mut p, mut s) = (Vec::new(), Vec::new());
    f.dynamic_config().list_notifiers(|d| {
        p.push(d.node_id);
        CallbackProgression::Continue
    });
    f.dynamic_config().list_listeners(|d| {
        s.push(d.node_id);
        CallbackProgression::Continue
    });
    Some((p, s))
}

/// Every service of `domain`, sorted by name then pattern, with the processes on each side.
pub fn list_services(domain: &str) -> anyhow::Result<Vec<ServiceRow>> {
    let cfg = ipc::domain_config(domain)?;
    let root = ipc::domain_root(domain);
    if !root.exists() {
        return Ok(Vec::new());
    }
    let node = ipc::create_node(&cfg, "swarm-list")?;
    let mut found = Vec::new();
    // node id → (name, pid) of every node the services know
    let mut names: HashMap<UniqueNodeId, Endpoint> = HashMap::new();
    IpcService::list(&cfg, |d| {
        let s = &d.static_details;
        let pattern = *s.messaging_pattern();
        let type_name = match &pattern {
            MessagingPattern::PublishSubscribe(p) => Some(p.message_type_details().payload.type_name().to_string()),
            _ => None,
        };
        let nodes = d.dynamic_details.as_ref().map_or(&[][..], |dd| &dd.nodes[..]);
        for n in nodes {
            let (id, details) = match n {
                NodeState::Alive(v) => (v.id(), v.details()),
                NodeState::Dead(v) => (v.id(), v.details()),
                _ => continue,
            };
            let pid = id.pid::<IpcService>().map(|p| p.value() as u32).unwrap_or(0);
            let name = details.as_ref().map(|x| x.name().as_str().to_string()).unwrap_or_default();
            let name = if matches!(n, NodeState::Dead(_)) { format!("{name} [dead]") } else { name };
            names.insert(*id, Endpoint { node: name, pid });
        }
        found.push((*s.name(), pattern, type_name, nodes.len()));
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing the services of domain `{domain}`: {e:?}"))?;
    let endpoints = |ids: &[UniqueNodeId]| {
        let mut v: Vec<Endpoint> = ids
            .iter()
            .map(|id| {
                names.get(id).cloned().unwrap_or_else(|| Endpoint {
                    node: String::new(),
                    pid: id.pid::<IpcService>().map(|p| p.value() as u32).unwrap_or(0),
                })
            })
            .collect();
        v.sort();
        v
    };
    let mut rows = Vec::new();
    for (name, pattern, type_name, nodes) in found {
        let n = name.as_str();
        let sides = match &pattern {
            MessagingPattern::PublishSubscribe(_) => {
                ServiceKind::of(n).ok().and_then(|k| k.visit(PubSubSides { node: &node, name: &name }))
            }
            MessagingPattern::Event(_) => event_sides(&node, &name),
            _ => None,
        };
        let own = node.id();
        // this listing's own node opened the service to look: it is on neither side
        let (pubs, subs) = sides
            .map(|(p, s)| {
                (
                    p.into_iter().filter(|i| i != own).collect::<Vec<_>>(),
                    s.into_iter().filter(|i| i != own).collect::<Vec<_>>(),
                )
            })
            .map_or((None, None), |(p, s)| (Some(p), Some(s)));
        rows.push(ServiceRow {
            name: n.to_string(),
            pattern: pattern_name(&pattern).into(),
            type_name,
            publishers: pubs.as_ref().map(Vec::len),
            subscribers: subs.as_ref().map(Vec::len),
            nodes,
            publisher_nodes: pubs.as_deref().map(endpoints).unwrap_or_default(),
            subscriber_nodes: subs.as_deref().map(endpoints).unwrap_or_default(),
        });
    }
    rows.sort_by(|a, b| (&a.name, &a.pattern).cmp(&(&b.name, &b.pattern)));
    Ok(rows)
}

/// `swarm list` as a table: one row per service, its publishing and subscribing processes one
/// per line in their cells (`world (4242)`). With `events`, the event services too (each topic
/// has one of the same name: notifiers are the publishers' processes, listeners the
/// subscribers').
pub fn format_list(rows: &[ServiceRow], events: bool) -> String {
    let mut t = Table::new();
    t.load_preset(presets::NOTHING).set_content_arrangement(ContentArrangement::Disabled);
    t.set_header(["SERVICE", "PATTERN", "TYPE", "PUB", "SUB", "PUBLISHERS", "SUBSCRIBERS"]);
    let opt = |v: Option<usize>| v.map_or("?".to_string(), |n| n.to_string());
    let cell = |e: &[Endpoint]| {
        if e.is_empty() {
            "-".to_string()
        } else {
            e.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("\n")
        }
    };
    let mut hidden = 0;
    for r in rows {
        let topic_event = r.pattern == "event" && rows.iter().any(|o| o.name == r.name && o.pattern != "event");
        if topic_event && !events {
            hidden += 1;
            continue;
        }
        t.add_row([
            r.name.clone(),
            r.pattern.clone(),
            r.type_name.clone().unwrap_or_else(|| "-".into()),
            opt(r.publishers),
            opt(r.subscribers),
            cell(&r.publisher_nodes),
            cell(&r.subscriber_nodes),
        ]);
    }
    for c in [3, 4] {
        if let Some(col) = t.column_mut(c) {
            col.set_cell_alignment(CellAlignment::Right);
        }
    }
    let mut out: String = t.lines().map(|l| format!("{}\n", l.trim_end())).collect();
    if hidden > 0 {
        out.push_str(&format!(
            "({hidden} event services of the same names as the topics not shown: --events shows them)\n"
        ));
    }
    if events {
        out.push_str("(event services: PUB = notifiers, SUB = listeners)\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(name: &str, pattern: &str, ty: Option<&str>, p: &[(&str, u32)], s: &[(&str, u32)]) -> ServiceRow {
        let e = |v: &[(&str, u32)]| v.iter().map(|(n, pid)| Endpoint { node: n.to_string(), pid: *pid }).collect();
        ServiceRow {
            name: name.into(),
            pattern: pattern.into(),
            type_name: ty.map(Into::into),
            publishers: Some(p.len()),
            subscribers: Some(s.len()),
            nodes: p.len() + s.len(),
            publisher_nodes: e(p),
            subscriber_nodes: e(s),
        }
    }

    #[test]
    fn the_table_lists_processes_and_keeps_its_columns_aligned() {
        let rows = [
            row(
                "swarm/robot/0/command",
                "publish-subscribe",
                Some("swarm::Command"),
                &[("robot_agent-0", 12)],
                &[("recorder", 9), ("world", 7)],
            ),
            row("swarm/robot/0/command", "event", None, &[("robot_agent-0", 12)], &[("world", 7)]),
            row("swarm/world/truth", "publish-subscribe", Some("swarm::Truth"), &[("world", 7)], &[]),
            row("swarm/recorder/wake", "event", None, &[], &[]),
        ];
        let text = format_list(&rows, false);
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].contains("SERVICE") && lines[0].contains("SUBSCRIBERS"), "{text}");
        // every cell of the TYPE column starts where its header does
        let at = lines[0].find("TYPE").unwrap();
        for l in lines.iter().filter(|l| l.contains("swarm::")) {
            assert_eq!(l.find("swarm::"), Some(at), "{text}");
        }
        let cmd = lines.iter().find(|l| l.contains("swarm/robot/0/command")).unwrap();
        assert!(cmd.contains("robot_agent-0 (12)") && cmd.contains("recorder (9)"), "{text}");
        assert!(lines.iter().any(|l| l.trim_start().starts_with("world (7)") || l.ends_with("world (7)")), "{text}");
        assert!(text.contains("swarm/recorder/wake"), "an event-only service stays: {text}");
        assert!(text.contains("1 event services") && !text.contains("(event services: PUB"), "{text}");
        assert_eq!(format_list(&rows, true).matches("swarm/robot/0/command").count(), 2);
    }
}
