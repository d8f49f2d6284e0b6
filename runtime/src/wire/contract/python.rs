//! The Python module `python/swarm_client/msgs.py` (the `swarm_client` package's `msgs`).

use std::fmt::Write as _;

use super::*;
use crate::wire::topics::{
    DEFAULT_DOMAIN, DOMAIN_ROOT_BASE, MAX_DOMAIN_LEN, RECORDER_PROGRESS_SERVICE, RECORDER_WAKE_SERVICE,
    RUN_INFO_SERVICE, TRUTH_SERVICE,
};

/// The Python module `python/swarm_client/msgs.py`: ctypes structures with `type_name()`,
/// the constants, service names, QoS, and the domain config and service openers for the
/// `iceoryx2` Python package (imported only when those are called).
pub fn python_module() -> String {
    let mut o = String::new();
    let w = &mut o;
    let _ =
        writeln!(w, "\"\"\"swarm message contract for Python participants (iceoryx2 {ICEORYX2_VERSION} from PyPI).\n");
    let _ = writeln!(w, "{GENERATED}");
    let _ = writeln!(
        w,
        "Units SI, vectors [x, y] in the world frame, times integer nanoseconds. See docs/CONTRACT.md.\n\"\"\"\n"
    );
    let _ = writeln!(w, "import ctypes\nimport re\n");
    let _ = writeln!(w, "ICEORYX2_VERSION = \"{ICEORYX2_VERSION}\"");
    for (n, v, d) in constants() {
        let v = constant_text(v);
        let _ = writeln!(w, "{n} = {v}  # {d}");
    }
    let _ = writeln!(
        w,
        "\nTRUTH_SERVICE = \"{TRUTH_SERVICE}\"\nRECORDER_PROGRESS_SERVICE = \"{RECORDER_PROGRESS_SERVICE}\""
    );
    let _ = writeln!(w, "RECORDER_WAKE_SERVICE = \"{RECORDER_WAKE_SERVICE}\"  # event only");
    let _ = writeln!(w, "RUN_INFO_SERVICE = \"{RUN_INFO_SERVICE}\"");
    let _ = writeln!(w, "DEFAULT_DOMAIN = \"{DEFAULT_DOMAIN}\"\nMAX_DOMAIN_LEN = {MAX_DOMAIN_LEN}");
    let _ = writeln!(w, "\n\ndef robot_service(robot: int, topic: str) -> str:");
    let _ = writeln!(w, "    \"\"\"`swarm/robot/{{robot}}/{{topic}}`, topic = odometry | neighbors | command.\"\"\"");
    let _ = writeln!(w, "    if topic not in (\"odometry\", \"neighbors\", \"command\"):\n        raise ValueError(f\"unknown topic {{topic!r}}\")");
    let _ = writeln!(w, "    if not 0 <= robot < MAX_ROBOTS:\n        raise ValueError(f\"robot index {{robot}} out of range (MAX_ROBOTS = {{MAX_ROBOTS}})\")");
    let _ = writeln!(w, "    return f\"swarm/robot/{{robot}}/{{topic}}\"\n");
    let _ = writeln!(w, "\n# QoS: request exactly these (openers' values are minimums; safe overflow must match).");
    for (name, _, q) in pubsub_qos() {
        let _ = writeln!(w, "{name} = dict(");
        for (f, v) in qos_fields(&q) {
            let v = if v == "true" {
                "True".into()
            } else if v == "false" {
                "False".into()
            } else {
                v
            };
            let _ = writeln!(w, "    {f}={v},");
        }
        let _ = writeln!(w, ")");
    }
    let _ = writeln!(w, "EVENT_QOS = dict(");
    for (f, v) in event_fields() {
        let _ = writeln!(w, "    {f}={v},");
    }
    let _ = writeln!(w, ")");
    let _ = writeln!(w, "# QoS by per-robot topic (last element of the service name)");
    let _ =
        writeln!(w, "ROBOT_TOPIC_QOS = dict(odometry=ODOMETRY_QOS, neighbors=NEIGHBORS_QOS, command=COMMAND_QOS)\n");
    for p in payloads() {
        let _ = writeln!(w, "\nclass {}(ctypes.Structure):", p.name);
        let _ = writeln!(w, "    \"\"\"{}\"\"\"\n", p.doc);
        let _ = writeln!(w, "    _fields_ = [");
        for f in p.fields {
            let ty = match f.ty {
                FieldType::Scalar(s) => s.py().to_string(),
                FieldType::ScalarArray(s, n) => format!("{} * {n}", s.py()),
                FieldType::Struct(t) => t.name.to_string(),
                FieldType::StructArray(t, _, c) => format!("{} * {c}", t.name),
            };
            let _ = writeln!(w, "        (\"{}\", {ty}),  # {}", f.name, f.notes());
        }
        let _ = writeln!(
            w,
            "    ]\n\n    @staticmethod\n    def type_name() -> str:\n        return \"{}\"\n",
            p.type_name
        );
    }
    let _ = writeln!(w, "\n# Layout of every payload: name -> (size, alignment, {{field: (offset, size)}}).");
    let _ = writeln!(w, "LAYOUT = {{");
    for p in payloads() {
        let fields: Vec<String> =
            p.fields.iter().map(|f| format!("\"{}\": ({}, {})", f.name, f.offset, f.size)).collect();
        let _ = writeln!(w, "    \"{}\": ({}, {}, {{{}}}),", p.name, p.size, p.align, fields.join(", "));
    }
    let _ = writeln!(w, "}}\n");
    let _ = writeln!(w, "{}", PY_FUNCTIONS.replace("{DOMAIN_ROOT_BASE}", DOMAIN_ROOT_BASE));
    o
}

const PY_FUNCTIONS: &str = r#"
def check_layout() -> None:
    """Raises AssertionError if this interpreter's ctypes layout differs from the contract."""
    for name, (size, align, fields) in LAYOUT.items():
        cls = globals()[name]
        assert ctypes.sizeof(cls) == size, f"{name}: size {ctypes.sizeof(cls)} != {size}"
        assert ctypes.alignment(cls) == align, f"{name}: alignment {ctypes.alignment(cls)} != {align}"
        for field, (offset, fsize) in fields.items():
            d = getattr(cls, field)
            assert (d.offset, d.size) == (offset, fsize), f"{name}.{field}: {(d.offset, d.size)} != {(offset, fsize)}"


def validate_domain(domain: str) -> None:
    """Same rule as the runtime: 1..=32 ASCII letters, digits, '-', '_'."""
    if not re.fullmatch(r"[A-Za-z0-9_-]{1,%d}" % MAX_DOMAIN_LEN, domain):
        raise ValueError(f"invalid domain name {domain!r}: use 1 to {MAX_DOMAIN_LEN} ASCII letters, digits, '-', '_'")


def domain_prefix(domain: str) -> str:
    """iceoryx2 global.prefix of a domain (shared-memory file names start with it)."""
    validate_domain(domain)
    return f"swarm_{domain}."


def domain_root(domain: str) -> str:
    """iceoryx2 global.root-path of a domain (node and service files, event sockets)."""
    validate_domain(domain)
    return f"{DOMAIN_ROOT_BASE}swarm_{domain}/"


def domain_config(domain: str):
    """The iceoryx2 config of a run's domain: the built-in defaults with the domain's prefix and
    root path (what runtime::ipc::domain_config builds in Rust)."""
    import iceoryx2 as iox2

    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(domain_prefix(domain))
    cfg.global_cfg.root_path = iox2.Path.new(domain_root(domain))
    return cfg


def create_node(domain: str, name: str):
    """A node in the domain, with iceoryx2's signal handling disabled (like every swarm process)."""
    import iceoryx2 as iox2

    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(domain_config(domain))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def open_pubsub(node, service: str, payload, qos: dict):
    """Opens (or creates) a publish-subscribe service with the contract's QoS."""
    import iceoryx2 as iox2

    return (
        node.service_builder(iox2.ServiceName.new(service))
        .publish_subscribe(payload)
        .max_publishers(qos["max_publishers"])
        .max_subscribers(qos["max_subscribers"])
        .max_nodes(qos["max_nodes"])
        .history_size(qos["history_size"])
        .subscriber_max_buffer_size(qos["subscriber_max_buffer_size"])
        .subscriber_max_borrowed_samples(qos["subscriber_max_borrowed_samples"])
        .enable_safe_overflow(qos["safe_overflow"])
        .open_or_create()
    )


def open_event(node, service: str):
    """Opens (or creates) the event (wake-up) service beside a topic of the same name."""
    import iceoryx2 as iox2

    return (
        node.service_builder(iox2.ServiceName.new(service))
        .event()
        .max_notifiers(EVENT_QOS["max_notifiers"])
        .max_listeners(EVENT_QOS["max_listeners"])
        .max_nodes(EVENT_QOS["max_nodes"])
        .event_id_max_value(EVENT_QOS["event_id_max_value"])
        .open_or_create()
    )


def create_publisher(pubsub):
    """A publisher as the runtime creates them: 2 loaned samples at most, DiscardData."""
    import iceoryx2 as iox2

    return (
        pubsub.publisher_builder()
        .max_loaned_samples(COMMAND_QOS["publisher_max_loaned_samples"])
        .backpressure_strategy(iox2.BackpressureStrategy.DiscardData)
        .create()
    )"#;
