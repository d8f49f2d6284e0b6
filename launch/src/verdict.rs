//! What a run's result means, in words, and the checks of `--expect`.
//!
//! [`verdict`] builds one or two plain sentences from a summary and its scenario (what a
//! collision is in metres, whether slowness is the robust controller's design, which robots
//! did not pass). [`Expectations`] parses `passed==6,collisions==0,end_to_end.p99_us<1500` and
//! checks it against the run's figures as one JSON object ([`run_figures`]: the summary's
//! fields, the latency report's under their names, the fault counters under `faults`).

use std::fmt;
use std::path::Path;

use serde_json::{Map, Value};
use swarm_runtime::model::faults::FaultCounters;
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::{ControllerKind, Scenario};
use thiserror::Error;

/// A comparison of `--expect`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

impl Op {
    const ALL: [(&'static str, Op); 6] =
        [("==", Op::Eq), ("!=", Op::Ne), ("<=", Op::Le), (">=", Op::Ge), ("<", Op::Lt), (">", Op::Gt)];

    fn holds(self, a: f64, b: f64) -> bool {
        match self {
            Op::Eq => a == b,
            Op::Ne => a != b,
            Op::Lt => a < b,
            Op::Le => a <= b,
            Op::Gt => a > b,
            Op::Ge => a >= b,
        }
    }

    fn as_str(self) -> &'static str {
        Op::ALL.iter().find(|(_, o)| *o == self).map(|(s, _)| *s).expect("every op is listed")
    }
}

/// One expectation: `field op value`.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    /// Dotted path into the run's figures, e.g. `end_to_end.p99_us`.
    pub field: String,
    pub op: Op,
    pub value: f64,
}

/// Why `--expect` could not be used.
#[derive(Debug, Error, PartialEq)]
pub enum ExpectError {
    #[error("--expect: `{0}` is not FIELD OP NUMBER (OP one of == != < <= > >=), e.g. `passed==6`")]
    Syntax(String),
    #[error("--expect: `{value}` in `{item}` is not a number")]
    Number { item: String, value: String },
    #[error("--expect: `{value}` in `{item}` is not a finite number; compare with a finite bound, e.g. `end_to_end.p99_us<1e6`")]
    NotFinite { item: String, value: String },
    #[error("--expect: the run has no field `{field}`; fields: {known}")]
    UnknownField { field: String, known: String },
    #[error("--expect: `{field}` is {what}, not a number")]
    NotNumber { field: String, what: String },
    #[error("--expect: no expectation given; give FIELD OP NUMBER, e.g. `--expect passed==6,collisions==0`, or leave --expect out")]
    Empty,
}

/// The result of one expectation.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    pub expectation: Expectation,
    pub actual: f64,
    pub holds: bool,
}

impl fmt::Display for Checked {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let e = &self.expectation;
        let mark = if self.holds { "ok  " } else { "FAIL" };
        write!(f, "{mark} {} {} {} (is {})", e.field, e.op.as_str(), e.value, self.actual)
    }
}

/// The expectations of one `--expect` (comma-separated).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Expectations(pub Vec<Expectation>);

impl std::str::FromStr for Expectations {
    type Err = ExpectError;

    /// Parses and checks every field against the figures a run has ([`figures_template`]), so
    /// a typo is refused before the run starts; an empty list is refused.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let e = Self::parse_unchecked(s)?;
        if e.0.is_empty() {
            return Err(ExpectError::Empty);
        }
        let template = figures_template();
        for x in &e.0 {
            check_one(x, &template)?;
        }
        Ok(e)
    }
}

impl Expectations {
    /// Parses without checking the fields.
    pub fn parse_unchecked(s: &str) -> Result<Self, ExpectError> {
        s.split(',').map(str::trim).filter(|i| !i.is_empty()).map(parse_one).collect::<Result<_, _>>().map(Expectations)
    }
}

/// Every figure a run can have, with placeholder values: the shape [`run_figures`] gives a run
/// of the realtime launcher (summary, latency report, fault counters).
pub fn figures_template() -> Value {
    let summary = Summary {
        scenario: String::new(),
        controller: String::new(),
        seed: 0,
        robots: 0,
        duration_s: 0.0,
        mode: String::new(),
        dt_all_integral: 0.0,
        dt_all_min: 0.0,
        min_separation_m: None,
        collisions: 0,
        boundary_violation_fraction: 0.0,
        passed: 0,
        all_passed_at_s: None,
        median_progress_m: 0.0,
        median_progress_fraction: 0.0,
        mean_speed_along_tube_mps: 0.0,
        progress: Vec::new(),
        trajectory_digest: String::new(),
    };
    let mut v = run_figures(&summary, &FaultCounters::default(), None);
    let f = serde_json::to_value(swarm_runtime::report::latency::Figures::default()).unwrap_or(Value::Null);
    let processes = ["world", "relative_sensor", swarm_runtime::report::latency::AGENTS];
    if let Value::Object(m) = &mut v {
        for k in ["sensor_to_command", "command_to_actuation", "end_to_end", "end_to_state", "compute"] {
            m.insert(k.into(), f.clone());
        }
        m.insert("jitter".into(), Value::Object(processes.iter().map(|p| (p.to_string(), f.clone())).collect()));
        m.insert(
            "deadline_misses".into(),
            Value::Object(processes.iter().map(|p| (p.to_string(), 0.into())).collect()),
        );
    }
    v
}

fn parse_one(item: &str) -> Result<Expectation, ExpectError> {
    let (at, op_str, op) = Op::ALL
        .iter()
        .filter_map(|(s, o)| item.find(s).map(|at| (at, *s, *o)))
        .min_by_key(|(at, s, _)| (*at, usize::MAX - s.len()))
        .ok_or_else(|| ExpectError::Syntax(item.into()))?;
    let field = item[..at].trim();
    let value = item[at + op_str.len()..].trim();
    let valid_field = !field.is_empty() && field.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.');
    if !valid_field || value.is_empty() {
        return Err(ExpectError::Syntax(item.into()));
    }
    let value = match value {
        "true" => 1.0,
        "false" => 0.0,
        v => v.parse::<f64>().map_err(|_| ExpectError::Number { item: item.into(), value: v.into() })?,
    };
    if !value.is_finite() {
        return Err(ExpectError::NotFinite { item: item.into(), value: item[at + op_str.len()..].trim().into() });
    }
    Ok(Expectation { field: field.into(), op, value })
}

/// Every numeric leaf of `v` as a dotted path (for the error naming the fields there are).
fn numeric_paths(v: &Value, prefix: &str, out: &mut Vec<String>) {
    if let Value::Object(o) = v {
        for (k, val) in o {
            let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match val {
                Value::Object(_) => numeric_paths(val, &p, out),
                Value::Number(_) | Value::Bool(_) | Value::Null => out.push(p),
                _ => {}
            }
        }
    }
}

impl Expectations {
    /// Checks every expectation against `figures`; an unknown or non-numeric field is an error.
    pub fn check(&self, figures: &Value) -> Result<Vec<Checked>, ExpectError> {
        self.0.iter().map(|e| check_one(e, figures)).collect()
    }
}

fn check_one(e: &Expectation, figures: &Value) -> Result<Checked, ExpectError> {
    let found = e.field.split('.').try_fold(figures, |v, k| v.get(k));
    let Some(v) = found else {
        let mut known = Vec::new();
        numeric_paths(figures, "", &mut known);
        return Err(ExpectError::UnknownField { field: e.field.clone(), known: known.join(", ") });
    };
    let actual = match v {
        Value::Number(n) => n.as_f64().expect("a JSON number is an f64"),
        Value::Bool(b) => f64::from(u8::from(*b)),
        // an absent figure (e.g. all_passed_at_s when not all passed) is NaN: only != holds
        Value::Null => f64::NAN,
        other => return Err(ExpectError::NotNumber { field: e.field.clone(), what: kind_of(other).into() }),
    };
    Ok(Checked { expectation: e.clone(), actual, holds: e.op.holds(actual, e.value) })
}

fn kind_of(v: &Value) -> &'static str {
    match v {
        Value::Object(_) => "a group of fields",
        Value::Array(_) => "a list",
        Value::String(_) => "text",
        _ => "not a number",
    }
}

/// The figures `--expect` sees for a run directory: the summary's fields, the latency report's
/// (`end_to_end.p99_us`, …; absent for `swarm sim`) and the fault counters under `faults`.
pub fn run_figures(summary: &Summary, faults: &FaultCounters, run_dir: Option<&Path>) -> Value {
    let mut m: Map<String, Value> = match serde_json::to_value(summary) {
        Ok(Value::Object(m)) => m,
        _ => Map::new(),
    };
    if let Some(rep) = run_dir.and_then(|d| swarm_runtime::report::latency::read_report(d).ok()) {
        if let Ok(Value::Object(l)) = serde_json::to_value(&rep) {
            for (k, v) in l.into_iter().filter(|(k, _)| k != "robots") {
                m.insert(k, v);
            }
        }
    }
    if let Ok(f) = serde_json::to_value(faults) {
        m.insert("faults".into(), f);
    }
    Value::Object(m)
}

/// The `--expect` gate as JUnit XML (`swarm run --junit FILE`): one `<testsuite>` named
/// `swarm.<suite>` (e.g. the scenario), one `<testcase>` per expectation in the order given,
/// named `FIELD OP VALUE`, with a `<failure>` saying the actual value when it did not hold.
pub fn junit_xml(suite: &str, checked: &[Checked]) -> String {
    let failures = checked.iter().filter(|c| !c.holds).count();
    let suite = xml_escape(&format!("swarm.{suite}"));
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    out.push_str(&format!(
        "<testsuites tests=\"{n}\" failures=\"{failures}\" errors=\"0\">\n  <testsuite name=\"{suite}\" tests=\"{n}\" failures=\"{failures}\" errors=\"0\" skipped=\"0\">\n",
        n = checked.len()
    ));
    for c in checked {
        let e = &c.expectation;
        let name = xml_escape(&format!("{} {} {}", e.field, e.op.as_str(), e.value));
        out.push_str(&format!("    <testcase classname=\"{suite}.expect\" name=\"{name}\""));
        if c.holds {
            out.push_str(&format!("><system-out>is {}</system-out></testcase>\n", c.actual));
        } else {
            let msg = xml_escape(&format!("{} is {}, expected {} {}", e.field, c.actual, e.op.as_str(), e.value));
            out.push_str(&format!("><failure message=\"{msg}\" type=\"expectation\">{msg}</failure></testcase>\n"));
        }
    }
    out.push_str("  </testsuite>\n</testsuites>\n");
    out
}

/// `s` with the five XML special characters escaped and control characters (not allowed in
/// XML 1.0) replaced by U+FFFD.
fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => o.push('\u{fffd}'),
            c => o.push(c),
        }
    }
    o
}

/// Where the robots that did not pass are at the end: (robot, fraction of the tube's length
/// reached, 0..1), if known.
pub type Unpassed = Vec<(usize, f64)>;

/// How a run ended, for [`verdict`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// It ran its duration, or until every robot passed.
    Finished,
    /// Ctrl-C, SIGINT or SIGTERM stopped it early.
    Stopped,
}

/// One or two plain sentences saying what `s` means for scenario `sc`. A run that was
/// [`Ending::Stopped`] says so first and is not judged against the scenario's duration (no
/// "expected by design").
pub fn verdict(s: &Summary, sc: &Scenario, unpassed: &Unpassed, ending: Ending) -> Vec<String> {
    let mut out = Vec::new();
    let r_s = sc.controller.r_s;
    let all = s.passed == s.robots;
    let stopped = ending == Ending::Stopped;
    let mut first = match (all, s.all_passed_at_s) {
        (true, Some(t)) => format!("All {} robots passed the finishing line, the last at {t:.1} s", s.robots),
        (true, None) => format!("All {} robots passed the finishing line", s.robots),
        _ if stopped => format!(
            "The run was stopped by a signal after {:.1} s of the {:.1} s planned: {} of {} robots had passed the finishing line",
            s.duration_s, sc.duration_s, s.passed, s.robots
        ),
        _ => format!("{} of {} robots passed the finishing line in {:.1} s", s.passed, s.robots, s.duration_s),
    };
    if !unpassed.is_empty() {
        let w: Vec<String> = unpassed.iter().map(|(i, f)| format!("{i} at {:.0} %", 100.0 * f)).collect();
        first.push_str(&format!(" (still on the way: robot {} of the tube)", w.join(", ")));
    }
    first.push('.');
    out.push(first);
    let mut second = Vec::new();
    if s.collisions > 0 {
        let closest = s.min_separation_m.map(|d| format!(", closest {d:.3} m")).unwrap_or_default();
        second.push(format!(
            "{} collision{} — two robots closer than 2 r_s = {:.2} m (their safety circles overlapped{closest})",
            s.collisions,
            if s.collisions == 1 { "" } else { "s" },
            2.0 * r_s
        ));
    } else if s.robots > 1 {
        second.push(format!("no collision: no two robots came closer than 2 r_s = {:.2} m", 2.0 * r_s));
    }
    if s.dt_all_min < 0.0 {
        second.push(format!(
            "robots went inside the r_s margin of the wall: their summed depth peaked at {:.3} m (min d_t,all)",
            -s.dt_all_min
        ));
    }
    let noisy = sc.noise.enabled && sc.noise.sigma_p > 0.0;
    if !all && !stopped && sc.controller.kind == ControllerKind::Robust && noisy {
        second.push(format!(
            "not passing yet is expected here: the robust controller under odometry noise σ_p = {} trades speed for safety by design (the paper's Remark 2)",
            sc.noise.sigma_p
        ));
    }
    if !second.is_empty() {
        out.push(second.into_iter().map(|t| format!("{}.", capitalise(t))).collect::<Vec<_>>().join(" "));
    }
    out
}

fn capitalise(s: String) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn figures() -> Value {
        json!({"passed": 6, "collisions": 0, "all_passed_at_s": null, "end_to_end": {"p99_us": 1200.0, "hdr": "x"}})
    }

    #[test]
    fn expectations_hold_or_fail() {
        let e: Expectations = "passed==6, collisions==0,end_to_end.p99_us<1500".parse().unwrap();
        assert!(e.check(&figures()).unwrap().iter().all(|c| c.holds));
        let e: Expectations = "passed>=7,end_to_end.p99_us<=1000,collisions!=1".parse().unwrap();
        let holds: Vec<bool> = e.check(&figures()).unwrap().iter().map(|c| c.holds).collect();
        assert_eq!(holds, [false, false, true]);
        let e: Expectations = "all_passed_at_s<100".parse().unwrap();
        assert!(!e.check(&figures()).unwrap()[0].holds, "an absent figure fails a bound");
    }

    #[test]
    fn bad_expressions_and_fields_are_named() {
        for bad in ["passed", "==6", "passed==", "pas sed==6", "passed=6"] {
            assert!(matches!(bad.parse::<Expectations>(), Err(ExpectError::Syntax(_))), "{bad}");
        }
        assert!(matches!("passed==six".parse::<Expectations>(), Err(ExpectError::Number { .. })));
        for bad in ["passed===6", "passed=<6", "passed<<6", "passed==6==7", "passed<6>"] {
            assert!(bad.parse::<Expectations>().is_err(), "{bad}");
        }
        for bad in ["passed==nan", "passed<inf", "end_to_end.p99_us<1e999", "collisions>-infinity"] {
            let err = bad.parse::<Expectations>().unwrap_err();
            assert!(matches!(err, ExpectError::NotFinite { .. }), "{bad}: {err}");
            assert!(err.to_string().contains("not a finite number"), "{err}");
        }
        let e = Expectations::parse_unchecked("pased==6").unwrap();
        let err = e.check(&figures()).unwrap_err().to_string();
        assert!(err.contains("no field `pased`") && err.contains("end_to_end.p99_us"), "{err}");
        let e = Expectations::parse_unchecked("end_to_end==1").unwrap();
        assert!(matches!(e.check(&figures()), Err(ExpectError::NotNumber { .. })));
    }

    #[test]
    fn empty_and_unknown_expectations_are_refused_when_parsed() {
        for empty in ["", " ", ",", " , ,"] {
            let err = empty.parse::<Expectations>().unwrap_err();
            assert_eq!(err, ExpectError::Empty, "{empty:?}");
            assert!(err.to_string().contains("e.g. `--expect passed==6"), "{err}");
        }
        let err = "passed==6,robot==2".parse::<Expectations>().unwrap_err().to_string();
        assert!(err.contains("no field `robot`") && err.contains("collisions"), "{err}");
        assert!(matches!("end_to_end<5".parse::<Expectations>(), Err(ExpectError::NotNumber { .. })));
        let ok = "passed==6,end_to_end.p99_us<1500,jitter.world.p99_us<100,deadline_misses.world==0,faults.agent_deaths==0,all_passed_at_s<60";
        assert_eq!(ok.parse::<Expectations>().unwrap().0.len(), 6);
    }

    #[test]
    fn junit_has_one_testcase_per_expectation_and_a_failure_for_each_that_failed() {
        let e: Expectations = "passed==6,end_to_end.p99_us<1000,collisions<=0".parse().unwrap();
        let checked = e.check(&figures()).unwrap();
        let x = junit_xml("paper-sim<&>", &checked);
        assert!(
            x.starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites tests=\"3\" failures=\"1\""),
            "{x}"
        );
        assert!(x.contains("<testsuite name=\"swarm.paper-sim&lt;&amp;&gt;\" tests=\"3\" failures=\"1\""), "{x}");
        assert_eq!(x.matches("<testcase ").count(), 3, "{x}");
        assert_eq!(x.matches("<failure ").count(), 1, "{x}");
        assert!(x.contains("name=\"passed == 6\"><system-out>is 6</system-out></testcase>"), "{x}");
        assert!(x.contains("name=\"collisions &lt;= 0\"><system-out>is 0</system-out>"), "{x}");
        assert!(
            x.contains("name=\"end_to_end.p99_us &lt; 1000\"><failure message=\"end_to_end.p99_us is 1200, expected &lt; 1000\""),
            "{x}"
        );
        assert!(x.ends_with("  </testsuite>\n</testsuites>\n"));
        assert_eq!(xml_escape("a\u{1b}b'\""), "a\u{fffd}b&apos;&quot;");
    }

    #[test]
    fn the_verdict_explains_collisions_and_slowness() {
        let sc = Scenario::load("paper-sim").unwrap();
        let s = Summary {
            scenario: "paper-sim".into(),
            controller: "robust".into(),
            seed: 1,
            robots: 6,
            duration_s: 60.0,
            mode: "realtime".into(),
            dt_all_integral: 0.0,
            dt_all_min: 0.0,
            min_separation_m: Some(0.15),
            collisions: 1,
            boundary_violation_fraction: 0.0,
            passed: 0,
            all_passed_at_s: None,
            median_progress_m: 0.0,
            median_progress_fraction: 0.0,
            mean_speed_along_tube_mps: 0.0,
            progress: Vec::new(),
            trajectory_digest: String::new(),
        };
        let v = verdict(&s, &sc, &vec![(2, 0.5)], Ending::Finished);
        assert!(v[0].starts_with("0 of 6 robots passed") && v[0].contains("robot 2 at 50 %"), "{v:?}");
        assert!(v[1].contains("1 collision") && v[1].contains("closest 0.150 m"), "{v:?}");
        if sc.controller.kind == ControllerKind::Robust && sc.noise.enabled {
            assert!(v[1].contains("Remark 2"), "{v:?}");
        }
        let stopped = Summary { duration_s: 4.25, collisions: 0, ..s.clone() };
        let v = verdict(&stopped, &sc, &vec![(2, 0.1)], Ending::Stopped);
        assert!(v[0].starts_with("The run was stopped by a signal after 4.2 s of the 33.0 s planned: 0 of 6"), "{v:?}");
        assert!(v[0].contains("robot 2 at 10 %"), "{v:?}");
        assert!(v.iter().all(|l| !l.contains("expected") && !l.contains("Remark 2")), "{v:?}");
        let ok = Summary { passed: 6, collisions: 0, all_passed_at_s: Some(41.0), ..s };
        let v = verdict(&ok, &sc, &vec![], Ending::Finished);
        assert!(v[0].starts_with("All 6 robots passed") && v[1].starts_with("No collision"), "{v:?}");
    }
}
