//! Parameter studies (`swarm sweep`): any scenario fields over lists or ranges, times seeds,
//! every combination run with the in-process simulation on all cores; one row per run with the
//! parameters and every summary field, as JSON or CSV, and a heat map (two parameters) or line
//! plot (one) of any metric, averaged over seeds.
//!
//! Deterministic: each run is a pure function of its scenario, runs are numbered in the order of
//! the cartesian product (first axis slowest, seeds fastest) and the table is in that order,
//! whatever the number of threads.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use serde_json::{Map, Value as Json};
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::scenario::{parse_value, Assignment, Prepared, Scenario, ScenarioError};
use toml::Value;

/// One swept field: its dotted key and the values it takes.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub key: String,
    pub values: Vec<Value>,
}

/// Splits at commas outside brackets and quotes.
fn split_top(raw: &str) -> Vec<&str> {
    let (mut out, mut depth, mut quoted, mut start) = (Vec::new(), 0i32, false, 0);
    for (i, c) in raw.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '[' | '{' if !quoted => depth += 1,
            ']' | '}' if !quoted => depth -= 1,
            ',' if !quoted && depth == 0 => {
                out.push(&raw[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&raw[start..]);
    out
}

/// `START:STOP:STEP`, inclusive of STOP (within a millionth of a step), as numbers.
fn range(raw: &str) -> Option<Result<Vec<Value>, String>> {
    let parts: Vec<&str> = raw.split(':').collect();
    if parts.len() != 3 {
        return None;
    }
    let nums: Vec<f64> = parts.iter().filter_map(|p| p.trim().parse().ok()).collect();
    if nums.len() != 3 {
        return None;
    }
    let (a, b, step) = (nums[0], nums[1], nums[2]);
    if !(step > 0.0 && step.is_finite() && a.is_finite() && b.is_finite() && b >= a) {
        return Some(Err(format!("range {raw}: needs START ≤ STOP and STEP > 0")));
    }
    let count = ((b - a) / step + 1e-6).floor() + 1.0; // finite, ≥ 1, compared before any cast
    if count > MAX_AXIS_VALUES as f64 {
        return Some(Err(format!("range {raw} has {count:.0} values (at most {MAX_AXIS_VALUES}); use a larger STEP")));
    }
    let n = count as usize;
    let ints = parts.iter().all(|p| p.trim().parse::<i64>().is_ok());
    Some(Ok((0..n)
        .map(|k| {
            let x = a + k as f64 * step;
            if ints {
                Value::Integer(x.round() as i64)
            } else {
                Value::Float((x * 1e12).round() / 1e12)
            }
        })
        .collect()))
}

impl Axis {
    /// `KEY=V1,V2,…` or `KEY=START:STOP:STEP` (numbers, STOP included).
    pub fn parse(s: &str) -> Result<Axis, ScenarioError> {
        let bad = |m: String| ScenarioError { field: s.to_string(), message: m };
        let a: Assignment = s.parse()?;
        let raw = s.split_once('=').map(|(_, r)| r.trim()).unwrap_or_default();
        let values = match range(raw) {
            Some(r) => r.map_err(bad)?,
            None => split_top(raw).into_iter().map(|v| parse_value(v.trim())).collect(),
        };
        if values.is_empty() || raw.is_empty() {
            return Err(bad("no values".into()));
        }
        Ok(Axis { key: a.key, values })
    }
}

/// Most values of one axis.
pub const MAX_AXIS_VALUES: usize = 10_000;
/// Most runs of one sweep (axes × seeds): every run's prepared scenario is held at once.
pub const MAX_RUNS: u64 = 100_000;

/// A sweep: a base scenario, the axes, and how many seeds per combination.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub base: Scenario,
    pub axes: Vec<Axis>,
    /// Seeds base.seed, base.seed + 1, … (count ≥ 1).
    pub seeds: u64,
}

/// A run's parameters: (axis key, value) in axis order.
pub type Params = Vec<(String, Value)>;

/// One run of a sweep: its parameters (axis key → value), seed and summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub params: Params,
    pub seed: u64,
    pub summary: Summary,
}

/// Renders a TOML value as a table cell (strings bare).
pub fn cell(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

impl Sweep {
    /// How many runs (saturating: [`Sweep::check`] refuses more than [`MAX_RUNS`]).
    pub fn len(&self) -> usize {
        self.runs().map_or(usize::MAX, |n| usize::try_from(n).unwrap_or(usize::MAX))
    }

    /// Axes × seeds, None if it does not fit in a u64.
    fn runs(&self) -> Option<u64> {
        self.axes.iter().try_fold(self.seeds, |n, a| n.checked_mul(a.values.len() as u64))
    }

    /// Refuses a sweep of no or more than [`MAX_RUNS`] runs, or whose seeds run past the largest
    /// seed; the message names the fix.
    pub fn check(&self) -> Result<u64, String> {
        if self.seeds == 0 {
            return Err("--seeds must be at least 1".into());
        }
        if self.base.seed.checked_add(self.seeds - 1).is_none() {
            return Err(format!(
                "seeds {} + {} runs past the largest seed {}; use a smaller --seeds or a smaller --set seed=…",
                self.base.seed,
                self.seeds,
                u64::MAX
            ));
        }
        let shape: Vec<String> =
            self.axes.iter().map(|a| a.values.len().to_string()).chain([format!("{} seeds", self.seeds)]).collect();
        match self.runs() {
            Some(n) if n <= MAX_RUNS => Ok(n),
            n => Err(format!(
                "the sweep has {} runs ({}), at most {MAX_RUNS} are run at once; use fewer values or seeds, or split it into several sweeps",
                n.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string()),
                shape.join(" × ")
            )),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The parameters of run `k` (first axis slowest, seed fastest).
    fn point(&self, mut k: usize) -> (Params, u64) {
        let seed = self.base.seed + (k as u64 % self.seeds);
        k /= self.seeds as usize;
        let mut params = vec![(String::new(), Value::Boolean(false)); self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            params[i] = (a.key.clone(), a.values[k % a.values.len()].clone());
            k /= a.values.len();
        }
        (params, seed)
    }

    /// Run `k`'s scenario, prepared (validated); an error names the key and the combination.
    fn prepare_one(&self, k: usize) -> Result<(Params, Prepared), ScenarioError> {
        let (params, seed) = self.point(k);
        let mut sc = self.base.clone();
        sc.seed = seed;
        let sets: Vec<Assignment> =
            params.iter().map(|(key, value)| Assignment { key: key.clone(), value: value.clone() }).collect();
        let at = || sets.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(" ");
        sc.apply_sets(&sets)
            .map_err(|e| ScenarioError { field: e.field, message: format!("{} (at {})", e.message, at()) })?;
        let prep = sc
            .prepare()
            .map_err(|e| ScenarioError { field: e.field, message: format!("{} (at {})", e.message, at()) })?;
        Ok((params, prep))
    }

    /// Every run's scenario, prepared (validated) on `threads` threads (building and checking
    /// the tube takes ~10 ms a run): the first invalid one in table order is an error naming the
    /// key and the combination.
    pub fn prepare(&self, threads: usize) -> Result<Vec<(Params, Prepared)>, ScenarioError> {
        let n = self.len();
        let chunk = n.div_ceil(threads.clamp(1, n.max(1))).max(1);
        let mut out: Vec<Option<Result<(Params, Prepared), ScenarioError>>> = (0..n).map(|_| None).collect();
        std::thread::scope(|s| {
            for (t, slots) in out.chunks_mut(chunk).enumerate() {
                s.spawn(move || {
                    for (i, slot) in slots.iter_mut().enumerate() {
                        *slot = Some(self.prepare_one(t * chunk + i));
                    }
                });
            }
        });
        out.into_iter().map(|r| r.expect("every run prepared")).collect()
    }

    /// Runs every combination in-process (`swarm sim`'s tasks) on `threads` threads;
    /// `done(finished, total)` after each run.
    pub fn run(&self, threads: usize, done: &(dyn Fn(usize, usize) + Sync)) -> Result<Vec<Row>, ScenarioError> {
        let jobs = self.prepare(threads)?;
        let out = execute(&jobs, threads, &in_process, done);
        Ok(out.rows.into_iter().map(|r| r.expect("every run ran")).collect())
    }
}

/// One run with the in-process simulation (a runner of [`execute`]).
pub fn in_process(_: usize, prep: &Prepared) -> Result<Summary, std::convert::Infallible> {
    Ok(swarm_sim::run(prep, None, false).expect("no trace, so a run cannot fail").0)
}

/// What [`execute`] produced: a row per run in table order (None for a run that did not
/// finish), and the errors of the runs that failed (run index, error).
#[derive(Debug)]
pub struct Executed<E> {
    pub rows: Vec<Option<Row>>,
    pub errors: Vec<(usize, E)>,
}

/// A rough cost of a run for the scheduler (an estimate, not a measurement): physics steps ×
/// robots × (robots + 8), as each robot's work grows with its neighbour count.
fn cost(p: &Prepared) -> u64 {
    let m = p.scenario.robots as u64;
    p.scenario.total_steps() * m * (m + 8)
}

/// Runs `jobs` with `runner(run index, scenario)` on `threads` threads, the costliest runs
/// first (so that no long run starts last and leaves the other threads idle); the table order
/// is that of `jobs` whatever the schedule. After the first error no further run starts (the
/// runs under way finish). `done(finished, total)` after each run.
pub fn execute<E: Send>(
    jobs: &[(Params, Prepared)],
    threads: usize,
    runner: &(dyn Fn(usize, &Prepared) -> Result<Summary, E> + Sync),
    done: &(dyn Fn(usize, usize) + Sync),
) -> Executed<E> {
    let total = jobs.len();
    let mut order: Vec<usize> = (0..total).collect();
    // stable: equal costs keep the table order
    order.sort_by_key(|&k| std::cmp::Reverse(cost(&jobs[k].1)));
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let rows: Mutex<Vec<Option<Row>>> = Mutex::new(vec![None; total]);
    let errors: Mutex<Vec<(usize, E)>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, total.max(1)) {
            s.spawn(|| {
                while !failed.load(Ordering::Relaxed) {
                    let Some(&k) = order.get(next.fetch_add(1, Ordering::Relaxed)) else { break };
                    let (params, prep) = &jobs[k];
                    match runner(k, prep) {
                        Ok(summary) => {
                            let row = Row { params: params.clone(), seed: prep.scenario.seed, summary };
                            rows.lock().expect("no thread panics holding the lock")[k] = Some(row);
                        }
                        Err(e) => {
                            failed.store(true, Ordering::Relaxed);
                            errors.lock().expect("no thread panics holding the lock").push((k, e));
                        }
                    }
                    done(finished.fetch_add(1, Ordering::Relaxed) + 1, total);
                }
            });
        }
    });
    let mut errors = errors.into_inner().expect("threads joined");
    errors.sort_by_key(|(k, _)| *k);
    Executed { rows: rows.into_inner().expect("threads joined"), errors }
}

/// The parameters of a run as `key=value …` (for messages).
pub fn describe(params: &Params, seed: u64) -> String {
    let mut parts: Vec<String> = params.iter().map(|(k, v)| format!("{k}={}", cell(v))).collect();
    parts.push(format!("seed={seed}"));
    parts.join(" ")
}

/// The scalar summary fields, in their JSON order (everything but the per-robot list).
fn summary_object(s: &Summary) -> Map<String, Json> {
    match serde_json::to_value(s).expect("a summary serialises") {
        Json::Object(m) => m,
        _ => unreachable!("a summary is an object"),
    }
}

fn toml_to_json(v: &Value) -> Json {
    serde_json::to_value(v).unwrap_or(Json::Null)
}

/// One JSON object per run: the parameters (by key), `seed`, then every summary field.
pub fn to_json(rows: &[Row]) -> Json {
    Json::Array(
        rows.iter()
            .map(|r| {
                let mut m = Map::new();
                for (k, v) in &r.params {
                    m.insert(k.clone(), toml_to_json(v));
                }
                m.insert("seed".into(), Json::from(r.seed));
                let mut s = summary_object(&r.summary);
                s.remove("seed");
                m.extend(s);
                Json::Object(m)
            })
            .collect(),
    )
}

fn csv_cell(v: &Json) -> String {
    match v {
        Json::Null => String::new(),
        Json::String(s) => s.clone(),
        Json::Array(a) => a
            .iter()
            .map(|x| x.get("progress_m").and_then(Json::as_f64).map_or_else(|| x.to_string(), |p| format!("{p:.4}")))
            .collect::<Vec<_>>()
            .join(";"),
        v => v.to_string(),
    }
}

/// One CSV line per run, same columns as [`to_json`]; `progress` holds each robot's progress_m
/// joined by `;`.
pub fn to_csv(rows: &[Row]) -> String {
    let objs = match to_json(rows) {
        Json::Array(a) => a,
        _ => unreachable!(),
    };
    let Some(Json::Object(first)) = objs.first() else { return String::new() };
    let cols: Vec<&String> = first.keys().collect();
    let mut w = csv::Writer::from_writer(Vec::new());
    let rows = std::iter::once(cols.iter().map(|c| c.to_string()).collect::<Vec<_>>())
        .chain(objs.iter().map(|o| cols.iter().map(|c| csv_cell(o.get(c.as_str()).unwrap_or(&Json::Null))).collect()));
    for r in rows {
        w.write_record(&r).expect("writing to memory does not fail");
    }
    String::from_utf8(w.into_inner().expect("writing to memory does not fail")).expect("cells are UTF-8")
}

/// One line per combination of parameters (rows of one combination are adjacent): the
/// parameters, then the runs and, over their seeds, mean collisions, passed, median progress
/// fraction and ∫|d_t,all|, as an aligned table.
pub fn summary_table(rows: &[Row]) -> String {
    let mut t = crate::table::new(["parameters", "runs", "collisions", "passed", "median progress", "∫|d_t,all|"]);
    let mut i = 0;
    while i < rows.len() {
        let j = (i..rows.len()).find(|&j| rows[j].params != rows[i].params).unwrap_or(rows.len());
        let g = &rows[i..j];
        let n = g.len() as f64;
        let mean = |f: &dyn Fn(&Row) -> f64| g.iter().map(f).sum::<f64>() / n;
        let params: Vec<String> = rows[i].params.iter().map(|(k, v)| format!("{k}={}", cell(v))).collect();
        t.add_row([
            params.join(" "),
            g.len().to_string(),
            format!("{:.2}", mean(&|r| r.summary.collisions as f64)),
            format!("{:.2}/{}", mean(&|r| r.summary.passed as f64), rows[i].summary.robots),
            format!("{:.3}", mean(&|r| r.summary.median_progress_fraction)),
            format!("{:.4}", mean(&|r| r.summary.dt_all_integral)),
        ]);
        i = j;
    }
    crate::table::render(t, 1..)
}

/// A metric of a row by summary field name (numbers; booleans and null as 0/1 and NaN).
pub fn metric(row: &Row, name: &str) -> Option<f64> {
    let m = summary_object(&row.summary);
    match m.get(name)? {
        Json::Number(n) => n.as_f64(),
        Json::Bool(b) => Some(*b as u8 as f64),
        Json::Null => Some(f64::NAN),
        _ => None,
    }
}

/// The mean of `metric` over seeds for each combination of the values of `x` and `y` (a
/// parameter key each; `y` None for a line): (x value, y value, mean, runs).
pub fn grid(rows: &[Row], metric_name: &str, x: &str, y: Option<&str>) -> Vec<(String, String, f64, usize)> {
    let mut cells: Vec<(String, String, f64, usize)> = Vec::new();
    for r in rows {
        let get = |k: &str| r.params.iter().find(|(key, _)| key == k).map(|(_, v)| cell(v)).unwrap_or_default();
        let (xv, yv) = (get(x), y.map(get).unwrap_or_default());
        let v = metric(r, metric_name).unwrap_or(f64::NAN);
        match cells.iter_mut().find(|c| c.0 == xv && c.1 == yv) {
            Some(c) => {
                c.2 += v;
                c.3 += 1;
            }
            None => cells.push((xv, yv, v, 1)),
        }
    }
    for c in &mut cells {
        c.2 /= c.3 as f64;
    }
    cells
}
