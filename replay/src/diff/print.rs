//! The text form of a [`Report`] (`swarm diff` without `--json`).

use std::io::{self, Write};

use super::{Figure, Report};

/// Streams whose first difference is printed at most (the rest are counted).
const MAX_STREAM_LINES: usize = 40;

fn at(t_ns: Option<u64>) -> String {
    t_ns.map_or(String::new(), |t| format!(" (t = {:.3} s)", t as f64 * 1e-9))
}

fn value(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(x) if n.is_f64() => format!("{x:.6}"),
            _ => n.to_string(),
        },
        serde_json::Value::String(s) => s.chars().take(24).collect(),
        other => other.to_string(),
    }
}

fn figure_line(f: &Figure) -> String {
    let delta = match f.delta {
        Some(d) if d != 0.0 => format!("{d:+.6}"),
        Some(_) => "=".into(),
        None if f.a == f.b => "=".into(),
        None => "differs".into(),
    };
    format!("  {:<44} {:>18} {:>18}   {delta}", f.name, value(&f.a), value(&f.b))
}

/// Writes the report: the two inputs, each differing stream's counts and first difference, the
/// largest absolute differences, the result files side by side, the verdict.
pub fn print_text(r: &Report, out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "A  {}  ({})", r.a, r.a_run)?;
    writeln!(out, "B  {}  ({})", r.b, r.b_run)?;
    writeln!(out, "streams: {} compared, {} differ", r.streams_compared, r.streams_differing)?;
    for s in r.streams.iter().filter(|s| s.differs()).take(MAX_STREAM_LINES) {
        let f = s.first.as_ref().expect("differs");
        writeln!(
            out,
            "  {}: {} of {} paired messages differ (A {} messages, B {}); first: message #{}{}: {}: A {} vs B {}",
            s.stream,
            s.differing,
            s.messages_a.min(s.messages_b),
            s.messages_a,
            s.messages_b,
            f.index,
            at(f.t_ns),
            f.field,
            f.a,
            f.b
        )?;
    }
    if r.streams_differing > MAX_STREAM_LINES {
        writeln!(out, "  … {} more streams differ (--json lists them all)", r.streams_differing - MAX_STREAM_LINES)?;
    }
    let nonzero: Vec<_> = r.max_abs.iter().filter(|(_, v)| **v > 0.0).collect();
    if !nonzero.is_empty() {
        writeln!(out, "largest absolute difference per field:")?;
        for (k, v) in nonzero {
            writeln!(out, "  {k:<44} {v:.3e}")?;
        }
    }
    if !r.figures.is_empty() {
        writeln!(out, "results side by side:{:>33} {:>18} {:>18}   B − A", "", "A", "B")?;
        for f in &r.figures {
            writeln!(out, "{}", figure_line(f))?;
        }
    }
    if r.equal {
        writeln!(out, "equal: every stream's messages are the same (within the tolerances given)")
    } else {
        writeln!(out, "different: {} of {} streams differ", r.streams_differing, r.streams_compared)
    }
}
