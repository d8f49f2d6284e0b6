//! What of a message is compared, taken from the layout table of the contract
//! ([`swarm_runtime::wire::layout`]): every primitive field by its column name (the names of
//! `swarm export`, [`schema::column_names`]), less the padding and the fields on the
//! publisher's CLOCK_MONOTONIC (publish stamps, the controller's compute time), which no two
//! runs share. A payload's one array of nested messages (truth's robots, neighbours' table) is
//! compared up to the message's `count`.

use swarm_runtime::wire::layout::{FieldType, Layout, Scalar};
use swarm_runtime::wire::schema::{ros_fields, ros_name, Value};

/// The clock of the fields that are wall time, never compared.
const WALL_CLOCK: &str = "CLOCK_MONOTONIC";

/// One primitive field: its column name, byte offset in the payload, type.
#[derive(Debug, Clone)]
pub struct Column {
    pub name: String,
    pub offset: usize,
    pub scalar: Scalar,
}

/// The compared columns of a payload.
#[derive(Debug, Clone)]
pub struct Columns {
    pub fixed: Vec<Column>,
    /// The nested array: its name, offset, element size, capacity and element columns.
    pub array: Option<Array>,
    /// Offset of the `count` field that says how many array elements are valid.
    pub count: Option<usize>,
}

/// A payload's array of nested messages.
#[derive(Debug, Clone)]
pub struct Array {
    pub name: String,
    pub offset: usize,
    pub elem_size: usize,
    pub capacity: usize,
    pub columns: Vec<Column>,
}

fn skip(name: &str, clock: &str) -> bool {
    clock == WALL_CLOCK || name == "pad" || name.ends_with(".pad")
}

fn suffix(n: usize, i: usize) -> String {
    match (n, i) {
        (2, 0) => "x".into(),
        (2, 1) => "y".into(),
        _ => i.to_string(),
    }
}

fn walk(l: &'static Layout, prefix: &str, base: usize, out: &mut Vec<Column>, array: &mut Option<Array>) {
    for f in ros_fields(l) {
        let name = if prefix.is_empty() { ros_name(f).to_string() } else { format!("{prefix}.{}", ros_name(f)) };
        if skip(&name, f.clock) {
            continue;
        }
        let offset = base + f.offset;
        match f.ty {
            FieldType::Scalar(scalar) => out.push(Column { name, offset, scalar }),
            FieldType::ScalarArray(scalar, n) => out.extend((0..n).map(|i| Column {
                name: format!("{name}_{}", suffix(n, i)),
                offset: offset + i * scalar.size(),
                scalar,
            })),
            FieldType::Struct(d) => walk(d, &name, offset, out, array),
            FieldType::StructArray(d, n, _) => {
                let mut columns = Vec::new();
                walk(d, "", 0, &mut columns, &mut None);
                *array = Some(Array { name, offset, elem_size: d.size, capacity: n, columns });
            }
        }
    }
}

impl Columns {
    /// The compared columns of the payload laid out as `l`.
    pub fn of(l: &'static Layout) -> Self {
        let mut fixed = Vec::new();
        let mut array = None;
        walk(l, "", 0, &mut fixed, &mut array);
        let count = fixed.iter().find(|c| c.name == "count").map(|c| c.offset);
        Columns { fixed, array, count }
    }

    /// Valid array elements of the payload `b` (its `count`, at most the capacity).
    pub fn valid(&self, b: &[u8]) -> usize {
        let cap = self.array.as_ref().map_or(0, |a| a.capacity);
        match self.count {
            Some(o) => (u32::from_le_bytes(b[o..o + 4].try_into().expect("4 bytes")) as usize).min(cap),
            None => cap,
        }
    }

    /// Every column name a tolerance may name: the fixed ones and `ARRAY.COLUMN`.
    pub fn names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.fixed.iter().map(|c| c.name.clone()).collect();
        if let Some(a) = &self.array {
            v.extend(a.columns.iter().map(|c| format!("{}.{}", a.name, c.name)));
        }
        v
    }
}

/// The value of column `c` of the payload bytes `b` (offset `base` of an array element).
pub fn value(b: &[u8], base: usize, c: &Column) -> Value {
    let at = base + c.offset;
    match c.scalar {
        Scalar::U32 => Value::U32(u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))),
        Scalar::U64 => Value::U64(u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))),
        Scalar::F64 => Value::F64(f64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))),
    }
}

/// How far apart two values are: `None` when equal (bit for bit), else the absolute
/// difference (infinite when either is NaN or infinite).
pub fn distance(a: Value, b: Value) -> Option<f64> {
    match (a, b) {
        (Value::F64(x), Value::F64(y)) if x.to_bits() == y.to_bits() => None,
        (Value::F64(x), Value::F64(y)) => Some(match (x - y).abs() {
            d if d.is_finite() => d,
            _ => f64::INFINITY,
        }),
        (Value::U32(x), Value::U32(y)) => (x != y).then(|| x.abs_diff(y) as f64),
        (Value::U64(x), Value::U64(y)) => (x != y).then(|| x.abs_diff(y) as f64),
        _ => Some(f64::INFINITY),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::{Command, Neighbors, Truth};
    use swarm_runtime::wire::Payload;

    #[test]
    fn wall_clock_fields_and_padding_are_left_out() {
        let c = Columns::of(Command::LAYOUT);
        let names = c.names();
        assert!(names.contains(&"header.seq".to_string()) && names.contains(&"a_c_y".to_string()), "{names:?}");
        for gone in ["header.publish_time_ns", "odom_publish_time_ns", "nbr_publish_time_ns", "compute_ns", "pad"] {
            assert!(!names.iter().any(|n| n == gone), "{gone} in {names:?}");
        }
        let n = Columns::of(Neighbors::LAYOUT);
        assert_eq!(n.array.as_ref().map(|a| (a.name.as_str(), a.capacity)), Some(("rel", 32)));
        assert!(n.names().contains(&"rel.v_x".to_string()));
        let t = Columns::of(Truth::LAYOUT);
        assert!(t.names().contains(&"robots.drift_y".to_string()) && t.count.is_some());
    }

    #[test]
    fn distances() {
        assert_eq!(distance(Value::F64(1.0), Value::F64(1.0)), None);
        assert_eq!(distance(Value::F64(f64::NAN), Value::F64(f64::NAN)), None);
        assert_eq!(distance(Value::F64(1.0), Value::F64(f64::NAN)), Some(f64::INFINITY));
        assert_eq!(distance(Value::U64(3), Value::U64(10)), Some(7.0));
        assert_eq!(distance(Value::F64(0.5), Value::F64(0.25)), Some(0.25));
    }
}
