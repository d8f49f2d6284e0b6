//! Self-describing schemas of the payloads, for recordings: ROS 1 message definitions
//! (`ros1msg`), produced from the layout table ([`crate::wire::layout`]) of [`crate::wire::msg`].
//!
//! The payloads are `#[repr(C)]`, little-endian, with explicit padding fields and no implicit
//! padding, so their bytes *are* the ROS 1 serialization of a definition with fixed-size arrays
//! (`float64[2] p`, `uint32 _pad`, `swarm/NeighborRel[32] rel`): a recorder writes a sample's
//! bytes as they lie in shared memory and any generic MCAP reader (Foxglove, the Python `mcap` +
//! `mcap-ros1-support` packages) decodes them.
//!
//! One exception keeps recordings small: [`TRUTH`] carries its robot table as a variable-length
//! array (`swarm/RobotTruth[] robots`) of the `count` valid entries instead of all
//! [`MAX_ROBOTS`](crate::wire::msg::MAX_ROBOTS). ROS 1 puts a `uint32` length in front of such an
//! array; the payload's 4-byte `_pad` slot sits exactly there, so the wire form is the payload's
//! first `40 + 72 · count` bytes with `_pad` replaced by `count` ([`encode_truth`]).
//!
//! The layout table takes every offset from `offset_of!` on the Rust field and checks at compile
//! time that the fields tile the struct without gaps up to `size_of`, which is what makes the raw
//! bytes equal the ROS 1 serialization. A definition's comments are the contract's field
//! descriptions (in ASCII) with their units.

use core::mem::{offset_of, size_of};

pub use super::layout::{as_bytes, from_bytes};
use super::layout::{Field, FieldType, Layout, Payload, Scalar, NONE};
use super::msg::{Command, Header, NeighborRel, Neighbors, Odometry, RecorderProgress, RobotTruth, Truth, MAX_ROBOTS};

/// Schema encoding of the definitions (MCAP well-known value).
pub const SCHEMA_ENCODING: &str = "ros1msg";
/// Message encoding of the recorded bytes (MCAP well-known value).
pub const MESSAGE_ENCODING: &str = "ros1";

/// A message definition: a payload of the layout table under its ROS 1 name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MsgDef {
    /// ROS 1 type name, `swarm/…`.
    pub name: &'static str,
    /// The payload's row of the layout table.
    pub layout: &'static Layout,
}

impl MsgDef {
    /// The definition of a payload.
    pub const fn of(layout: &'static Layout) -> Self {
        MsgDef { name: layout.ros_name, layout }
    }
}

macro_rules! defs {
    ($($name:ident = $ty:ident),* $(,)?) => {$(
        #[doc = concat!("Definition of `swarm/", stringify!($ty), "`.")]
        pub static $name: MsgDef = MsgDef::of(<$ty as Payload>::LAYOUT);
    )*};
}

defs!(
    HEADER = Header,
    ROBOT_TRUTH = RobotTruth,
    TRUTH = Truth,
    ODOMETRY = Odometry,
    NEIGHBOR_REL = NeighborRel,
    NEIGHBORS = Neighbors,
    COMMAND = Command,
    RECORDER_PROGRESS = RecorderProgress,
);

/// Every top-level definition that is recorded, with its nested ones.
pub static RECORDED: [&MsgDef; 4] = [&TRUTH, &ODOMETRY, &NEIGHBORS, &COMMAND];

/// The fields of a definition: the payload's, less the padding slot in front of a variable-length
/// list (its `u32` length takes those 4 bytes, see [`encode_truth`]).
pub fn ros_fields(l: &'static Layout) -> impl Iterator<Item = &'static Field> {
    l.fields.iter().enumerate().filter(|(k, _)| !l.fields.get(k + 1).is_some_and(|n| n.ros_list)).map(|(_, f)| f)
}

/// The name of a field in a definition: the Rust name without a leading `_` (ROS 1 field names
/// start with a letter), so `_pad` is `pad`.
pub fn ros_name(f: &Field) -> &'static str {
    f.name.trim_start_matches('_')
}

/// The ROS 1 type text of a field.
pub fn ros_type(f: &Field) -> String {
    let prim = |s: Scalar| match s {
        Scalar::U32 => "uint32",
        Scalar::U64 => "uint64",
        Scalar::F64 => "float64",
    };
    match f.ty {
        FieldType::Scalar(s) => prim(s).into(),
        FieldType::ScalarArray(s, n) => format!("{}[{n}]", prim(s)),
        FieldType::Struct(d) => d.ros_name.into(),
        FieldType::StructArray(d, _, _) if f.ros_list => format!("{}[]", d.ros_name),
        FieldType::StructArray(d, n, _) => format!("{}[{n}]", d.ros_name),
    }
}

/// A field's comment in a definition: its contract description (in ASCII) and unit.
pub fn ros_comment(f: &Field) -> String {
    let ascii = |s: &str| {
        let mut out = String::new();
        for c in s.chars() {
            match c {
                '\u{302}' => out.push_str("_hat"),
                '\u{303}' => out.push('~'),
                'ṽ' => out.push_str("v~"),
                '·' => out.push('*'),
                '−' | '—' | '–' => out.push('-'),
                '²' => out.push_str("^2"),
                '≤' => out.push_str("<="),
                c if c.is_ascii() => out.push(c),
                _ => out.push('?'),
            }
        }
        out
    };
    let mut out = ascii(f.doc);
    if f.unit != NONE {
        out.push_str(&format!(" ({})", ascii(f.unit)));
    }
    out
}

impl MsgDef {
    /// The `ros1msg` text: this message's fields, then every nested definition after a line of
    /// 80 `=` and `MSG: pkg/Type` (the layout of ROS 1 `message_definition`).
    pub fn definition(&self) -> String {
        let mut out = String::new();
        write_fields(self.layout, &mut out);
        let mut seen: Vec<&'static str> = Vec::new();
        let mut stack: Vec<&'static Layout> = self.layout.fields.iter().rev().filter_map(|f| f.ty.nested()).collect();
        while let Some(d) = stack.pop() {
            if seen.contains(&d.ros_name) {
                continue;
            }
            seen.push(d.ros_name);
            out.push_str(&"=".repeat(80));
            out.push_str(&format!("\nMSG: {}\n", d.ros_name));
            write_fields(d, &mut out);
            stack.extend(d.fields.iter().rev().filter_map(|f| f.ty.nested()));
        }
        out
    }

    /// Size of the serialization when it has no variable-length array.
    pub fn fixed_wire_size(&self) -> Option<usize> {
        super::layout::fixed_wire_size(self.layout)
    }
}

fn write_fields(l: &'static Layout, out: &mut String) {
    for f in ros_fields(l) {
        out.push_str(&format!("{} {}  # {}\n", ros_type(f), ros_name(f), ros_comment(f)));
    }
}

/// Offset of the robot table's length slot in a [`Truth`] (the `_pad` field).
const TRUTH_LEN_SLOT: usize = offset_of!(Truth, _pad);

/// Appends the wire form of a truth sample ([`TRUTH`]: the valid robots only) to `out`.
pub fn encode_truth(t: &Truth, out: &mut Vec<u8>) {
    let n = (t.count as usize).min(MAX_ROBOTS);
    let bytes = as_bytes(t);
    out.extend_from_slice(&bytes[..TRUTH_LEN_SLOT]);
    out.extend_from_slice(&(n as u32).to_le_bytes());
    let start = offset_of!(Truth, robots);
    out.extend_from_slice(&bytes[start..start + n * size_of::<RobotTruth>()]);
}

/// The robot count of a truth sample in its wire form, if the bytes are a valid [`TRUTH`]: a
/// count slot, at most `MAX_ROBOTS`, and exactly that many robots after it.
fn truth_wire_count(bytes: &[u8]) -> Option<usize> {
    let start = offset_of!(Truth, robots);
    if bytes.len() < start {
        return None;
    }
    let n = u32::from_le_bytes(bytes[TRUTH_LEN_SLOT..start].try_into().ok()?) as usize;
    (n <= MAX_ROBOTS && bytes.len() == start + n * size_of::<RobotTruth>()).then_some(n)
}

/// A truth sample from its wire form; `None` if the bytes are not a valid [`TRUTH`].
pub fn decode_truth(bytes: &[u8]) -> Option<Truth> {
    truth_wire_count(bytes)?;
    let mut t = Truth::default();
    // SAFETY: as in from_bytes; the copy stays within both buffers (checked above).
    unsafe {
        core::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut t as *mut Truth).cast::<u8>(), bytes.len());
    }
    t._pad = 0;
    Some(t)
}

/// A truth sample from its wire form as its header and its `count` robots (no `MAX_ROBOTS`
/// table is built: a reader of a long recording copies what the file holds); `None` if the
/// bytes are not a valid [`TRUTH`].
pub fn decode_truth_sample(bytes: &[u8]) -> Option<(Header, Vec<RobotTruth>)> {
    truth_wire_count(bytes)?;
    let start = offset_of!(Truth, robots);
    let header = from_bytes::<Header>(&bytes[..size_of::<Header>()])?;
    let robots: Option<Vec<RobotTruth>> =
        bytes[start..].chunks_exact(size_of::<RobotTruth>()).map(from_bytes::<RobotTruth>).collect();
    robots.map(|r| (header, r))
}

/// One decoded primitive value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    U32(u32),
    U64(u64),
    F64(f64),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::U32(v) => write!(f, "{v}"),
            Value::U64(v) => write!(f, "{v}"),
            Value::F64(v) => write!(f, "{v}"),
        }
    }
}

/// A message decoded from its ROS 1 serialization by walking the definition (independent of the
/// Rust layout): the flat columns of its scalar part, and the rows of its one array of nested
/// messages if it has one (fixed-size arrays are cut to the message's `count` field when it has
/// one).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Flat {
    /// `(column name, value)` of every primitive outside the nested array, in order.
    pub scalars: Vec<(String, Value)>,
    /// Name of the nested array field, if any.
    pub array: Option<String>,
    /// Column names of one element of the nested array (from the definition).
    pub element_columns: Vec<String>,
    /// One row per element of the nested array: `(column name, value)`.
    pub rows: Vec<Vec<(String, Value)>>,
}

/// Bytes that do not decode as the message definition given to [`flatten`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The message is shorter than its definition.
    #[error("message ends at byte {len} (needs {needs})")]
    Truncated { len: usize, needs: usize },
    /// The definition nests an array inside an array (not supported).
    #[error("nested array {0} inside an array")]
    NestedArray(String),
    /// The message is longer than its definition.
    #[error("{left} bytes left over after decoding {name} ({used} bytes)")]
    LeftOver { left: usize, name: &'static str, used: usize },
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let end = self.at + N;
        let s = self.b.get(self.at..end).ok_or(DecodeError::Truncated { len: self.b.len(), needs: end })?;
        self.at = end;
        Ok(s.try_into().expect("length checked"))
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
}

fn suffix(n: usize, i: usize) -> String {
    match (n, i) {
        (2, 0) => "x".to_string(),
        (2, 1) => "y".to_string(),
        _ => i.to_string(),
    }
}

/// Column names of the primitive fields of `def` (the names [`flatten`] gives).
pub fn column_names(def: &MsgDef, prefix: &str, out: &mut Vec<String>) {
    layout_columns(def.layout, prefix, out)
}

fn layout_columns(l: &'static Layout, prefix: &str, out: &mut Vec<String>) {
    for f in ros_fields(l) {
        let name = if prefix.is_empty() { ros_name(f).to_string() } else { format!("{prefix}.{}", ros_name(f)) };
        match f.ty {
            FieldType::Scalar(_) => out.push(name),
            FieldType::ScalarArray(_, n) => out.extend((0..n).map(|i| format!("{name}_{}", suffix(n, i)))),
            FieldType::Struct(d) => layout_columns(d, &name, out),
            FieldType::StructArray(..) => {}
        }
    }
}

fn scalar(s: Scalar, r: &mut Reader<'_>) -> Result<Value, DecodeError> {
    Ok(match s {
        Scalar::U32 => Value::U32(r.u32()?),
        Scalar::U64 => Value::U64(u64::from_le_bytes(r.take()?)),
        Scalar::F64 => Value::F64(f64::from_le_bytes(r.take()?)),
    })
}

fn prim_column(f: &Field, prefix: &str, r: &mut Reader<'_>, out: &mut Vec<(String, Value)>) -> Result<(), DecodeError> {
    let name = if prefix.is_empty() { ros_name(f).to_string() } else { format!("{prefix}.{}", ros_name(f)) };
    match f.ty {
        FieldType::Scalar(s) => out.push((name, scalar(s, r)?)),
        FieldType::ScalarArray(s, n) => {
            for i in 0..n {
                out.push((format!("{name}_{}", suffix(n, i)), scalar(s, r)?));
            }
        }
        FieldType::Struct(d) => {
            for g in ros_fields(d) {
                prim_column(g, &name, r, out)?;
            }
        }
        FieldType::StructArray(..) => return Err(DecodeError::NestedArray(name)),
    }
    Ok(())
}

/// Decodes `bytes` as `def` (see [`Flat`]). Fails with a message if the bytes do not match.
pub fn flatten(def: &MsgDef, bytes: &[u8]) -> Result<Flat, DecodeError> {
    let mut r = Reader { b: bytes, at: 0 };
    let mut flat = Flat::default();
    for f in ros_fields(def.layout) {
        match f.ty {
            FieldType::StructArray(d, n, _) => {
                let n = if f.ros_list { r.u32()? as usize } else { n };
                let valid = flat
                    .scalars
                    .iter()
                    .find(|(k, _)| k == "count")
                    .and_then(|(_, v)| if let Value::U32(c) = v { Some(*c as usize) } else { None })
                    .unwrap_or(n)
                    .min(n);
                flat.array = Some(ros_name(f).to_string());
                layout_columns(d, "", &mut flat.element_columns);
                for i in 0..n {
                    let mut row = Vec::new();
                    for g in ros_fields(d) {
                        prim_column(g, "", &mut r, &mut row)?;
                    }
                    if i < valid {
                        flat.rows.push(row);
                    }
                }
            }
            _ => prim_column(f, "", &mut r, &mut flat.scalars)?,
        }
    }
    if r.at != bytes.len() {
        return Err(DecodeError::LeftOver { left: bytes.len() - r.at, name: def.name, used: r.at });
    }
    Ok(flat)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The recorded serialization equals the payload's bytes: no variable-length array except
    /// the truth's robot list, whose length slot is the 4 bytes before its elements.
    #[test]
    fn wire_sizes_are_the_payload_sizes() {
        assert_eq!(TRUTH_LEN_SLOT + 4, offset_of!(Truth, robots));
        assert_eq!(HEADER.fixed_wire_size(), Some(size_of::<Header>()));
        assert_eq!(ODOMETRY.fixed_wire_size(), Some(size_of::<Odometry>()));
        assert_eq!(NEIGHBORS.fixed_wire_size(), Some(size_of::<Neighbors>()));
        assert_eq!(COMMAND.fixed_wire_size(), Some(size_of::<Command>()));
        assert_eq!(RECORDER_PROGRESS.fixed_wire_size(), Some(size_of::<RecorderProgress>()));
        assert_eq!(TRUTH.fixed_wire_size(), None);
        let robots = TRUTH.layout.field("robots").unwrap();
        assert!(robots.ros_list && TRUTH.layout.field("_pad").unwrap().offset + 4 == robots.offset);
        // every list's length slot is a u32 padding field right before it, left out of the definition
        for def in [&HEADER, &ROBOT_TRUTH, &TRUTH, &ODOMETRY, &NEIGHBOR_REL, &NEIGHBORS, &COMMAND, &RECORDER_PROGRESS] {
            for (k, f) in def.layout.fields.iter().enumerate().filter(|(_, f)| f.ros_list) {
                let slot = &def.layout.fields[k - 1];
                assert!(slot.name.starts_with("_pad") && slot.ty == FieldType::Scalar(Scalar::U32), "{}", def.name);
                assert!(slot.offset + 4 == f.offset && !ros_fields(def.layout).any(|g| g == slot));
            }
        }
    }

    #[test]
    fn definitions_read_like_ros1() {
        let d = TRUTH.definition();
        let lines: Vec<&str> = d.lines().collect();
        assert_eq!(lines[0], "swarm/Header header  # source = SOURCE_SWARM");
        assert_eq!(
            lines[2],
            "swarm/RobotTruth[] robots  # robot table, index = robot index; entries at and past count are zero"
        );
        assert!(d.contains(&format!("{}\nMSG: swarm/Header\nuint64 seq", "=".repeat(80))));
        assert!(d.contains("MSG: swarm/RobotTruth\nfloat64[2] p  # true position p = [x, y] (m)"));
        assert!(d.contains("float64[2] a  # acceleration held over the step before this state"));
        assert!(d.contains("uint32 pad  # padding, 0"));
        assert!(d.is_ascii(), "{d}");
        assert_eq!(d.matches("MSG: ").count(), 2);
        let n = NEIGHBORS.definition();
        assert!(n.contains("swarm/NeighborRel[32] rel"));
        assert!(n.contains("uint32 truncated"));
        assert!(n.contains("float64[2] p  # p~_ij = p_i - p_j (m)"), "{n}");
        assert!(ODOMETRY.definition().contains("float64[2] p_hat  # estimated position p_hat (m)"));
    }

    fn truth_sample() -> Truth {
        let mut t = Truth { count: 3, ..Default::default() };
        t.header = Header { seq: 7, sample_time_ns: 20_000_000, publish_time_ns: 99, source: u32::MAX, _pad: 0 };
        for i in 0..3 {
            t.robots[i] = RobotTruth {
                p: [i as f64, -0.5],
                v: [0.25, i as f64 * 2.0],
                a: [1e-3, -1e-3],
                drift: [0.01 * i as f64, 0.02],
                active: 1,
                _pad: 0,
            };
        }
        t
    }

    #[test]
    fn truth_round_trips_and_decodes_from_the_definition() {
        let t = truth_sample();
        let mut wire = Vec::new();
        encode_truth(&t, &mut wire);
        assert_eq!(wire.len(), 40 + 3 * 72);
        assert_eq!(decode_truth(&wire), Some(t));
        assert_eq!(decode_truth(&wire[..wire.len() - 1]), None);
        assert_eq!(decode_truth_sample(&wire), Some((t.header, t.robots[..3].to_vec())));
        assert_eq!(decode_truth_sample(&wire[..wire.len() - 1]), None);
        let mut too_many = wire.clone();
        too_many[36..40].copy_from_slice(&(MAX_ROBOTS as u32 + 1).to_le_bytes());
        assert_eq!(decode_truth_sample(&too_many), None);
        let f = flatten(&TRUTH, &wire).unwrap();
        assert_eq!(f.scalars[0], ("header.seq".to_string(), Value::U64(7)));
        assert_eq!(f.scalars[1], ("header.sample_time_ns".to_string(), Value::U64(20_000_000)));
        assert_eq!(f.scalars.last().unwrap(), &("count".to_string(), Value::U32(3)));
        assert_eq!(f.array.as_deref(), Some("robots"));
        assert_eq!(f.rows.len(), 3);
        assert_eq!(f.rows[2][0], ("p_x".to_string(), Value::F64(2.0)));
        assert_eq!(f.rows[2][3], ("v_y".to_string(), Value::F64(4.0)));
        assert_eq!(f.rows[1][6], ("drift_x".to_string(), Value::F64(0.01)));
        assert!(flatten(&TRUTH, &wire[..100]).is_err());
    }

    #[test]
    fn raw_payloads_decode_from_the_definition() {
        let mut c = Command { a_c: [0.5, -0.25], compute_ns: 4321, flags: 2, ..Default::default() };
        c.header.seq = 3;
        let f = flatten(&COMMAND, as_bytes(&c)).unwrap();
        let get = |k: &str| f.scalars.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
        assert_eq!(get("a_c_y"), Some(Value::F64(-0.25)));
        assert_eq!(get("compute_ns"), Some(Value::U64(4321)));
        assert_eq!(get("flags"), Some(Value::U32(2)));
        assert_eq!(from_bytes::<Command>(as_bytes(&c)), Some(c));

        let mut n = Neighbors { count: 2, truncated: 1, ..Default::default() };
        n.rel[1].p = [0.3, 0.4];
        let f = flatten(&NEIGHBORS, as_bytes(&n)).unwrap();
        assert_eq!(f.rows.len(), 2, "cut to count");
        assert_eq!(f.rows[1][1], ("p_y".to_string(), Value::F64(0.4)));
        assert!(flatten(&NEIGHBORS, &as_bytes(&n)[..64]).is_err());
        let o = Odometry { p_hat: [1.0, 2.0], flags: 1, ..Default::default() };
        assert_eq!(from_bytes::<Odometry>(as_bytes(&o)), Some(o));
        assert_eq!(from_bytes::<Odometry>(&as_bytes(&o)[1..]), None);
    }
}
