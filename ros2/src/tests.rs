use crate::map::Rates;
use rustdds::cdr_encoding;

#[test]
fn rates_round_to_whole_physics_steps() {
    let r = Rates::new(50.0, 1_000_000).unwrap();
    assert_eq!((r.period_ns, r.markers_ns), (20_000_000, 100_000_000));
    assert!(r.due(0) && r.due(40_000_000) && !r.due(41_000_000));
    let r = Rates::new(1000.0, 1_000_000).unwrap();
    assert_eq!((r.period_ns, r.markers_ns), (1_000_000, 100_000_000));
    let r = Rates::new(3.0, 1_000_000).unwrap();
    assert_eq!((r.period_ns, r.markers_ns), (333_000_000, 333_000_000));
    for bad in [0.0, -1.0, f64::NAN, 1001.0] {
        let e = Rates::new(bad, 1_000_000).unwrap_err();
        assert!(e.contains("--ros2-rate"), "{e}");
    }
}

/// A due truth sample maps to the robots' states first (each robot's active flag: a robot that
/// passed is false), then `/clock`, the odometry and `/tf` — one mapping, live and in a bag.
#[test]
fn a_truth_sample_gives_the_robot_states_first_a_passed_robot_inactive() {
    use crate::map::{Mapper, Out, ROBOT_STATES_TOPIC};
    use swarm_runtime::wire::msg as wire;
    let prep = swarm_runtime::model::scenario::Scenario::paper_sim().prepare().unwrap();
    let m = Mapper::new(Rates::new(50.0, 1_000_000).unwrap(), 3, &prep.tube, 0.1);
    let mut t = wire::Truth { count: 3, ..Default::default() };
    t.header.sample_time_ns = 40_000_000;
    for (i, r) in t.robots[..3].iter_mut().enumerate() {
        r.active = if i == 1 { 0 } else { wire::FLAG_ACTIVE };
    }
    let mut outs = Vec::new();
    m.truth(&t, &mut |o| outs.push(o));
    let topics: Vec<String> = outs.iter().map(Out::topic).collect();
    assert_eq!(topics[..2], [ROBOT_STATES_TOPIC.to_string(), "/clock".into()]);
    let Out::States(s) = &outs[0] else { panic!("{outs:?}") };
    assert_eq!(
        (s.active.clone(), s.header.stamp.to_ns(), s.header.frame_id.as_str()),
        (vec![true, false, true], Some(40_000_000), "world")
    );
    // not due (41 ms at 50 Hz): nothing
    t.header.sample_time_ns = 41_000_000;
    outs.clear();
    m.truth(&t, &mut |o| outs.push(o));
    assert!(outs.is_empty());
}

// ---- every Rust message type against its `.msg` definition, field by field ----
//
// From the definition alone (the `.msg` text: `ros2/swarm_msgs/msg/*.msg` for swarm_msgs, the
// common_interfaces texts in msg.rs for the others) a JSON value with a distinct value in every
// field is made; it must deserialise into the Rust type and serialise back unchanged (same
// names, nothing missing, nothing extra), and the Rust type's CDR bytes, decoded by a CDR reader
// driven by the definition, must give it again (same order, same types, same array sizes).

use crate::msg::{self, RosMessage};
use serde_json::{json, Value};

#[derive(Debug, Clone)]
enum Ty {
    Prim(String),
    Msg(String, String),
}

#[derive(Debug, Clone)]
struct Field {
    ty: Ty,
    /// None: a single value; Some(None): `T[]`; Some(Some(n)): `T[n]`.
    array: Option<Option<usize>>,
    name: String,
}

const PRIMS: [&str; 12] =
    ["bool", "uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64", "float32", "float64", "string"];

fn parse_def(pkg: &str, def: &str) -> Vec<Field> {
    let mut out = Vec::new();
    for line in def.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let mut it = line.split_whitespace();
        let (ty, name) = (it.next().unwrap(), it.next().expect("a field name"));
        if name.contains('=') {
            continue; // a constant
        }
        let (base, array) = match ty.split_once('[') {
            Some((b, rest)) => {
                let n = rest.trim_end_matches(']');
                (b, Some(if n.is_empty() { None } else { Some(n.parse().unwrap()) }))
            }
            None => (ty, None),
        };
        let ty = if PRIMS.contains(&base) {
            Ty::Prim(base.into())
        } else if let Some((p, n)) = base.split_once('/') {
            Ty::Msg(p.into(), n.into())
        } else {
            Ty::Msg(pkg.into(), base.into())
        };
        out.push(Field { ty, array, name: name.into() });
    }
    out
}

struct Defs(Vec<(String, String, String)>);

impl Defs {
    fn of<M: RosMessage>() -> Self {
        let mut v: Vec<_> = M::deps().into_iter().map(|(p, n, d)| (p.into(), n.into(), d.into())).collect();
        v.push((M::PACKAGE.into(), M::NAME.into(), M::DEF.into()));
        Defs(v)
    }
    fn fields(&self, pkg: &str, name: &str) -> Vec<Field> {
        let d = self
            .0
            .iter()
            .find(|d| d.0 == pkg && d.1 == name)
            .unwrap_or_else(|| panic!("no definition of {pkg}/{name}"));
        parse_def(pkg, &d.2)
    }
}

/// A JSON value with a distinct value per field (arrays: 2 elements for `T[]`).
fn sample(defs: &Defs, pkg: &str, name: &str, k: &mut u32) -> Value {
    let mut obj = serde_json::Map::new();
    for f in defs.fields(pkg, name) {
        let one = |k: &mut u32| -> Value {
            *k += 1;
            match &f.ty {
                Ty::Prim(p) => match p.as_str() {
                    "bool" => json!(*k % 2 == 1),
                    "string" => json!(format!("s{k}")),
                    "float32" | "float64" => json!(*k as f64 + 0.5),
                    _ => json!(*k % 100),
                },
                Ty::Msg(p, n) => sample(defs, p, n, k),
            }
        };
        let v = match f.array {
            None => one(k),
            Some(n) => Value::Array((0..n.unwrap_or(2)).map(|_| one(k)).collect()),
        };
        obj.insert(f.name.clone(), v);
    }
    Value::Object(obj)
}

struct Cdr<'a> {
    b: &'a [u8],
    at: usize,
}

impl Cdr<'_> {
    fn take(&mut self, n: usize, align: usize) -> &[u8] {
        self.at = self.at.div_ceil(align) * align;
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        s
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4, 4).try_into().unwrap())
    }
    fn prim(&mut self, p: &str) -> Value {
        match p {
            "bool" => json!(self.take(1, 1)[0] != 0),
            "uint8" | "int8" => json!(self.take(1, 1)[0]),
            "uint16" | "int16" => json!(u16::from_le_bytes(self.take(2, 2).try_into().unwrap())),
            "uint32" => json!(self.u32()),
            "int32" => json!(i32::from_le_bytes(self.take(4, 4).try_into().unwrap())),
            "uint64" | "int64" => json!(u64::from_le_bytes(self.take(8, 8).try_into().unwrap())),
            "float32" => json!(f32::from_le_bytes(self.take(4, 4).try_into().unwrap()) as f64),
            "float64" => json!(f64::from_le_bytes(self.take(8, 8).try_into().unwrap())),
            "string" => {
                let n = self.u32() as usize;
                let s = self.take(n, 1);
                assert_eq!(s.last(), Some(&0), "a CDR string ends with NUL");
                json!(std::str::from_utf8(&s[..n - 1]).unwrap())
            }
            other => panic!("primitive {other}"),
        }
    }
    fn msg(&mut self, defs: &Defs, pkg: &str, name: &str) -> Value {
        let mut obj = serde_json::Map::new();
        for f in defs.fields(pkg, name) {
            let one = |c: &mut Self| match &f.ty {
                Ty::Prim(p) => c.prim(p),
                Ty::Msg(p, n) => c.msg(defs, p, n),
            };
            let v = match f.array {
                None => one(self),
                Some(n) => {
                    let n = n.unwrap_or_else(|| self.u32() as usize);
                    Value::Array((0..n).map(|_| one(self)).collect())
                }
            };
            obj.insert(f.name.clone(), v);
        }
        Value::Object(obj)
    }
}

fn check_against_definition<M: RosMessage + std::fmt::Debug>() {
    let defs = Defs::of::<M>();
    let mut k = 0;
    let want = sample(&defs, M::PACKAGE, M::NAME, &mut k);
    let rust: M = serde_json::from_value(want.clone())
        .unwrap_or_else(|e| panic!("{}: the Rust type does not take its .msg fields: {e}", M::type_name()));
    assert_eq!(
        serde_json::to_value(&rust).unwrap(),
        want,
        "{}: the Rust type's fields differ from the .msg's",
        M::type_name()
    );
    let bytes = cdr_encoding::to_vec::<M, byteorder::LittleEndian>(&rust).unwrap();
    let mut c = Cdr { b: &bytes, at: 0 };
    let got = c.msg(&defs, M::PACKAGE, M::NAME);
    assert_eq!(got, want, "{}: the CDR bytes of the Rust type read back differently by the .msg", M::type_name());
    assert_eq!(c.at, bytes.len(), "{}: bytes left over", M::type_name());
}

#[test]
fn swarm_msgs_rust_types_match_the_msg_files_field_by_field() {
    check_against_definition::<msg::Neighbor>();
    check_against_definition::<msg::Neighbors>();
    check_against_definition::<msg::RobotStates>();
    // the files themselves are what the Rust types were checked against
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("swarm_msgs/msg");
    assert_eq!(std::fs::read_to_string(dir.join("Neighbors.msg")).unwrap(), msg::Neighbors::DEF);
    assert_eq!(std::fs::read_to_string(dir.join("Neighbor.msg")).unwrap(), msg::Neighbor::DEF);
    assert_eq!(std::fs::read_to_string(dir.join("RobotStates.msg")).unwrap(), msg::RobotStates::DEF);
}

#[test]
fn standard_rust_types_match_their_msg_definitions_field_by_field() {
    check_against_definition::<msg::Odometry>();
    check_against_definition::<msg::AccelStamped>();
    check_against_definition::<msg::TFMessage>();
    check_against_definition::<msg::Clock>();
    check_against_definition::<msg::MarkerArray>();
}

#[test]
fn schema_text_lists_each_dependency_once_after_a_separator() {
    let s = msg::schema_text::<msg::Odometry>();
    assert!(s.starts_with("std_msgs/Header header\n"), "{s}");
    for dep in ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Point", "geometry_msgs/Twist"] {
        assert_eq!(s.matches(&format!("\nMSG: {dep}\n")).count(), 1, "{dep} in {s}");
    }
    assert_eq!(s.matches(&"=".repeat(80)).count(), msg::Odometry::deps().len());
}
