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

/// A table of hops (`comfy-table`, as the other reports): the header line (`title`, p50, p99,
/// max, n) and one line per `(name, hop)`, every line indented by two spaces.
pub fn hop_table(title: &str, rows: &[(&str, &Hop)]) -> String {
    let mut t = crate::table::new([title, "p50", "p99", "max", "n"]);
    for (name, h) in rows {
        t.add_row([
            name.to_string(),
            format!("{:.1}", h.p50_us),
            format!("{:.1}", h.p99_us),
            format!("{:.1}", h.max_us),
            h.samples.to_string(),
        ]);
    }
    crate::table::render(t, 1..).lines().map(|l| format!("  {l}\n")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hop_table_aligns_its_columns() {
        let a = Hop { p50_us: 41.4, p99_us: 93.1, max_us: 374.8, samples: 2000 };
        let b = Hop { p50_us: 2154.5, p99_us: 10575.9, max_us: 14213.1, samples: 7 };
        let s = hop_table("one-way hop (µs)", &[("short", &a), ("a much longer name → here", &b)]);
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines.len(), 3, "{s}");
        assert!(lines.iter().all(|l| l.starts_with("  ")), "{s}");
        assert!(lines[1].contains("41.4") && lines[2].contains("14213.1"), "{s}");
        // numbers right-aligned: every line ends at the same column (counted in chars)
        let ends: Vec<usize> = lines.iter().map(|l| l.chars().count()).collect();
        assert!(ends.windows(2).all(|w| w[0] == w[1]), "{s}");
    }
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
