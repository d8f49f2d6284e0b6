//! `--tolerance FIELD=VALUE`: how far apart two floating-point values may be and still count as
//! equal. `FIELD` is a column of the compared payloads as [`super::columns`] names it (`a_c_x`,
//! `header.sample_time_ns`, `rel.p_x` for the neighbour table's element field), a vector without
//! its component (`a_c` = `a_c_x` and `a_c_y`), optionally after its payload (`command.a_c`,
//! `truth.robots.p`, `odometry.p_hat`), or `*` for every floating-point field. The most specific
//! entry given wins; integer fields (sequence numbers, times, counts, flags) are always compared
//! exactly.

use swarm_runtime::wire::layout::{Payload, Scalar};
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, Truth};

use super::columns::{Column, Columns};

/// The payloads compared, by the names tolerances use.
const PAYLOADS: [&str; 4] = ["truth", "odometry", "neighbors", "command"];

fn columns_of(kind: &str) -> Columns {
    match kind {
        "truth" => Columns::of(Truth::LAYOUT),
        "odometry" => Columns::of(Odometry::LAYOUT),
        "neighbors" => Columns::of(Neighbors::LAYOUT),
        _ => Columns::of(Command::LAYOUT),
    }
}

/// One `--tolerance` entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerance {
    /// The payload it is limited to, if any.
    pub payload: Option<String>,
    /// The field (`*`: every floating-point field).
    pub field: String,
    pub value: f64,
}

impl std::str::FromStr for Tolerance {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (key, v) = s
            .split_once('=')
            .ok_or_else(|| format!("--tolerance {s:?}: expected FIELD=VALUE, e.g. a_c=1e-9 or command.v_c=1e-6"))?;
        let value: f64 = v.trim().parse().map_err(|_| format!("--tolerance {s:?}: {v:?} is not a number"))?;
        if !(value.is_finite() && value >= 0.0) {
            return Err(format!("--tolerance {s:?}: the tolerance must be a finite number ≥ 0"));
        }
        let key = key.trim();
        let (payload, field) = match key.split_once('.') {
            Some((p, f)) if PAYLOADS.contains(&p) => (Some(p.to_string()), f.to_string()),
            _ => (None, key.to_string()),
        };
        let t = Tolerance { payload, field, value };
        if t.field != "*" {
            t.check()?;
        }
        Ok(t)
    }
}

impl Tolerance {
    /// How well it names column `c` (`None`: not at all; more is more specific).
    fn matches(&self, kind: &str, c: &str, scalar: Scalar) -> Option<u8> {
        if scalar != Scalar::F64 || self.payload.as_deref().is_some_and(|p| p != kind) {
            return None;
        }
        let named = if self.field == "*" {
            Some(0)
        } else if c == self.field {
            Some(2)
        } else {
            c.strip_prefix(self.field.as_str()).filter(|r| *r == "_x" || *r == "_y").map(|_| 1)
        };
        named.map(|n| n + 3 * self.payload.is_some() as u8)
    }

    /// A field that names no floating-point column of any payload (of its own, if given) is
    /// refused, naming those there are.
    fn check(&self) -> Result<(), String> {
        let kinds: Vec<&str> = match &self.payload {
            Some(p) => vec![p.as_str()],
            None => PAYLOADS.to_vec(),
        };
        let mut floats = Vec::new();
        for k in &kinds {
            let cols = columns_of(k);
            for (name, s) in named(&cols) {
                if self.matches(k, &name, s).is_some() {
                    return Ok(());
                }
                if s == Scalar::F64 {
                    floats.push(format!("{k}.{name}"));
                }
            }
        }
        Err(format!(
            "--tolerance {}{}: no floating-point field of that name (integer fields are compared exactly); fields: {}",
            self.payload.as_ref().map(|p| format!("{p}.")).unwrap_or_default(),
            self.field,
            floats.join(", ")
        ))
    }
}

fn named(cols: &Columns) -> Vec<(String, Scalar)> {
    let mut v: Vec<(String, Scalar)> = cols.fixed.iter().map(|c| (c.name.clone(), c.scalar)).collect();
    if let Some(a) = &cols.array {
        v.extend(a.columns.iter().map(|c| (format!("{}.{}", a.name, c.name), c.scalar)));
    }
    v
}

/// Every `--tolerance` given.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tolerances(pub Vec<Tolerance>);

/// The tolerance of each column of one payload, in column order.
pub struct PayloadTolerances {
    pub fixed: Vec<f64>,
    pub array: Vec<f64>,
}

impl Tolerances {
    /// The tolerance of one column: the most specific entry naming it, else 0.
    fn of(&self, kind: &str, name: &str, c: &Column) -> f64 {
        self.0
            .iter()
            .filter_map(|t| t.matches(kind, name, c.scalar).map(|rank| (rank, t.value)))
            .max_by_key(|(rank, _)| *rank)
            .map_or(0.0, |(_, v)| v)
    }

    /// The tolerances of payload `kind`'s columns.
    pub fn for_payload(&self, kind: &str, cols: &Columns) -> PayloadTolerances {
        let fixed = cols.fixed.iter().map(|c| self.of(kind, &c.name, c)).collect();
        let array = cols.array.as_ref().map_or(Vec::new(), |a| {
            a.columns.iter().map(|c| self.of(kind, &format!("{}.{}", a.name, c.name), c)).collect()
        });
        PayloadTolerances { fixed, array }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> Result<Tolerance, String> {
        s.parse()
    }

    #[test]
    fn fields_are_named_by_column_vector_or_payload() {
        let tols = Tolerances(vec![t("a_c=1e-9").unwrap(), t("command.a_c_y=1e-3").unwrap(), t("*=1e-12").unwrap()]);
        let cols = Columns::of(Command::LAYOUT);
        let p = tols.for_payload("command", &cols);
        let of = |name: &str| p.fixed[cols.fixed.iter().position(|c| c.name == name).unwrap()];
        assert_eq!((of("a_c_x"), of("a_c_y"), of("v_c_x"), of("header.seq")), (1e-9, 1e-3, 1e-12, 0.0));
        let n = Columns::of(Neighbors::LAYOUT);
        let tn = Tolerances(vec![t("neighbors.rel.p=0.5").unwrap()]).for_payload("neighbors", &n);
        assert_eq!(tn.array[0], 0.5);
        assert_eq!(
            Tolerances(vec![t("rel.p=0.5").unwrap()]).for_payload("odometry", &Columns::of(Odometry::LAYOUT)).fixed,
            vec![0.0; 8]
        );
    }

    #[test]
    fn bad_tolerances_say_what_is_wrong() {
        assert!(t("a_c").unwrap_err().contains("expected FIELD=VALUE"));
        assert!(t("a_c=x").unwrap_err().contains("is not a number"));
        assert!(t("a_c=-1").unwrap_err().contains("≥ 0"));
        assert!(t("a_c=inf").unwrap_err().contains("finite"));
        let e = t("header.seq=1").unwrap_err();
        assert!(e.contains("integer fields are compared exactly") && e.contains("command.a_c_x"), "{e}");
        assert!(t("odometry.a_c=1").is_err());
        assert!(t("nosuch=1").is_err());
    }
}
