//! The per-process latency files and the run's merged report (`latency.json`).

use super::*;

/// What one process writes to `<run>/latency/<process>.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessLatency {
    /// `world`, `relative_sensor` or `robot_agent-<i>` (as in the statistics).
    pub process: String,
    /// Deadline misses of its loop (module doc).
    pub deadline_misses: u64,
    /// Histograms by name ([`Histogram::encode`]): `jitter`, and from the world
    /// `robot/{i}/{kind}` for each of [`COMMAND_KINDS`].
    pub histograms: BTreeMap<String, String>,
    /// The world's [`SimClock`] points: (simulated time, CLOCK_MONOTONIC of its publish), ns.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sim_clock: Vec<[u64; 2]>,
}

impl ProcessLatency {
    /// A record for `process` with its loop's `jitter` and `deadline_misses`.
    pub fn new(process: &str, jitter: &Histogram, deadline_misses: u64) -> Self {
        let mut histograms = BTreeMap::new();
        histograms.insert("jitter".to_string(), jitter.encode());
        Self { process: process.to_string(), deadline_misses, histograms, sim_clock: Vec::new() }
    }

    /// Where `process` writes in `run_dir`.
    pub fn path(run_dir: &Path, process: &str) -> PathBuf {
        run_dir.join("latency").join(format!("{process}.json"))
    }

    /// Writes it to [`ProcessLatency::path`] (directory created).
    pub fn write(&self, run_dir: &Path) -> Result<(), LatencyError> {
        let p = Self::path(run_dir, &self.process);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| LatencyError::Create { path: d.to_path_buf(), error: e })?;
        }
        std::fs::write(&p, serde_json::to_string(self).expect("serialises"))
            .map_err(|e| LatencyError::Write { path: p, error: e })
    }

    fn hist(&self, key: &str) -> Result<Option<Histogram>, LatencyError> {
        self.histograms
            .get(key)
            .map(|t| {
                Histogram::decode(t).map_err(|e| LatencyError::Histogram {
                    process: self.process.clone(),
                    key: key.to_string(),
                    error: Box::new(e),
                })
            })
            .transpose()
    }
}

/// Latency figures of one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotLatency {
    pub robot: usize,
    pub sensor_to_command: Figures,
    pub command_to_actuation: Figures,
    pub end_to_end: Figures,
    /// Sample → the first published state reflecting the command (absent in older runs).
    #[serde(default)]
    pub end_to_state: Figures,
    pub compute: Figures,
    /// Its agent's loop jitter.
    pub jitter: Figures,
    /// Its agent's deadline misses.
    pub deadline_misses: u64,
}

/// `latency.json`: the whole swarm's figures (merged over robots), each loop's jitter and each
/// process's deadline misses (`world`, `relative_sensor`, `robot_agent` = all agents merged),
/// per robot under `robots`, and under `clocks` how the stamps of other hosts were converted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    pub sensor_to_command: Figures,
    pub command_to_actuation: Figures,
    pub end_to_end: Figures,
    /// Sample → the first published state reflecting the command (absent in older runs).
    #[serde(default)]
    pub end_to_state: Figures,
    pub compute: Figures,
    pub jitter: BTreeMap<String, Figures>,
    pub deadline_misses: BTreeMap<String, u64>,
    pub robots: Vec<RobotLatency>,
    /// Other hosts' clocks the figures of their robots were converted with (empty on one
    /// host; absent in older runs).
    #[serde(default)]
    pub clocks: Vec<ClockConversion>,
}

/// Name under which all agents are merged in [`LatencyReport::jitter`] and `deadline_misses`.
pub const AGENTS: &str = "robot_agent";

/// Builds the report of a run with `robots` robots from `<run>/latency/*.json`. A process that
/// wrote nothing (it was killed) contributes empty histograms.
pub fn build_report(run_dir: &Path, robots: usize) -> Result<LatencyReport, LatencyError> {
    let dir = run_dir.join("latency");
    let mut files = BTreeMap::new();
    let entries = std::fs::read_dir(&dir).map_err(|e| LatencyError::Read { path: dir.clone(), error: e })?;
    for e in entries.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "json") {
            let text = std::fs::read_to_string(&p).map_err(|e| LatencyError::Read { path: p.clone(), error: e })?;
            let pl: ProcessLatency =
                serde_json::from_str(&text).map_err(|e| LatencyError::NotRecord { path: p.clone(), error: e })?;
            files.insert(pl.process.clone(), pl);
        }
    }
    let empty = ProcessLatency::default();
    let world = files.get("world").unwrap_or(&empty);
    let mut hists: Vec<[Histogram; 5]> = vec![Default::default(); robots];
    for (i, hs) in hists.iter_mut().enumerate() {
        for (k, kind) in COMMAND_KINDS.iter().enumerate() {
            if let Some(h) = world.hist(&format!("robot/{i}/{kind}"))? {
                hs[k] = h;
            }
        }
    }
    let clocks = convert(run_dir, &read_clocks(run_dir)?)?;
    let mut totals: [Histogram; 5] = Default::default();
    let mut agents_jitter = Histogram::new();
    let mut agents_misses = 0;
    let mut per_robot = Vec::with_capacity(robots);
    for (i, hs) in hists.iter().enumerate() {
        for (t, h) in totals.iter_mut().zip(hs) {
            t.merge(h);
        }
        let agent = files.get(&format!("robot_agent-{i}")).unwrap_or(&empty);
        let jitter = agent.hist("jitter")?.unwrap_or_default();
        agents_jitter.merge(&jitter);
        agents_misses += agent.deadline_misses;
        per_robot.push(RobotLatency {
            robot: i,
            sensor_to_command: hs[0].figures(),
            command_to_actuation: hs[1].figures(),
            end_to_end: hs[2].figures(),
            end_to_state: hs[3].figures(),
            compute: hs[4].figures(),
            jitter: jitter.figures(),
            deadline_misses: agent.deadline_misses,
        });
    }
    let mut jitter = BTreeMap::new();
    let mut misses = BTreeMap::new();
    for p in ["world", "relative_sensor"] {
        let f = files.get(p).unwrap_or(&empty);
        jitter.insert(p.to_string(), f.hist("jitter")?.unwrap_or_default().figures());
        misses.insert(p.to_string(), f.deadline_misses);
    }
    jitter.insert(AGENTS.to_string(), agents_jitter.figures());
    misses.insert(AGENTS.to_string(), agents_misses);
    let [s2c, c2a, e2e, e2s, compute] = totals;
    Ok(LatencyReport {
        sensor_to_command: s2c.figures(),
        command_to_actuation: c2a.figures(),
        end_to_end: e2e.figures(),
        end_to_state: e2s.figures(),
        compute: compute.figures(),
        jitter,
        deadline_misses: misses,
        robots: per_robot,
        clocks,
    })
}

/// Removes the latency files of an earlier run from `run_dir` (before a new run uses it).
pub fn clear_run(run_dir: &Path) {
    let _ = std::fs::remove_dir_all(run_dir.join("latency"));
    let _ = std::fs::remove_file(run_dir.join("latency.json"));
    let _ = std::fs::remove_file(run_dir.join("applied_commands.csv"));
    let _ = std::fs::remove_file(run_dir.join(CLOCKS_FILE));
}

/// Builds the report and writes it to `<run>/latency.json`.
pub fn write_report(run_dir: &Path, robots: usize) -> Result<LatencyReport, LatencyError> {
    let r = build_report(run_dir, robots)?;
    let p = run_dir.join("latency.json");
    std::fs::write(&p, serde_json::to_string_pretty(&r).expect("serialises"))
        .map_err(|e| LatencyError::Write { path: p, error: e })?;
    Ok(r)
}

/// Reads `<run>/latency.json`.
pub fn read_report(run_dir: &Path) -> Result<LatencyReport, LatencyError> {
    let p = run_dir.join("latency.json");
    let text = std::fs::read_to_string(&p).map_err(|e| LatencyError::Read { path: p.clone(), error: e })?;
    serde_json::from_str(&text).map_err(|e| LatencyError::NotReport { path: p, error: e })
}
