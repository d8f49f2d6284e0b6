//! Self-describing schemas of the payloads, for recordings: ROS 1 message definitions
//! (`ros1msg`), written once from the Rust types of [`crate::msg`].
//!
//! The payloads are `#[repr(C)]`, little-endian, with explicit padding fields and no implicit
//! padding, so their bytes *are* the ROS 1 serialization of a definition with fixed-size arrays
//! (`float64[2] p`, `uint32 _pad`, `swarm/NeighborRel[32] rel`): a recorder writes a sample's
//! bytes as they lie in shared memory and any generic MCAP reader (Foxglove, the Python `mcap` +
//! `mcap-ros1-support` packages) decodes them.
//!
//! One exception keeps recordings small: [`TRUTH`] carries its robot table as a variable-length
//! array (`swarm/RobotTruth[] robots`) of the `count` valid entries instead of all
//! [`MAX_ROBOTS`](crate::msg::MAX_ROBOTS). ROS 1 puts a `uint32` length in front of such an
//! array; the payload's 4-byte `_pad` slot sits exactly there, so the wire form is the payload's
//! first `40 + 72 · count` bytes with `_pad` replaced by `count` ([`encode_truth`]).
//!
//! Each table entry takes its offset from `offset_of!` on the Rust field of the same name; the
//! tests check that the fields tile the struct without gaps and that the sizes add up to
//! `size_of`, which is what makes the raw bytes equal the ROS 1 serialization.

use core::mem::{offset_of, size_of};

use crate::msg::{Command, Header, NeighborRel, Neighbors, Odometry, RecorderProgress, RobotTruth, Truth, MAX_ROBOTS};

/// Schema encoding of the definitions (MCAP well-known value).
pub const SCHEMA_ENCODING: &str = "ros1msg";
/// Message encoding of the recorded bytes (MCAP well-known value).
pub const MESSAGE_ENCODING: &str = "ros1";

/// Type of one field.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    /// `uint32`
    U32,
    /// `uint64`
    U64,
    /// `float64[n]`
    F64Array(usize),
    /// A nested message.
    Msg(&'static MsgDef),
    /// `pkg/Type[n]`: a fixed-size array of nested messages.
    MsgArray(&'static MsgDef, usize),
    /// `pkg/Type[]`: a variable-length array (a `uint32` length, then the elements).
    MsgList(&'static MsgDef),
}

/// One field of a message definition.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    /// The Rust field name ([`Field::ros_name`] is the name in the definition).
    pub name: &'static str,
    /// Its type.
    pub kind: Kind,
    /// Offset of the Rust field in the payload struct (for [`Kind::MsgList`]: of the elements;
    /// the length sits in the 4 bytes before).
    pub offset: usize,
    /// One-line description with units (a `#` comment in the definition).
    pub doc: &'static str,
}

/// A message definition.
#[derive(Debug)]
pub struct MsgDef {
    /// ROS 1 type name, `swarm/…`.
    pub name: &'static str,
    /// `size_of` the Rust type.
    pub size: usize,
    /// Fields in order.
    pub fields: &'static [Field],
}

macro_rules! def {
    ($name:ident, $ty:ty, $ros:literal, { $( $field:ident : $kind:expr => $doc:literal ),* $(,)? }) => {
        #[doc = concat!("Definition of `", $ros, "`.")]
        pub static $name: MsgDef = MsgDef {
            name: $ros,
            size: size_of::<$ty>(),
            fields: &[ $( Field { name: stringify!($field), kind: $kind, offset: offset_of!($ty, $field), doc: $doc } ),* ],
        };
    };
}

def!(HEADER, Header, "swarm/Header", {
    seq: Kind::U64 => "per-publisher sequence number, from 0",
    sample_time_ns: Kind::U64 => "time of the physical state described (ns of simulated time)",
    publish_time_ns: Kind::U64 => "publish time (ns, CLOCK_MONOTONIC of the publisher)",
    source: Kind::U32 => "robot index, 4294967295 for swarm-wide samples",
    _pad: Kind::U32 => "padding, 0",
});

def!(ROBOT_TRUTH, RobotTruth, "swarm/RobotTruth", {
    p: Kind::F64Array(2) => "true position [x, y] (m)",
    v: Kind::F64Array(2) => "true velocity (m/s)",
    a: Kind::F64Array(2) => "acceleration applied over the following step (m/s^2)",
    drift: Kind::F64Array(2) => "odometry drift p_hat - p (m)",
    active: Kind::U32 => "1 while the robot has not passed the finishing line",
    _pad: Kind::U32 => "padding, 0",
});

def!(TRUTH, Truth, "swarm/Truth", {
    header: Kind::Msg(&HEADER) => "stamps",
    count: Kind::U32 => "number of robots",
    robots: Kind::MsgList(&ROBOT_TRUTH) => "robot table, index = robot index",
});

def!(ODOMETRY, Odometry, "swarm/Odometry", {
    header: Kind::Msg(&HEADER) => "stamps; source = robot index",
    p_hat: Kind::F64Array(2) => "estimated position (m)",
    v_hat: Kind::F64Array(2) => "estimated velocity (m/s)",
    flags: Kind::U32 => "1 = active",
    _pad: Kind::U32 => "padding, 0",
});

def!(NEIGHBOR_REL, NeighborRel, "swarm/NeighborRel", {
    p: Kind::F64Array(2) => "p_i - p_j (m)",
    v: Kind::F64Array(2) => "v_i - v_j (m/s)",
});

def!(NEIGHBORS, Neighbors, "swarm/Neighbors", {
    header: Kind::Msg(&HEADER) => "stamps; source = robot index",
    count: Kind::U32 => "valid entries in rel",
    truncated: Kind::U32 => "neighbours within r_d left out (capacity reached)",
    rel: Kind::MsgArray(&NEIGHBOR_REL, crate::msg::NEIGHBOR_CAPACITY) => "nearest first; entries at and past count are 0",
});

def!(COMMAND, Command, "swarm/Command", {
    header: Kind::Msg(&HEADER) => "stamps; sample_time_ns = that of the odometry used",
    a_c: Kind::F64Array(2) => "acceleration command (m/s^2)",
    v_c: Kind::F64Array(2) => "velocity command (m/s)",
    odom_seq: Kind::U64 => "seq of the odometry sample used",
    odom_sample_time_ns: Kind::U64 => "its sample time (ns)",
    odom_publish_time_ns: Kind::U64 => "its publish time (ns, CLOCK_MONOTONIC)",
    nbr_seq: Kind::U64 => "seq of the neighbours sample used",
    nbr_sample_time_ns: Kind::U64 => "its sample time (ns)",
    nbr_publish_time_ns: Kind::U64 => "its publish time (ns, CLOCK_MONOTONIC)",
    compute_ns: Kind::U64 => "controller step wall time (ns)",
    flags: Kind::U32 => "2 = idle",
    _pad: Kind::U32 => "padding, 0",
});

def!(RECORDER_PROGRESS, RecorderProgress, "swarm/RecorderProgress", {
    header: Kind::Msg(&HEADER) => "sample_time_ns = newest truth sample recorded",
    messages: Kind::U64 => "messages recorded",
    lost: Kind::U64 => "messages found missing",
});

/// Every top-level definition that is recorded, with its nested ones.
pub static RECORDED: [&MsgDef; 4] = [&TRUTH, &ODOMETRY, &NEIGHBORS, &COMMAND];

impl Field {
    /// The name in the definition: the Rust name without a leading `_` (ROS 1 field names start
    /// with a letter), so `_pad` is `pad`.
    pub fn ros_name(&self) -> &'static str {
        self.name.trim_start_matches('_')
    }
}

impl Kind {
    /// The ROS 1 type text.
    pub fn ros_type(&self) -> String {
        match self {
            Kind::U32 => "uint32".into(),
            Kind::U64 => "uint64".into(),
            Kind::F64Array(n) => format!("float64[{n}]"),
            Kind::Msg(d) => d.name.into(),
            Kind::MsgArray(d, n) => format!("{}[{n}]", d.name),
            Kind::MsgList(d) => format!("{}[]", d.name),
        }
    }

    fn nested(&self) -> Option<&'static MsgDef> {
        match self {
            Kind::Msg(d) | Kind::MsgArray(d, _) | Kind::MsgList(d) => Some(d),
            _ => None,
        }
    }
}

impl MsgDef {
    /// The `ros1msg` text: this message's fields, then every nested definition after a line of
    /// 80 `=` and `MSG: pkg/Type` (the layout of ROS 1 `message_definition`).
    pub fn definition(&self) -> String {
        let mut out = String::new();
        self.write_fields(&mut out);
        let mut seen: Vec<&'static str> = Vec::new();
        let mut stack: Vec<&'static MsgDef> = self.fields.iter().rev().filter_map(|f| f.kind.nested()).collect();
        while let Some(d) = stack.pop() {
            if seen.contains(&d.name) {
                continue;
            }
            seen.push(d.name);
            out.push_str(&"=".repeat(80));
            out.push_str(&format!("\nMSG: {}\n", d.name));
            d.write_fields(&mut out);
            stack.extend(d.fields.iter().rev().filter_map(|f| f.kind.nested()));
        }
        out
    }

    fn write_fields(&self, out: &mut String) {
        for f in self.fields {
            out.push_str(&format!("{} {}  # {}\n", f.kind.ros_type(), f.ros_name(), f.doc));
        }
    }

    /// Size of the serialization when it has no variable-length array.
    pub fn fixed_wire_size(&self) -> Option<usize> {
        self.fields.iter().try_fold(0, |acc, f| {
            Some(
                acc + match f.kind {
                    Kind::U32 => 4,
                    Kind::U64 => 8,
                    Kind::F64Array(n) => 8 * n,
                    Kind::Msg(d) => d.fixed_wire_size()?,
                    Kind::MsgArray(d, n) => n * d.fixed_wire_size()?,
                    Kind::MsgList(_) => return None,
                },
            )
        })
    }
}

/// The bytes of a payload as it lies in memory (every payload is plain old data without
/// implicit padding; see the tests).
pub fn as_bytes<T: crate::ipc::Message>(v: &T) -> &[u8] {
    // SAFETY: T is a repr(C) payload of u32/u64/f64 fields whose explicit padding fields leave no
    // uninitialised byte (checked by `fields_tile_the_payload`); reading it as bytes is sound.
    unsafe { core::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// A payload from its recorded bytes (`None` if the length is not `size_of::<T>()`).
pub fn from_bytes<T: crate::ipc::Message + Default>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != size_of::<T>() {
        return None;
    }
    let mut v = T::default();
    // SAFETY: every bit pattern is a valid value of these plain-old-data payloads (integers and
    // floats only), and the lengths are equal.
    unsafe { core::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut v as *mut T).cast::<u8>(), bytes.len()) };
    Some(v)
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

/// A truth sample from its wire form; `None` if the bytes are not a valid [`TRUTH`].
pub fn decode_truth(bytes: &[u8]) -> Option<Truth> {
    let start = offset_of!(Truth, robots);
    if bytes.len() < start {
        return None;
    }
    let n = u32::from_le_bytes(bytes[TRUTH_LEN_SLOT..start].try_into().ok()?) as usize;
    if n > MAX_ROBOTS || bytes.len() != start + n * size_of::<RobotTruth>() {
        return None;
    }
    let mut t = Truth::default();
    // SAFETY: as in from_bytes; the copy stays within both buffers (checked above).
    unsafe {
        core::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut t as *mut Truth).cast::<u8>(), bytes.len());
    }
    t._pad = 0;
    Some(t)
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

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let end = self.at + N;
        let s =
            self.b.get(self.at..end).ok_or_else(|| format!("message ends at byte {} (needs {end})", self.b.len()))?;
        self.at = end;
        Ok(s.try_into().expect("length checked"))
    }
    fn u32(&mut self) -> Result<u32, String> {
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
    for f in def.fields {
        let name = if prefix.is_empty() { f.ros_name().to_string() } else { format!("{prefix}.{}", f.ros_name()) };
        match f.kind {
            Kind::U32 | Kind::U64 => out.push(name),
            Kind::F64Array(n) => out.extend((0..n).map(|i| format!("{name}_{}", suffix(n, i)))),
            Kind::Msg(d) => column_names(d, &name, out),
            Kind::MsgArray(..) | Kind::MsgList(_) => {}
        }
    }
}

fn prim_columns(def: &MsgDef, prefix: &str, r: &mut Reader<'_>, out: &mut Vec<(String, Value)>) -> Result<(), String> {
    for f in def.fields {
        let name = if prefix.is_empty() { f.ros_name().to_string() } else { format!("{prefix}.{}", f.ros_name()) };
        match f.kind {
            Kind::U32 => out.push((name, Value::U32(r.u32()?))),
            Kind::U64 => out.push((name, Value::U64(u64::from_le_bytes(r.take()?)))),
            Kind::F64Array(n) => {
                for i in 0..n {
                    out.push((format!("{name}_{}", suffix(n, i)), Value::F64(f64::from_le_bytes(r.take()?))));
                }
            }
            Kind::Msg(d) => prim_columns(d, &name, r, out)?,
            Kind::MsgArray(..) | Kind::MsgList(_) => return Err(format!("nested array {name} inside an array")),
        }
    }
    Ok(())
}

/// Decodes `bytes` as `def` (see [`Flat`]). Fails with a message if the bytes do not match.
pub fn flatten(def: &MsgDef, bytes: &[u8]) -> Result<Flat, String> {
    let mut r = Reader { b: bytes, at: 0 };
    let mut flat = Flat::default();
    for f in def.fields {
        match f.kind {
            Kind::MsgArray(d, _) | Kind::MsgList(d) => {
                let n = match f.kind {
                    Kind::MsgArray(_, n) => n,
                    _ => r.u32()? as usize,
                };
                let valid = flat
                    .scalars
                    .iter()
                    .find(|(k, _)| k == "count")
                    .and_then(|(_, v)| if let Value::U32(c) = v { Some(*c as usize) } else { None })
                    .unwrap_or(n)
                    .min(n);
                flat.array = Some(f.ros_name().to_string());
                column_names(d, "", &mut flat.element_columns);
                for i in 0..n {
                    let mut row = Vec::new();
                    prim_columns(d, "", &mut r, &mut row)?;
                    if i < valid {
                        flat.rows.push(row);
                    }
                }
            }
            _ => {
                let one = MsgDef { name: def.name, size: 0, fields: core::slice::from_ref(f) };
                prim_columns(&one, "", &mut r, &mut flat.scalars)?;
            }
        }
    }
    if r.at != bytes.len() {
        return Err(format!("{} bytes left over after decoding {} ({} bytes)", bytes.len() - r.at, def.name, r.at));
    }
    Ok(flat)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prim_size(k: &Kind) -> usize {
        match k {
            Kind::U32 => 4,
            Kind::U64 => 8,
            Kind::F64Array(n) => 8 * n,
            Kind::Msg(d) => d.size,
            Kind::MsgArray(d, n) => d.size * n,
            Kind::MsgList(d) => d.size * MAX_ROBOTS,
        }
    }

    /// The fields of every definition tile its Rust struct from 0 to size_of without a gap or
    /// overlap (so there is no implicit padding, and the bytes are the ROS 1 serialization); a
    /// variable-length array's length slot is the 4 bytes before its elements.
    #[test]
    fn fields_tile_the_payload() {
        for def in [&HEADER, &ROBOT_TRUTH, &TRUTH, &ODOMETRY, &NEIGHBOR_REL, &NEIGHBORS, &COMMAND, &RECORDER_PROGRESS] {
            let mut at = 0;
            for f in def.fields {
                if let Kind::MsgList(_) = f.kind {
                    at += 4; // the length slot
                }
                assert_eq!(
                    f.offset, at,
                    "{}.{}: offset {} but the previous field ends at {at}",
                    def.name, f.name, f.offset
                );
                at += prim_size(&f.kind);
            }
            assert_eq!(at, def.size, "{}: fields end at {at}, size_of is {}", def.name, def.size);
        }
        assert_eq!(TRUTH_LEN_SLOT + 4, offset_of!(Truth, robots));
        assert_eq!(HEADER.fixed_wire_size(), Some(size_of::<Header>()));
        assert_eq!(ODOMETRY.fixed_wire_size(), Some(size_of::<Odometry>()));
        assert_eq!(NEIGHBORS.fixed_wire_size(), Some(size_of::<Neighbors>()));
        assert_eq!(COMMAND.fixed_wire_size(), Some(size_of::<Command>()));
        assert_eq!(TRUTH.fixed_wire_size(), None);
    }

    #[test]
    fn definitions_read_like_ros1() {
        let d = TRUTH.definition();
        let lines: Vec<&str> = d.lines().collect();
        assert_eq!(lines[0], "swarm/Header header  # stamps");
        assert_eq!(lines[2], "swarm/RobotTruth[] robots  # robot table, index = robot index");
        assert!(d.contains(&format!("{}\nMSG: swarm/Header\nuint64 seq", "=".repeat(80))));
        assert!(d.contains("MSG: swarm/RobotTruth\nfloat64[2] p  # true position [x, y] (m)"));
        assert_eq!(d.matches("MSG: ").count(), 2);
        let n = NEIGHBORS.definition();
        assert!(n.contains("swarm/NeighborRel[32] rel"));
        assert!(n.contains("uint32 truncated"));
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
