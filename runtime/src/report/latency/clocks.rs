//! Stamps of other hosts' clocks in a split run (agents on another host, over the Zenoh
//! bridge). A remote agent's command carries its own host's CLOCK_MONOTONIC in
//! `header.publish_time_ns`, beside the world host's stamps of the inputs it used. The world
//! host's bridge estimates each peer's offset and writes it to `<run>/clocks.json`
//! ([`HostClock`]); the report converts the remote commands' publish stamps with it before the
//! figures that compare them with this host's stamps (`sensor_to_command`,
//! `command_to_actuation`), and prints the offset's uncertainty beside them
//! ([`ClockConversion`]).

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
    /// Commands whose converted publish lies before the publish of the newest input they used
    /// by more than the uncertainty: impossible with a right estimate (0 then).
    pub inconsistent: u64,
}

/// One row of `applied_commands.csv`, the columns the conversion needs.
struct AppliedRow {
    robot: usize,
    cmd: Command,
    state_wall_ns: u64,
    applied_ns: u64,
}

fn read_applied(run_dir: &Path) -> Result<Vec<AppliedRow>, LatencyError> {
    let p = run_dir.join("applied_commands.csv");
    let text = std::fs::read_to_string(&p).map_err(|e| LatencyError::Read { path: p.clone(), error: e })?;
    let cols: Vec<&str> = APPLIED_HEADER.split(',').collect();
    let at = |name: &str| cols.iter().position(|c| *c == name).expect("a column of APPLIED_HEADER");
    let mut rows = Vec::new();
    for line in text.lines().skip(1) {
        let v: Vec<u64> = line.split(',').map_while(|x| x.parse().ok()).collect();
        if v.len() != cols.len() {
            continue; // a row cut short by a killed world
        }
        let mut cmd = Command::default();
        cmd.header.publish_time_ns = v[at("command_publish_ns")];
        cmd.odom_publish_time_ns = v[at("odom_publish_ns")];
        cmd.nbr_publish_time_ns = v[at("nbr_publish_ns")];
        cmd.odom_sample_time_ns = v[at("odom_sample_ns")];
        cmd.nbr_sample_time_ns = v[at("nbr_sample_ns")];
        cmd.compute_ns = v[at("compute_ns")];
        rows.push(AppliedRow {
            robot: v[at("robot")] as usize,
            cmd,
            state_wall_ns: v[at("state_wall_ns")],
            applied_ns: v[at("applied_ns")],
        });
    }
    Ok(rows)
}

/// Recomputes the [`CROSSING_KINDS`] histograms of each remote robot in `per_robot` from
/// `applied_commands.csv`, its commands' publish stamps converted with its host's clock.
pub(super) fn convert(
    run_dir: &Path,
    clocks: &[HostClock],
    per_robot: &mut [[Histogram; 5]],
) -> Result<Vec<ClockConversion>, LatencyError> {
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
        let n = per_robot.len();
        for &r in c.robots.iter().filter(|&&r| r < n) {
            let hs = &mut per_robot[r];
            (hs[0], hs[1]) = (Histogram::new(), Histogram::new());
            for row in rows.iter().filter(|row| row.robot == r) {
                let mut cmd = row.cmd;
                cmd.header.publish_time_ns = c.to_local(cmd.header.publish_time_ns);
                let l = CommandLatency::of(&cmd, row.state_wall_ns, row.applied_ns);
                hs[0].record_ns(l.sensor_to_command_ns);
                hs[1].record_ns(l.command_to_actuation_ns);
                let newest_input = cmd.odom_publish_time_ns.max(cmd.nbr_publish_time_ns);
                conv.commands += 1;
                conv.inconsistent += (cmd.header.publish_time_ns + c.uncertainty_ns < newest_input) as u64;
            }
        }
        out.push(conv);
    }
    Ok(out)
}
