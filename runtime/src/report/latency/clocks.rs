//! Stamps of other hosts' clocks in a split run (agents on another host, over the Zenoh
//! bridge). A remote agent publishes its command with its own host's CLOCK_MONOTONIC in
//! `header.publish_time_ns`, beside the world host's stamps of the inputs it used; the world
//! host's bridge converts that stamp onto the world host's clock with its estimate of the
//! peer's offset as it imports the command (docs/MODEL.md §5.1), so the world decides when the
//! command acts, and computes every figure, on one clock. The bridge also writes its estimate to
//! `<run>/clocks.json` ([`HostClock`]); the report checks the converted stamps of those robots
//! against causality and prints the offset's uncertainty beside the figures that compare a
//! converted stamp with a local one (`sensor_to_command`, `command_to_actuation`;
//! [`ClockConversion`]).

use super::*;

/// File in the run directory with the other hosts' clocks.
pub const CLOCKS_FILE: &str = "clocks.json";

/// Figures that compare a remote stamp with a local one (converted, ± the uncertainty).
pub const CROSSING_KINDS: [&str; 2] = ["sensor_to_command", "command_to_actuation"];

/// Another host's clock as this host's bridge estimated it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct HostClock {
    /// The other host (its bridge's Zenoh id).
    pub host: String,
    /// Robots whose commands carry that host's stamps.
    pub robots: Vec<usize>,
    /// Offset, that host's CLOCK_MONOTONIC − this host's, ns.
    pub offset_ns: i64,
    /// Bound on the offset's error (half the round trip of the sample it comes from), ns.
    pub uncertainty_ns: u64,
    /// Clock samples taken.
    pub samples: u64,
}

impl HostClock {
    /// A stamp of that host on this host's clock.
    pub fn to_local(&self, remote_ns: u64) -> u64 {
        (remote_ns as i128 - self.offset_ns as i128).clamp(0, u64::MAX as i128) as u64
    }
}

/// Writes `<run>/clocks.json` (atomically: a bridge rewrites it as its estimate improves).
pub fn write_clocks(run_dir: &Path, clocks: &[HostClock]) -> Result<(), LatencyError> {
    let p = run_dir.join(CLOCKS_FILE);
    let text = serde_json::to_vec_pretty(clocks).expect("serialises");
    crate::report::write_atomic(&p, &text).map_err(|e| LatencyError::Write { path: p, error: e })
}

/// Reads `<run>/clocks.json`; none when the file is absent (a run on one host).
pub fn read_clocks(run_dir: &Path) -> Result<Vec<HostClock>, LatencyError> {
    let p = run_dir.join(CLOCKS_FILE);
    let text = match std::fs::read_to_string(&p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(LatencyError::Read { path: p, error: e }),
    };
    serde_json::from_str(&text).map_err(|e| LatencyError::NotClocks { path: p, error: e })
}

/// How the report converted one host's stamps (`latency.json` `clocks`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClockConversion {
    pub host: String,
    pub robots: Vec<usize>,
    pub offset_ns: i64,
    /// ± this, on every figure of [`ClockConversion::figures`] of these robots (and on the
    /// swarm-wide ones they enter).
    pub uncertainty_ns: u64,
    /// The figures converted ([`CROSSING_KINDS`]).
    pub figures: Vec<String>,
    /// Commands converted (rows of `applied_commands.csv`).
    pub commands: u64,
    /// Commands whose converted stamp lay outside causality — before the publish of the newest
    /// input they used, or after their actuation — and which the world bounded into it
    /// ([`super::causal_publish_ns`]): within the uncertainty, the estimate's error.
    #[serde(default)]
    pub bounded: u64,
    /// Of those, the commands outside causality by more than the uncertainty: impossible with a
    /// right estimate (0 then; otherwise the estimate is off, e.g. the clocks drifted apart).
    pub inconsistent: u64,
}

/// One row of `applied_commands.csv`, the columns the check of the conversion needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct AppliedRow {
    pub robot: usize,
    /// The publish stamp as the world received it (converted by the bridge).
    pub stamp_ns: u64,
    pub newest_input_ns: u64,
    pub applied_ns: u64,
}

/// The rows of `<run>/applied_commands.csv` (the `csv` crate; columns by their header names).
/// A last row cut short — the file does not end with a line break, as a killed world leaves
/// it — is left out; any other row that is not whole numbers in every column is refused,
/// naming the file, the line and the column.
pub(super) fn read_applied(run_dir: &Path) -> Result<Vec<AppliedRow>, LatencyError> {
    use std::io::{Read, Seek, SeekFrom};
    let p = run_dir.join("applied_commands.csv");
    let read = |e: std::io::Error| LatencyError::Read { path: p.clone(), error: e };
    let mut f = std::fs::File::open(&p).map_err(read)?;
    let len = f.metadata().map_err(read)?.len();
    let mut last = [0u8];
    if len > 0 {
        f.seek(SeekFrom::End(-1)).and_then(|_| f.read_exact(&mut last)).map_err(read)?;
        f.rewind().map_err(read)?;
    }
    let cut = len > 0 && last[0] != b'\n';
    let bad = |line: u64, why: String| LatencyError::BadApplied { path: p.clone(), line, why };
    let mut r = csv::ReaderBuilder::new().flexible(true).from_reader(std::io::BufReader::new(f));
    let header = match r.headers() {
        Ok(h) => h.clone(),
        Err(e) => return Err(bad(1, format!("its header does not read: {e}"))),
    };
    let mut records = r.into_records().peekable();
    if len == 0 || (cut && records.peek().is_none()) {
        return Ok(Vec::new()); // the world was killed before its header was whole
    }
    let want = ["robot", "command_stamp_ns", "odom_publish_ns", "nbr_publish_ns", "applied_ns"];
    let mut at = [0; 5];
    for (k, name) in want.iter().enumerate() {
        at[k] = header
            .iter()
            .position(|c| c == *name)
            .ok_or_else(|| bad(1, format!("its header has no column `{name}` (expected {APPLIED_HEADER})")))?;
    }
    let mut rows = Vec::new();
    while let Some(rec) = records.next() {
        let is_last = records.peek().is_none();
        let rec = match rec {
            Ok(rec) => rec,
            Err(_) if cut && is_last => break,
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                return Err(bad(line, format!("does not read as CSV: {e}")));
            }
        };
        if cut && is_last {
            break; // a row cut short by a killed world
        }
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != header.len() {
            return Err(bad(line, format!("{} columns where the header has {}", rec.len(), header.len())));
        }
        let mut v = [0u64; 5];
        for (k, &i) in at.iter().enumerate() {
            let cell = &rec[i];
            v[k] =
                cell.parse().map_err(|_| bad(line, format!("column `{}` is {cell:?}, not a whole number", want[k])))?;
        }
        let robot = usize::try_from(v[0]).map_err(|_| bad(line, format!("robot {} is out of range", v[0])))?;
        rows.push(AppliedRow { robot, stamp_ns: v[1], newest_input_ns: v[2].max(v[3]), applied_ns: v[4] });
    }
    Ok(rows)
}

/// How each other host's commands were converted, checked against `applied_commands.csv`: the
/// world host's bridge converted their publish stamps on import (docs/MODEL.md §5.1), so the
/// world's figures are on one clock already and nothing is recomputed here; each converted stamp
/// is checked against causality (after the newest input it used, not after it acted).
pub(super) fn convert(run_dir: &Path, clocks: &[HostClock]) -> Result<Vec<ClockConversion>, LatencyError> {
    if clocks.is_empty() {
        return Ok(Vec::new());
    }
    let rows = read_applied(run_dir)?;
    let mut out = Vec::new();
    for c in clocks {
        let mut conv = ClockConversion {
            host: c.host.clone(),
            robots: c.robots.clone(),
            offset_ns: c.offset_ns,
            uncertainty_ns: c.uncertainty_ns,
            figures: CROSSING_KINDS.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        };
        for row in rows.iter().filter(|row| c.robots.contains(&row.robot)) {
            let u = c.uncertainty_ns;
            let early = row.stamp_ns < row.newest_input_ns;
            let late = row.stamp_ns > row.applied_ns;
            conv.commands += 1;
            conv.bounded += (early || late) as u64;
            conv.inconsistent += (row.stamp_ns.saturating_add(u) < row.newest_input_ns
                || row.stamp_ns > row.applied_ns.saturating_add(u)) as u64;
        }
        out.push(conv);
    }
    Ok(out)
}
