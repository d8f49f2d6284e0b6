//! The C header `contract/swarm_msgs.h`.

use std::fmt::Write as _;

use super::*;
use crate::wire::topics::{
    DEFAULT_DOMAIN, DOMAIN_ROOT_BASE, MAX_DOMAIN_LEN, PUBLISHER_MAX_LOANED_SAMPLES, RECORDER_PROGRESS_SERVICE,
    RECORDER_WAKE_SERVICE, RUN_INFO_SERVICE, TRUTH_SERVICE,
};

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
    let _ = writeln!(w, "#define SWARM_RUN_INFO_SERVICE \"{RUN_INFO_SERVICE}\"");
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
        for f in p.fields {
            let decl = match f.ty {
                FieldType::Scalar(s) => format!("{} {}", s.c(), f.name),
                FieldType::ScalarArray(s, n) => format!("{} {}[{n}]", s.c(), f.name),
                FieldType::Struct(t) => format!("Swarm{} {}", t.name, f.name),
                FieldType::StructArray(t, _, c) => format!("Swarm{} {}[SWARM_{c}]", t.name, f.name),
            };
            let _ = writeln!(w, "    {decl}; /* {} */", f.notes());
        }
        let _ = writeln!(w, "}} {};", p.c_name());
        let _ = writeln!(
            w,
            "static_assert(sizeof({0}) == {1}, \"{0}: size\");\nstatic_assert(SWARM_ALIGNOF({0}) == {2}, \"{0}: alignment\");",
            p.c_name(),
            p.size,
            p.align
        );
        for f in p.fields {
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
