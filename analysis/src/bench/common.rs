//! What the benches share: a one-way hop's figures and its table rows (`swarm bench --remote`,
//! `swarm bench --ros2`), and the launcher options of a bench's run ([`super::run_opts`]'s
//! rule, for the benches whose options are not [`super::BenchOptions`]).

use std::path::Path;

use serde::Serialize;
use swarm_launch::RunOptions;
use swarm_runtime::model::Stepping;
use swarm_runtime::report::latency::Histogram;

/// One hop's figures, µs.
#[derive(Debug, Clone, Serialize)]
pub struct Hop {
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub samples: u64,
}

impl Hop {
    /// The figures of the hops (ns) in `h`.
    pub fn of(h: &Histogram) -> Self {
        let us = |q| h.quantile_ns(q) as f64 * 1e-3;
        Hop { p50_us: us(0.5), p99_us: us(0.99), max_us: us(1.0), samples: h.count() }
    }
}

/// A table of hops: the header line (`title`, p50, p99, max, n) and one line per `(name, hop)`,
/// the names in a column `width` wide.
pub fn hop_table(title: &str, width: usize, rows: &[(&str, &Hop)]) -> String {
    let mut s = format!("  {title:<width$} {:>9} {:>9} {:>9} {:>7}\n", "p50", "p99", "max", "n");
    for (name, h) in rows {
        s += &format!("  {name:<width$} {:>9.1} {:>9.1} {:>9.1} {:>7}\n", h.p50_us, h.p99_us, h.max_us, h.samples);
    }
    s
}

/// The launcher options of run `tag` of a bench writing under `out`, its iceoryx2 domains
/// named `<domain>-<tag>`, recorded or not: those of `swarm bench`'s own runs
/// ([`super::run_opts`]), without real-time settings.
pub fn bench_run_options(
    out: &Path,
    domain: &str,
    bin_dir: &Path,
    mode: Stepping,
    tag: &str,
    record: bool,
) -> RunOptions {
    let o = super::BenchOptions {
        robots: Vec::new(),
        duration_s: 0.0,
        lockstep_duration_s: None,
        repeats: 1,
        out: out.to_path_buf(),
        domain: domain.to_string(),
        bin_dir: bin_dir.to_path_buf(),
        record,
        floor_s: 0.0,
        realtime: Default::default(),
        background_load: 0,
    };
    super::run_opts(&o, mode, tag)
}
