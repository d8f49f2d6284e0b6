//! The message contract as data: every payload of [`crate::msg`] with each field's type, offset,
//! size, unit, frame and clock (offsets and sizes taken from the Rust types with `offset_of!` /
//! `size_of`), and generators for the C header (`contract/swarm_msgs.h`), the Python `ctypes`
//! module (`examples/python/swarm_msgs.py`) and the tables of `docs/CONTRACT.md`
//! (`swarm contract --c | --python | --markdown`).
//!
//! The generated files are committed; a test checks that they equal the generator's output and
//! that gcc's `sizeof`/`offsetof` and Python's `ctypes` agree with the Rust layout.

use core::mem::{align_of, offset_of, size_of};
use std::fmt::Write as _;

use iceoryx2::prelude::ZeroCopySend;

use crate::ipc::services::{
    PubSubQos, EVENT_QOS, NEIGHBORS_QOS, ODOMETRY_QOS, PUBLISHER_MAX_LOANED_SAMPLES, RECORDER_PROGRESS_QOS,
    RECORDER_PROGRESS_SERVICE, RECORDER_WAKE_SERVICE, ROBOT_TOPIC_QOS, TRUTH_QOS,
};
use crate::ipc::{DEFAULT_DOMAIN, DOMAIN_ROOT_BASE, MAX_DOMAIN_LEN, TRUTH_SERVICE};
use crate::msg::*;

/// The iceoryx2 version every participant must use, exactly (iceoryx2 refuses other versions).
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// A primitive field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    U32,
    U64,
    F64,
}

impl Scalar {
    /// The C type.
    pub fn c(self) -> &'static str {
        match self {
            Scalar::U32 => "uint32_t",
            Scalar::U64 => "uint64_t",
            Scalar::F64 => "double",
        }
    }
    /// The Python ctypes type.
    pub fn py(self) -> &'static str {
        match self {
            Scalar::U32 => "ctypes.c_uint32",
            Scalar::U64 => "ctypes.c_uint64",
            Scalar::F64 => "ctypes.c_double",
        }
    }
    /// The Rust type.
    pub fn rust(self) -> &'static str {
        match self {
            Scalar::U32 => "u32",
            Scalar::U64 => "u64",
            Scalar::F64 => "f64",
        }
    }
}

/// A field's type: a scalar, another payload struct, or a fixed array of either.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    Scalar(Scalar),
    /// `[scalar; n]`; `len_const` names the length constant if it has one.
    ScalarArray(Scalar, usize),
    /// A struct of this contract, by its Rust name.
    Struct(&'static str),
    /// `[struct; n]` with the name of the length constant.
    StructArray(&'static str, usize, &'static str),
}

impl FieldType {
    /// As written in the document (`f64[2]`, `RobotTruth[MAX_ROBOTS = 128]`).
    pub fn doc(&self) -> String {
        match *self {
            FieldType::Scalar(s) => s.rust().into(),
            FieldType::ScalarArray(s, n) => format!("{}[{n}]", s.rust()),
            FieldType::Struct(n) => n.into(),
            FieldType::StructArray(t, n, c) => format!("{t}[{c} = {n}]"),
        }
    }
}

/// One field of a payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub ty: FieldType,
    /// Byte offset from the start of the struct.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// SI unit, or `—`.
    pub unit: &'static str,
    /// Reference frame of vectors, or `—`.
    pub frame: &'static str,
    /// Clock of times, or `—`.
    pub clock: &'static str,
    /// What it means.
    pub doc: &'static str,
}

/// One payload struct.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Payload {
    /// Rust name (`Truth`); the C name is `Swarm` + this, the Python class this.
    pub name: &'static str,
    /// iceoryx2 type name (`swarm::Truth`), from the Rust type.
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    /// What it is.
    pub doc: &'static str,
    pub fields: Vec<Field>,
}

impl Payload {
    /// Name of the C struct.
    pub fn c_name(&self) -> String {
        format!("Swarm{}", self.name)
    }
}

fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` only returns the static string given by `#[type_name]`.
    unsafe { <T as ZeroCopySend>::type_name() }
}

macro_rules! field {
    ($t:ty, $f:ident, $ty:expr, $unit:expr, $frame:expr, $clock:expr, $doc:expr) => {
        Field {
            name: stringify!($f),
            ty: $ty,
            offset: offset_of!($t, $f),
            size: core::mem::size_of_val(&<$t as Default>::default().$f),
            unit: $unit,
            frame: $frame,
            clock: $clock,
            doc: $doc,
        }
    };
}

const NONE: &str = "—";
const WORLD: &str = "world";
const SIM: &str = "simulated";
const MONO: &str = "CLOCK_MONOTONIC";

/// Every payload of the contract, inner structs first.
pub fn payloads() -> Vec<Payload> {
    use self::Scalar::{F64, U32, U64};
    use FieldType::Scalar as One;
    use FieldType::{ScalarArray, Struct, StructArray};
    let header = |doc: &'static str| Field {
        name: "header",
        ty: Struct("Header"),
        offset: 0,
        size: size_of::<Header>(),
        unit: NONE,
        frame: NONE,
        clock: NONE,
        doc,
    };
    vec![
        Payload {
            name: "Header",
            type_name: type_name::<Header>(),
            size: size_of::<Header>(),
            align: align_of::<Header>(),
            doc: "At the start of every payload.",
            fields: vec![
                field!(Header, seq, One(U64), NONE, NONE, NONE, "per-publisher sequence number: 0 for the first sample, +1 per sample"),
                field!(Header, sample_time_ns, One(U64), "ns", NONE, SIM, "time of the physical state the sample describes, t = k·dt since the run's start"),
                field!(Header, publish_time_ns, One(U64), "ns", NONE, MONO, "when the sample was published (the publishing host's CLOCK_MONOTONIC)"),
                field!(Header, source, One(U32), NONE, NONE, NONE, "robot index the sample belongs to (per-robot topics: must equal i), SOURCE_SWARM = 0xFFFFFFFF for truth"),
                field!(Header, _pad, One(U32), NONE, NONE, NONE, "padding, 0"),
            ],
        },
        Payload {
            name: "RobotTruth",
            type_name: type_name::<RobotTruth>(),
            size: size_of::<RobotTruth>(),
            align: align_of::<RobotTruth>(),
            doc: "One robot's ground truth (an entry of Truth.robots).",
            fields: vec![
                field!(RobotTruth, p, ScalarArray(F64, 2), "m", WORLD, NONE, "true position p = [x, y]"),
                field!(RobotTruth, v, ScalarArray(F64, 2), "m/s", WORLD, NONE, "true velocity v"),
                field!(RobotTruth, a, ScalarArray(F64, 2), "m/s²", WORLD, NONE, "acceleration applied over the step that follows this state"),
                field!(RobotTruth, drift, ScalarArray(F64, 2), "m", WORLD, NONE, "odometry drift p̂ − p"),
                field!(RobotTruth, active, One(U32), NONE, NONE, NONE, "FLAG_ACTIVE (1) while the robot has not passed the finishing line, else 0"),
                field!(RobotTruth, _pad, One(U32), NONE, NONE, NONE, "padding, 0"),
            ],
        },
        Payload {
            name: "Truth",
            type_name: type_name::<Truth>(),
            size: size_of::<Truth>(),
            align: align_of::<Truth>(),
            doc: "swarm/world/truth: every robot's true state at one physics step.",
            fields: vec![
                header("source = SOURCE_SWARM"),
                field!(Truth, count, One(U32), NONE, NONE, NONE, "valid entries in robots (= the scenario's robot count)"),
                field!(Truth, _pad, One(U32), NONE, NONE, NONE, "padding, 0"),
                field!(Truth, robots, StructArray("RobotTruth", MAX_ROBOTS, "MAX_ROBOTS"), NONE, NONE, NONE, "robot table, index = robot index; entries at and past count are zero"),
            ],
        },
        Payload {
            name: "Odometry",
            type_name: type_name::<Odometry>(),
            size: size_of::<Odometry>(),
            align: align_of::<Odometry>(),
            doc: "swarm/robot/{i}/odometry: robot i's own, drifting, estimate of its state.",
            fields: vec![
                header("source = i"),
                field!(Odometry, p_hat, ScalarArray(F64, 2), "m", WORLD, NONE, "estimated position p̂"),
                field!(Odometry, v_hat, ScalarArray(F64, 2), "m/s", WORLD, NONE, "estimated velocity v̂"),
                field!(Odometry, flags, One(U32), NONE, NONE, NONE, "FLAG_ACTIVE (1) while the robot has not passed the finishing line (the agent idles otherwise)"),
                field!(Odometry, _pad, One(U32), NONE, NONE, NONE, "padding, 0"),
            ],
        },
        Payload {
            name: "NeighborRel",
            type_name: type_name::<NeighborRel>(),
            size: size_of::<NeighborRel>(),
            align: align_of::<NeighborRel>(),
            doc: "One neighbour j of robot i: exact relative state, no identity of j (an entry of Neighbors.rel).",
            fields: vec![
                field!(NeighborRel, p, ScalarArray(F64, 2), "m", WORLD, NONE, "p̃_ij = p_i − p_j"),
                field!(NeighborRel, v, ScalarArray(F64, 2), "m/s", WORLD, NONE, "ṽ_ij = v_i − v_j"),
            ],
        },
        Payload {
            name: "Neighbors",
            type_name: type_name::<Neighbors>(),
            size: size_of::<Neighbors>(),
            align: align_of::<Neighbors>(),
            doc: "swarm/robot/{i}/neighbors: every other active robot within r_d of robot i, nearest first.",
            fields: vec![
                header("source = i"),
                field!(Neighbors, count, One(U32), NONE, NONE, NONE, "valid entries in rel, ≤ NEIGHBOR_CAPACITY"),
                field!(Neighbors, truncated, One(U32), NONE, NONE, NONE, "neighbours within r_d left out because the capacity was reached"),
                field!(Neighbors, rel, StructArray("NeighborRel", NEIGHBOR_CAPACITY, "NEIGHBOR_CAPACITY"), NONE, NONE, NONE, "neighbour table, nearest first; entries at and past count are zero"),
            ],
        },
        Payload {
            name: "Command",
            type_name: type_name::<Command>(),
            size: size_of::<Command>(),
            align: align_of::<Command>(),
            doc: "swarm/robot/{i}/command: robot i's control output for one control tick.",
            fields: vec![
                header("source = i; sample_time_ns = the control tick t it answers"),
                field!(Command, a_c, ScalarArray(F64, 2), "m/s²", WORLD, NONE, "acceleration command a_c (applied by the world, zero-order hold)"),
                field!(Command, v_c, ScalarArray(F64, 2), "m/s", WORLD, NONE, "velocity command v_c"),
                field!(Command, odom_seq, One(U64), NONE, NONE, NONE, "header.seq of the odometry sample used"),
                field!(Command, odom_sample_time_ns, One(U64), "ns", NONE, SIM, "sample time of the odometry sample used"),
                field!(Command, odom_publish_time_ns, One(U64), "ns", NONE, MONO, "publish time of the odometry sample used"),
                field!(Command, nbr_seq, One(U64), NONE, NONE, NONE, "header.seq of the neighbours sample used"),
                field!(Command, nbr_sample_time_ns, One(U64), "ns", NONE, SIM, "sample time of the neighbours sample used"),
                field!(Command, nbr_publish_time_ns, One(U64), "ns", NONE, MONO, "publish time of the neighbours sample used"),
                field!(Command, compute_ns, One(U64), "ns", NONE, MONO, "wall time the controller step took (a duration)"),
                field!(Command, flags, One(U32), NONE, NONE, NONE, "FLAG_IDLE (2), FLAG_FALLBACK_BRAKE (4), FLAG_FALLBACK_HOLD (8), else 0"),
                field!(Command, _pad, One(U32), NONE, NONE, NONE, "padding, 0"),
            ],
        },
        Payload {
            name: "RecorderProgress",
            type_name: type_name::<RecorderProgress>(),
            size: size_of::<RecorderProgress>(),
            align: align_of::<RecorderProgress>(),
            doc: "swarm/recorder/progress: how far the recorder has recorded (a lock-step world waits on it).",
            fields: vec![
                header("sample_time_ns = newest truth sample time before the recorder's last pass: all published before it is recorded"),
                field!(RecorderProgress, messages, One(U64), NONE, NONE, NONE, "messages written to the recording so far"),
                field!(RecorderProgress, lost, One(U64), NONE, NONE, NONE, "messages found missing so far (gaps in a publisher's sequence numbers)"),
            ],
        },
    ]
}

/// The integer constants of the contract, as (name, value, doc).
pub fn constants() -> Vec<(&'static str, u64, &'static str)> {
    vec![
        ("MAX_ROBOTS", MAX_ROBOTS as u64, "robots a Truth sample can carry"),
        ("NEIGHBOR_CAPACITY", NEIGHBOR_CAPACITY as u64, "neighbours a Neighbors sample can carry"),
        ("FLAG_ACTIVE", FLAG_ACTIVE as u64, "RobotTruth.active / Odometry.flags: not yet passed the finishing line"),
        ("FLAG_IDLE", FLAG_IDLE as u64, "Command.flags: the agent idles (its robot passed)"),
        (
            "FLAG_FALLBACK_BRAKE",
            FLAG_FALLBACK_BRAKE as u64,
            "Command.flags: fallback, neighbours unusable: v_c = 0, a_c = -k_v*v_hat",
        ),
        ("FLAG_FALLBACK_HOLD", FLAG_FALLBACK_HOLD as u64, "Command.flags: fallback, odometry unusable: a_c = 0"),
        ("SOURCE_SWARM", SOURCE_SWARM as u64, "Header.source of swarm-wide samples (truth)"),
    ]
}

/// The QoS of every publish-subscribe service: (C/Python name, services it applies to, QoS).
fn pubsub_qos() -> [(&'static str, &'static str, PubSubQos); 5] {
    [
        ("TRUTH_QOS", "`swarm/world/truth`", TRUTH_QOS),
        ("ODOMETRY_QOS", "`…/odometry`", ODOMETRY_QOS),
        ("NEIGHBORS_QOS", "`…/neighbors`", NEIGHBORS_QOS),
        ("COMMAND_QOS", "`…/command`", ROBOT_TOPIC_QOS),
        ("RECORDER_PROGRESS_QOS", "`swarm/recorder/progress`", RECORDER_PROGRESS_QOS),
    ]
}

fn qos_fields(q: &PubSubQos) -> [(&'static str, String); 8] {
    [
        ("max_publishers", q.max_publishers.to_string()),
        ("max_subscribers", q.max_subscribers.to_string()),
        ("max_nodes", q.max_nodes.to_string()),
        ("history_size", q.history_size.to_string()),
        ("subscriber_max_buffer_size", q.subscriber_max_buffer_size.to_string()),
        ("subscriber_max_borrowed_samples", q.subscriber_max_borrowed_samples.to_string()),
        ("publisher_max_loaned_samples", q.publisher_max_loaned_samples.to_string()),
        ("safe_overflow", q.safe_overflow.to_string()),
    ]
}

fn event_fields() -> [(&'static str, usize); 4] {
    [
        ("max_notifiers", EVENT_QOS.max_notifiers),
        ("max_listeners", EVENT_QOS.max_listeners),
        ("max_nodes", EVENT_QOS.max_nodes),
        ("event_id_max_value", EVENT_QOS.event_id_max_value),
    ]
}

const GENERATED: &str = "GENERATED by `swarm contract` from runtime/src/msg.rs, ipc/services.rs and ipc/domain.rs; do not edit (regenerate, a test checks it).";

/// The C header `contract/swarm_msgs.h` (C11 or C++11): the payload structs with
/// `IOX2_TYPE_NAME` (C++) / `SWARM_*_TYPE_NAME` (C) names, the constants, the QoS, the domain
/// naming and `static_assert`s of every size and offset.
pub fn c_header() -> String {
    let mut o = String::new();
    let w = &mut o;
    let _ = writeln!(w, "/* swarm message contract for C and C++ participants (iceoryx2 {ICEORYX2_VERSION}).");
    let _ = writeln!(w, " * {GENERATED}");
    let _ = writeln!(
        w,
        " * Units SI, vectors [x, y] in the world frame, times integer nanoseconds. See docs/CONTRACT.md. */"
    );
    let _ = writeln!(w, "#ifndef SWARM_MSGS_H\n#define SWARM_MSGS_H\n");
    let _ = writeln!(w, "#include <stddef.h>\n#include <stdint.h>\n#ifndef __cplusplus\n#include <assert.h>\n#endif\n");
    let _ = writeln!(w, "#ifdef __cplusplus\n#define SWARM_ALIGNOF(t) alignof(t)\n#else\n#define SWARM_ALIGNOF(t) _Alignof(t)\n#endif\n");
    let _ = writeln!(w, "#define SWARM_ICEORYX2_VERSION \"{ICEORYX2_VERSION}\"");
    for (n, v, d) in constants() {
        let _ = writeln!(w, "#define SWARM_{n} {v}u /* {d} */");
    }
    let _ = writeln!(w, "\n/* Services (an event service of the same name sits beside each topic for wake-ups). */");
    let _ = writeln!(w, "#define SWARM_TRUTH_SERVICE \"{TRUTH_SERVICE}\"");
    let _ = writeln!(
        w,
        "#define SWARM_ROBOT_SERVICE_FMT \"swarm/robot/%u/%s\" /* robot index, odometry|neighbors|command */"
    );
    let _ = writeln!(w, "#define SWARM_RECORDER_PROGRESS_SERVICE \"{RECORDER_PROGRESS_SERVICE}\"");
    let _ = writeln!(w, "#define SWARM_RECORDER_WAKE_SERVICE \"{RECORDER_WAKE_SERVICE}\" /* event only */");
    let _ = writeln!(
        w,
        "\n/* Domain: every process of a run sets iceoryx2 global.prefix and global.root-path to these. */"
    );
    let _ = writeln!(w, "#define SWARM_DEFAULT_DOMAIN \"{DEFAULT_DOMAIN}\"");
    let _ = writeln!(w, "#define SWARM_MAX_DOMAIN_LEN {MAX_DOMAIN_LEN}u");
    let _ = writeln!(w, "#define SWARM_DOMAIN_PREFIX_FMT \"swarm_%s.\" /* domain name */");
    let _ = writeln!(w, "#define SWARM_DOMAIN_ROOT_FMT \"{DOMAIN_ROOT_BASE}swarm_%s/\" /* domain name */");
    let _ = writeln!(w, "\n/* QoS: request exactly these (openers' values are minimums; safe overflow must match). */");
    for (name, _, q) in pubsub_qos() {
        for (f, v) in qos_fields(&q) {
            let v = if v == "true" {
                "1".to_string()
            } else if v == "false" {
                "0".to_string()
            } else {
                v
            };
            let _ = writeln!(w, "#define SWARM_{name}_{} {v}u", f.to_uppercase());
        }
    }
    for (f, v) in event_fields() {
        let _ = writeln!(w, "#define SWARM_EVENT_QOS_{} {v}u", f.to_uppercase());
    }
    let _ = writeln!(w, "#define SWARM_PUBLISHER_MAX_LOANED_SAMPLES {PUBLISHER_MAX_LOANED_SAMPLES}u");
    let _ = writeln!(w, "/* publishers: backpressure strategy DiscardData; no user header (\"()\"). */");
    for p in payloads() {
        let _ = writeln!(w, "\n/* {} */", p.doc);
        let _ = writeln!(w, "#define SWARM_{}_TYPE_NAME \"{}\"", p.name.to_uppercase(), p.type_name);
        let _ = writeln!(w, "typedef struct {} {{", p.c_name());
        let _ = writeln!(
            w,
            "#ifdef __cplusplus\n    static constexpr const char* IOX2_TYPE_NAME = \"{}\";\n#endif",
            p.type_name
        );
        for f in &p.fields {
            let decl = match f.ty {
                FieldType::Scalar(s) => format!("{} {}", s.c(), f.name),
                FieldType::ScalarArray(s, n) => format!("{} {}[{n}]", s.c(), f.name),
                FieldType::Struct(t) => format!("Swarm{t} {}", f.name),
                FieldType::StructArray(t, _, c) => format!("Swarm{t} {}[SWARM_{c}]", f.name),
            };
            let mut notes = vec![];
            if f.unit != NONE {
                notes.push(f.unit.to_string());
            }
            if f.frame != NONE {
                notes.push(format!("{} frame", f.frame));
            }
            if f.clock != NONE {
                notes.push(format!("{} clock", f.clock));
            }
            notes.push(f.doc.to_string());
            let _ = writeln!(w, "    {decl}; /* {} */", notes.join("; "));
        }
        let _ = writeln!(w, "}} {};", p.c_name());
        let _ = writeln!(
            w,
            "static_assert(sizeof({0}) == {1}, \"{0}: size\");\nstatic_assert(SWARM_ALIGNOF({0}) == {2}, \"{0}: alignment\");",
            p.c_name(),
            p.size,
            p.align
        );
        for f in &p.fields {
            let _ = writeln!(
                w,
                "static_assert(offsetof({0}, {1}) == {2}, \"{0}.{1}: offset\");",
                p.c_name(),
                f.name,
                f.offset
            );
        }
    }
    let _ = writeln!(w, "\n#endif /* SWARM_MSGS_H */");
    o
}

/// The Python module `examples/python/swarm_msgs.py`: ctypes structures with `type_name()`,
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
        let v = if n == "SOURCE_SWARM" { format!("0x{v:08X}") } else { v.to_string() };
        let _ = writeln!(w, "{n} = {v}  # {d}");
    }
    let _ = writeln!(
        w,
        "\nTRUTH_SERVICE = \"{TRUTH_SERVICE}\"\nRECORDER_PROGRESS_SERVICE = \"{RECORDER_PROGRESS_SERVICE}\""
    );
    let _ = writeln!(w, "RECORDER_WAKE_SERVICE = \"{RECORDER_WAKE_SERVICE}\"  # event only");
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
        for f in &p.fields {
            let ty = match f.ty {
                FieldType::Scalar(s) => s.py().to_string(),
                FieldType::ScalarArray(s, n) => format!("{} * {n}", s.py()),
                FieldType::Struct(t) => t.to_string(),
                FieldType::StructArray(t, _, c) => format!("{t} * {c}"),
            };
            let mut notes = vec![];
            if f.unit != NONE {
                notes.push(f.unit.to_string());
            }
            if f.frame != NONE {
                notes.push(format!("{} frame", f.frame));
            }
            if f.clock != NONE {
                notes.push(format!("{} clock", f.clock));
            }
            notes.push(f.doc.to_string());
            let _ = writeln!(w, "        (\"{}\", {ty}),  # {}", f.name, notes.join("; "));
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

/// The payload tables of `docs/CONTRACT.md` (between its GENERATED markers).
pub fn markdown() -> String {
    let mut o = String::new();
    let w = &mut o;
    for p in payloads() {
        let _ =
            writeln!(w, "### `{}` — type name `{}`, {} bytes, alignment {}\n", p.name, p.type_name, p.size, p.align);
        let _ = writeln!(w, "{}\n", p.doc);
        let _ = writeln!(w, "| field | type | offset | size | unit | frame | clock | meaning |");
        let _ = writeln!(w, "|---|---|---:|---:|---|---|---|---|");
        for f in &p.fields {
            let _ = writeln!(
                w,
                "| `{}` | `{}` | {} | {} | {} | {} | {} | {} |",
                f.name,
                f.ty.doc(),
                f.offset,
                f.size,
                f.unit,
                f.frame,
                f.clock,
                f.doc
            );
        }
        let _ = writeln!(w);
    }
    let _ = writeln!(w, "### Constants\n\n| name | value | meaning |\n|---|---:|---|");
    for (n, v, d) in constants() {
        let v = if n == "SOURCE_SWARM" { format!("0x{v:08X}") } else { v.to_string() };
        let _ = writeln!(w, "| `{n}` | {v} | {d} |");
    }
    let qos = pubsub_qos();
    let _ = writeln!(w, "\n### QoS\n");
    let _ = writeln!(w, "| setting | {} |", qos.iter().map(|q| q.1).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(w, "|---|{}", "---:|".repeat(qos.len()));
    let cols: Vec<_> = qos.iter().map(|q| qos_fields(&q.2)).collect();
    for (k, (f, _)) in cols[0].iter().enumerate() {
        let vals: Vec<&str> = cols.iter().map(|c| c[k].1.as_str()).collect();
        let _ = writeln!(w, "| `{f}` | {} |", vals.join(" | "));
    }
    let _ =
        writeln!(w, "\nEvent services (every topic's wake-up channel, same name):\n\n| setting | value |\n|---|---:|");
    for (f, v) in event_fields() {
        let _ = writeln!(w, "| `{f}` | {v} |");
    }
    o
}

/// Marker lines around the generated part of `docs/CONTRACT.md`.
pub const MARKDOWN_BEGIN: &str = "<!-- BEGIN GENERATED: swarm contract --markdown -->";
/// See [`MARKDOWN_BEGIN`].
pub const MARKDOWN_END: &str = "<!-- END GENERATED -->";

/// A C program that prints `NAME size align` for every payload and `NAME.field offset size` for
/// every field, using gcc's `sizeof`, `_Alignof` and `offsetof` (for the layout test).
pub fn c_layout_probe() -> String {
    let mut o = String::from("#include <stdio.h>\n#include \"swarm_msgs.h\"\nint main(void) {\n");
    for p in payloads() {
        let c = p.c_name();
        let _ = writeln!(o, "    printf(\"{} %zu %zu\\n\", sizeof({c}), (size_t)_Alignof({c}));", p.name);
        for f in &p.fields {
            let _ = writeln!(
                o,
                "    printf(\"{}.{} %zu %zu\\n\", offsetof({c}, {}), sizeof((({c}*)0)->{}));",
                p.name, f.name, f.name, f.name
            );
        }
    }
    o.push_str("    return 0;\n}\n");
    o
}

/// A Python program (importing `swarm_msgs` from its directory) that prints the same lines as
/// [`c_layout_probe`] from `ctypes`.
pub fn python_layout_probe() -> String {
    let mut o = String::from("import ctypes\nimport swarm_msgs as m\n");
    for p in payloads() {
        let _ = writeln!(o, "print(\"{0}\", ctypes.sizeof(m.{0}), ctypes.alignment(m.{0}))", p.name);
        for f in &p.fields {
            let _ = writeln!(o, "print(\"{0}.{1}\", m.{0}.{1}.offset, m.{0}.{1}.size)", p.name, f.name);
        }
    }
    o
}

/// The lines both probes must print, from the Rust types.
pub fn expected_layout_lines() -> Vec<String> {
    let mut v = Vec::new();
    for p in payloads() {
        v.push(format!("{} {} {}", p.name, p.size, p.align));
        for f in &p.fields {
            v.push(format!("{}.{} {} {}", p.name, f.name, f.offset, f.size));
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_tile_each_struct_without_gaps() {
        for p in payloads() {
            let mut at = 0;
            for f in &p.fields {
                assert_eq!(f.offset, at, "{}.{} starts at {} (expected {at}): a hidden gap", p.name, f.name, f.offset);
                at += f.size;
            }
            assert_eq!(at, p.size, "{}: fields cover {at} of {} bytes", p.name, p.size);
            assert!(p.type_name.starts_with("swarm::"), "{}", p.type_name);
        }
    }

    #[test]
    fn every_struct_field_refers_to_a_described_payload() {
        let ps = payloads();
        for p in &ps {
            for f in &p.fields {
                if let FieldType::Struct(t) | FieldType::StructArray(t, _, _) = f.ty {
                    let pos = ps.iter().position(|q| q.name == t).expect("described");
                    assert!(pos < ps.iter().position(|q| q.name == p.name).unwrap(), "{t} must come before {}", p.name);
                }
            }
        }
    }
}
