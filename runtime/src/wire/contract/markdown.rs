//! The payload, constant and QoS tables of `docs/CONTRACT.md`.

use std::fmt::Write as _;

use super::*;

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
        for f in p.fields {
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
        let v = constant_text(v);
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
