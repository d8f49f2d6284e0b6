//! A payload as an ordered tree of named values, read from its bytes through the contract's
//! layout table ([`Payload::LAYOUT`]): every payload kind decodes the same way, fields in layout
//! order (the header first), padding left out, and arrays of records cut to the payload's
//! `count` (the valid entries, as in the recordings).

use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use serde_json::Value;
use swarm_runtime::wire::layout::{as_bytes, FieldType, Layout, Scalar};
use swarm_runtime::wire::Payload;

/// A decoded value: a number, a list, or a record of named fields in layout order.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Leaf(Value),
    List(Vec<Decoded>),
    Record(Vec<(&'static str, Decoded)>),
}

impl Serialize for Decoded {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Decoded::Leaf(v) => v.serialize(s),
            Decoded::List(items) => {
                let mut seq = s.serialize_seq(Some(items.len()))?;
                for i in items {
                    seq.serialize_element(i)?;
                }
                seq.end()
            }
            Decoded::Record(fields) => {
                let mut map = s.serialize_map(Some(fields.len()))?;
                for (k, v) in fields {
                    map.serialize_entry(k, v)?;
                }
                map.end()
            }
        }
    }
}

fn scalar(b: &[u8], at: usize, s: Scalar) -> Value {
    let word = |n: usize| -> [u8; 8] {
        let mut w = [0u8; 8];
        w[..n].copy_from_slice(&b[at..at + n]);
        w
    };
    match s {
        Scalar::U32 => Value::from(u32::from_ne_bytes(word(4)[..4].try_into().expect("4 bytes"))),
        Scalar::U64 => Value::from(u64::from_ne_bytes(word(8))),
        // a NaN or infinity (not JSON) shows as null
        Scalar::F64 => serde_json::Number::from_f64(f64::from_ne_bytes(word(8))).map_or(Value::Null, Value::Number),
    }
}

/// The record of layout `l` at byte `base` of `b` (`b` holds at least `base + l.size` bytes).
fn record(l: &Layout, b: &[u8], base: usize) -> Decoded {
    let count = l.field("count").filter(|f| f.ty == FieldType::Scalar(Scalar::U32)).map(|f| {
        let at = base + f.offset;
        u32::from_ne_bytes(b[at..at + 4].try_into().expect("4 bytes")) as usize
    });
    let mut out = Vec::with_capacity(l.fields.len());
    for f in l.fields.iter().filter(|f| !f.name.starts_with('_')) {
        let at = base + f.offset;
        let v = match f.ty {
            FieldType::Scalar(s) => Decoded::Leaf(scalar(b, at, s)),
            FieldType::ScalarArray(s, n) => {
                Decoded::List((0..n).map(|k| Decoded::Leaf(scalar(b, at + k * s.size(), s))).collect())
            }
            FieldType::Struct(d) => record(d, b, at),
            FieldType::StructArray(d, n, _) => {
                let valid = count.map_or(n, |c| c.min(n));
                Decoded::List((0..valid).map(|k| record(d, b, at + k * d.size)).collect())
            }
        };
        out.push((f.name, v));
    }
    Decoded::Record(out)
}

/// `v` decoded through its layout.
pub fn decode<T: Payload>(v: &T) -> Decoded {
    record(T::LAYOUT, as_bytes(v), 0)
}

impl Decoded {
    /// The record with one more field at its end (nothing for a non-record).
    pub fn with(mut self, name: &'static str, v: Value) -> Self {
        if let Decoded::Record(f) = &mut self {
            f.push((name, Decoded::Leaf(v)));
        }
        self
    }

    /// The field `name` of a record.
    pub fn get(&self, name: &str) -> Option<&Decoded> {
        match self {
            Decoded::Record(f) => f.iter().find(|(k, _)| *k == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// As JSON on one line, fields in order.
    pub fn json(&self) -> String {
        serde_json::to_string(self).expect("a decoded payload serialises")
    }

    /// On one line, `ros2 topic echo` style: `[1, 2]`, `{p: [0.5, 1.0], v: [0.0, 0.0]}`.
    pub fn inline(&self) -> String {
        match self {
            Decoded::Leaf(v) => v.to_string(),
            Decoded::List(a) => format!("[{}]", a.iter().map(Decoded::inline).collect::<Vec<_>>().join(", ")),
            Decoded::Record(f) => {
                format!("{{{}}}", f.iter().map(|(k, v)| format!("{k}: {}", v.inline())).collect::<Vec<_>>().join(", "))
            }
        }
    }

    /// As YAML-like text: one field per line, nested records indented, lists of records as
    /// `- {…}` rows.
    pub fn yaml(&self, indent: usize) -> String {
        let pad = " ".repeat(indent);
        let mut out = String::new();
        if let Decoded::Record(f) = self {
            for (k, val) in f {
                match val {
                    Decoded::Record(_) => out.push_str(&format!("{pad}{k}:\n{}", val.yaml(indent + 2))),
                    Decoded::List(rows) if rows.iter().any(|r| matches!(r, Decoded::Record(_))) => {
                        out.push_str(&format!("{pad}{k}:\n"));
                        for row in rows {
                            out.push_str(&format!("{pad}  - {}\n", row.inline()));
                        }
                    }
                    _ => out.push_str(&format!("{pad}{k}: {}\n", val.inline())),
                }
            }
        }
        out
    }

    /// The part at the dotted `path` (field names, list indexes); an error naming what there is
    /// when a step is missing.
    pub fn select(&self, path: &str) -> anyhow::Result<&Decoded> {
        let mut cur = self;
        for step in path.split('.') {
            let next = match cur {
                Decoded::Record(_) => cur.get(step),
                Decoded::List(a) => step.parse::<usize>().ok().and_then(|i| a.get(i)),
                Decoded::Leaf(_) => None,
            };
            cur = next.ok_or_else(|| {
                let there = match cur {
                    Decoded::Record(f) => f.iter().map(|(k, _)| *k).collect::<Vec<_>>().join(", "),
                    Decoded::List(a) => format!("indexes 0..{}", a.len()),
                    Decoded::Leaf(_) => "nothing (a plain value)".into(),
                };
                anyhow::anyhow!("--field {path}: no `{step}` here; there is {there}")
            })?;
        }
        Ok(cur)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::{Command, Neighbors, RunInfo, Truth, NEIGHBOR_CAPACITY};

    fn keys(d: &Decoded) -> Vec<&'static str> {
        match d {
            Decoded::Record(f) => f.iter().map(|(k, _)| *k).collect(),
            _ => vec![],
        }
    }

    #[test]
    fn fields_come_in_layout_order_header_first_without_padding() {
        let c = decode(&Command { odom_seq: 7, ..Default::default() });
        let k = keys(&c);
        assert_eq!(k[0], "header");
        assert_eq!(&k[1..4], ["a_c", "v_c", "odom_seq"]);
        assert_eq!(k.last(), Some(&"flags"));
        assert!(!k.iter().any(|k| k.starts_with('_')), "{k:?}");
        assert_eq!(keys(c.get("header").unwrap()), ["seq", "sample_time_ns", "publish_time_ns", "source"]);
        let j = c.json();
        assert!(j.starts_with("{\"header\":{\"seq\":0,") && j.contains("\"odom_seq\":7"), "{j}");
        let info = decode(&RunInfo { t0_ns: 5, dt_ns: 1_000_000, robots: 6, mode: 1, ..Default::default() });
        assert_eq!(
            keys(&info),
            ["header", "t0_ns", "dt_ns", "control_period_ns", "total_steps", "r_d", "robots", "mode"]
        );
        assert_eq!(info.select("robots").unwrap().inline(), "6");
    }

    #[test]
    fn record_lists_are_cut_to_count_and_select_names_what_is_there() {
        let mut n = Neighbors { count: 2, ..Default::default() };
        n.rel[0].p = [0.5, -0.25];
        let d = decode(&n);
        assert!(matches!(d.get("rel"), Some(Decoded::List(r)) if r.len() == 2));
        assert_eq!(d.select("rel.0.p.1").unwrap().inline(), "-0.25");
        let e = d.select("rel.0.q").unwrap_err().to_string();
        assert!(e.contains("no `q`") && e.contains("p, v"), "{e}");
        n.count = 1000;
        assert!(matches!(decode(&n).get("rel"), Some(Decoded::List(r)) if r.len() == NEIGHBOR_CAPACITY));
        let t = Truth { count: 3, ..Default::default() };
        let d = decode(&t);
        assert!(matches!(d.get("robots"), Some(Decoded::List(r)) if r.len() == 3));
        assert!(d
            .yaml(0)
            .contains("robots:\n  - {p: [0.0, 0.0], v: [0.0, 0.0], a: [0.0, 0.0], drift: [0.0, 0.0], active: 0}\n"));
        assert!(d.yaml(0).starts_with("header:\n  seq: 0\n"), "{}", d.yaml(0));
    }
}
