//! `swarm diff RUN_A RUN_B`: what differs between two recordings, stream by stream.
//!
//! The streams are the contract's (truth, then per robot odometry, neighbours, command), named
//! as in `swarm sim`'s tick-by-tick check (`world/truth`, `robot/3/command`); messages are paired
//! by their index in the stream. Each message is compared field by field through the layout
//! table ([`columns`]: everything but padding and the wall-clock stamps), a floating-point field
//! within its tolerance ([`Tolerances`]) counting as equal. Per stream: the messages on each side,
//! how many pairs differ, the first difference (message index, sample time, field, both values)
//! and the largest absolute difference per field. Beside that, the two runs' `summary.json` and
//! `latency.json` figures side by side ([`side_by_side`]), when run directories were given.
//! The verdict is the streams': equal when no stream differs.

pub mod columns;
mod print;
mod tolerance;

use std::collections::BTreeMap;

use serde::Serialize;
use swarm_record::{Recording, TruthSample};
use swarm_runtime::wire::layout::{as_bytes, Payload};
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, Truth, MAX_ROBOTS};

pub use print::print_text;
pub use tolerance::{Tolerance, Tolerances};

use crate::source::Source;
use columns::{distance, value, Columns};

/// The first place two streams differ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FirstDifference {
    /// Index of the message in its stream.
    pub index: usize,
    /// Sample time of A's message (ns), if it has one there.
    pub t_ns: Option<u64>,
    /// The column (`a_c_x`, `rel[2].p_y`), or `number of messages`.
    pub field: String,
    pub a: String,
    pub b: String,
}

/// One stream compared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StreamDiff {
    /// `world/truth`, `robot/3/command`.
    pub stream: String,
    pub messages_a: usize,
    pub messages_b: usize,
    /// Paired messages that differ (beyond tolerance).
    pub differing: usize,
    pub first: Option<FirstDifference>,
    /// Largest absolute difference per column (array columns without the element index:
    /// `rel.p_x`), over every pair, of the columns that differ at all (within tolerance too).
    pub max_abs: BTreeMap<String, f64>,
}

impl StreamDiff {
    /// Whether the stream differs (beyond tolerance, or in its number of messages).
    pub fn differs(&self) -> bool {
        self.first.is_some()
    }
}

/// A number or text of the two runs' result files.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figure {
    /// `summary.collisions`, `latency.swarm.sensor_to_command.p99_us`.
    pub name: String,
    pub a: serde_json::Value,
    pub b: serde_json::Value,
    /// `b − a` for numbers.
    pub delta: Option<f64>,
}

/// The comparison of two recordings.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub a: String,
    pub b: String,
    pub a_run: String,
    pub b_run: String,
    pub equal: bool,
    pub streams_compared: usize,
    pub streams_differing: usize,
    pub streams: Vec<StreamDiff>,
    /// Largest absolute difference per payload and column over all its streams
    /// (`command.a_c_x`).
    pub max_abs: BTreeMap<String, f64>,
    pub figures: Vec<Figure>,
}

/// Compares two opened recordings.
pub fn diff(a: &Source, b: &Source, tol: &Tolerances) -> Report {
    let streams = compare_recordings(&a.rec, &b.rec, tol);
    let mut max_abs = BTreeMap::new();
    for s in &streams {
        let kind = s.stream.rsplit('/').next().unwrap_or("truth");
        for (k, v) in &s.max_abs {
            let e = max_abs.entry(format!("{kind}.{k}")).or_insert(0.0f64);
            *e = e.max(*v);
        }
    }
    let differing = streams.iter().filter(|s| s.differs()).count();
    Report {
        a: a.path.display().to_string(),
        b: b.path.display().to_string(),
        a_run: a.describe(),
        b_run: b.describe(),
        equal: differing == 0,
        streams_compared: streams.len(),
        streams_differing: differing,
        streams,
        max_abs,
        figures: side_by_side(a, b),
    }
}

/// Every stream of two recordings compared (truth, then per robot odometry, neighbours,
/// command; a stream only one side has is compared with an empty one).
pub fn compare_recordings(a: &Recording, b: &Recording, tol: &Tolerances) -> Vec<StreamDiff> {
    let mut out = Vec::new();
    if !(a.truth.is_empty() && b.truth.is_empty()) {
        let (ta, tb) = (truths(&a.truth), truths(&b.truth));
        out.push(compare_stream::<Truth>("world/truth", "truth", &ta, &tb, tol));
    }
    let robots = a.robots().max(b.robots()).min(MAX_ROBOTS);
    fn of<T>(v: &[Vec<T>], i: usize) -> &[T] {
        v.get(i).map_or(&[], |s| &s[..])
    }
    for i in 0..robots {
        let (oa, ob) = (of(&a.odometry, i), of(&b.odometry, i));
        if !(oa.is_empty() && ob.is_empty()) {
            out.push(compare_stream::<Odometry>(&format!("robot/{i}/odometry"), "odometry", oa, ob, tol));
        }
        let (na, nb) = (of(&a.neighbors, i), of(&b.neighbors, i));
        if !(na.is_empty() && nb.is_empty()) {
            out.push(compare_stream::<Neighbors>(&format!("robot/{i}/neighbors"), "neighbors", na, nb, tol));
        }
        let (ca, cb) = (of(&a.commands, i), of(&b.commands, i));
        if !(ca.is_empty() && cb.is_empty()) {
            out.push(compare_stream::<Command>(&format!("robot/{i}/command"), "command", ca, cb, tol));
        }
    }
    out
}

/// The recorded truth samples as payloads (their robot tables filled up to `count`).
fn truths(v: &[TruthSample]) -> Vec<Truth> {
    v.iter()
        .map(|s| {
            let mut t = Truth { header: s.header, count: s.robots.len() as u32, ..Default::default() };
            t.robots[..s.robots.len()].copy_from_slice(&s.robots);
            t
        })
        .collect()
}

/// What a payload says about its sample time.
trait Stamped: Payload + Copy {
    fn t_ns(&self) -> u64;
}

macro_rules! stamped {
    ($($t:ty),*) => {$(
        impl Stamped for $t {
            fn t_ns(&self) -> u64 {
                self.header.sample_time_ns
            }
        }
    )*};
}
stamped!(Truth, Odometry, Neighbors, Command);

fn compare_stream<T: Stamped>(name: &str, kind: &str, a: &[T], b: &[T], tol: &Tolerances) -> StreamDiff {
    let cols = Columns::of(T::LAYOUT);
    let tols = tol.for_payload(kind, &cols);
    let mut d = StreamDiff {
        stream: name.into(),
        messages_a: a.len(),
        messages_b: b.len(),
        differing: 0,
        first: None,
        max_abs: BTreeMap::new(),
    };
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        let (bx, by) = (as_bytes(x), as_bytes(y));
        if bx == by {
            continue;
        }
        let mut first: Option<(String, String, String)> = None;
        let mut note = |name: String, column: &str, dist: f64, vx, vy, tolerance: f64| {
            let e = d.max_abs.entry(column.to_string()).or_insert(0.0);
            *e = e.max(dist);
            if dist > tolerance && first.is_none() {
                first = Some((name, format!("{vx}"), format!("{vy}")));
            }
        };
        for (c, t) in cols.fixed.iter().zip(&tols.fixed) {
            let (vx, vy) = (value(bx, 0, c), value(by, 0, c));
            if let Some(dist) = distance(vx, vy) {
                note(c.name.clone(), &c.name, dist, vx, vy, *t);
            }
        }
        if let Some(arr) = &cols.array {
            for j in 0..cols.valid(bx).min(cols.valid(by)) {
                let base = arr.offset + j * arr.elem_size;
                for (c, t) in arr.columns.iter().zip(&tols.array) {
                    let (vx, vy) = (value(bx, base, c), value(by, base, c));
                    if let Some(dist) = distance(vx, vy) {
                        let column = format!("{}.{}", arr.name, c.name);
                        note(format!("{}[{j}].{}", arr.name, c.name), &column, dist, vx, vy, *t);
                    }
                }
            }
        }
        if let Some((field, va, vb)) = first {
            d.differing += 1;
            if d.first.is_none() {
                d.first = Some(FirstDifference { index: k, t_ns: Some(x.t_ns()), field, a: va, b: vb });
            }
        }
    }
    if d.first.is_none() && a.len() != b.len() {
        d.first = Some(FirstDifference {
            index: a.len().min(b.len()),
            t_ns: a.get(b.len()).or(b.get(a.len())).map(|m| m.t_ns()),
            field: "number of messages".into(),
            a: a.len().to_string(),
            b: b.len().to_string(),
        });
    }
    d
}

/// The result files of the two runs side by side: every number (and text) of `summary.json`
/// and of `latency.json`'s swarm-wide figures that both have, in file order.
pub fn side_by_side(a: &Source, b: &Source) -> Vec<Figure> {
    let (Some(da), Some(db)) = (&a.run_dir, &b.run_dir) else { return Vec::new() };
    let mut out = Vec::new();
    for (file, prefix) in [("summary.json", "summary"), ("latency.json", "latency")] {
        let (Some(ja), Some(jb)) = (read_json(&da.join(file)), read_json(&db.join(file))) else { continue };
        let mut la = Vec::new();
        leaves(&ja, prefix, 0, &mut la);
        let mut lb = BTreeMap::new();
        let mut v = Vec::new();
        leaves(&jb, prefix, 0, &mut v);
        lb.extend(v);
        for (name, x) in la {
            let Some(y) = lb.get(&name) else { continue };
            let delta = x.as_f64().zip(y.as_f64()).map(|(x, y)| y - x);
            out.push(Figure { name, a: x, b: y.clone(), delta });
        }
    }
    out
}

/// Longest result file read for the side-by-side figures (a run's files are a few kB).
const MAX_RESULT_FILE: u64 = 4 << 20;

fn read_json(p: &std::path::Path) -> Option<serde_json::Value> {
    let meta = std::fs::metadata(p).ok()?;
    if meta.len() > MAX_RESULT_FILE {
        return None;
    }
    serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()
}

/// The scalar leaves of `v` (numbers, texts, booleans) with their dotted paths; arrays and
/// objects deeper than 3 levels (per-robot tables) are left out.
fn leaves(v: &serde_json::Value, path: &str, depth: usize, out: &mut Vec<(String, serde_json::Value)>) {
    match v {
        serde_json::Value::Object(m) if depth < 3 => {
            for (k, x) in m {
                leaves(x, &format!("{path}.{k}"), depth + 1, out);
            }
        }
        serde_json::Value::Number(_) | serde_json::Value::String(_) | serde_json::Value::Bool(_) => {
            out.push((path.to_string(), v.clone()))
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests;
