//! Reading a recording back: into the payload types ([`Recording`]) or, the way a foreign
//! reader would, through each schema's definition ([`for_each_flat`]).

use std::collections::BTreeMap;
use std::path::Path;

use swarm_runtime::wire::msg::{Command, Header, Neighbors, Odometry, RobotTruth, MAX_ROBOTS};
use swarm_runtime::wire::schema;

use super::{RecordError, Topic};
use swarm_runtime::report::FileError;

/// One truth sample as recorded: the stamps and the valid robots.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSample {
    pub header: Header,
    pub robots: Vec<RobotTruth>,
}

/// A recording, decoded into the payload types (message order within a channel = file order).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub truth: Vec<TruthSample>,
    pub odometry: Vec<Vec<Odometry>>,
    pub neighbors: Vec<Vec<Neighbors>>,
    pub commands: Vec<Vec<Command>>,
    /// Metadata records by name (`swarm`, `recorder`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The scenario attachment, if present.
    pub scenario_toml: Option<String>,
    /// Messages per MCAP channel topic, as the file's statistics record gives them.
    pub channel_counts: BTreeMap<String, u64>,
}

/// Reads a whole MCAP file into memory.
pub fn read_file(path: &Path) -> Result<Vec<u8>, RecordError> {
    Ok(std::fs::read(path).map_err(FileError::to("cannot read", path))?)
}

impl Recording {
    /// Reads `path` (calls `progress` with the bytes of the file consumed so far, now and then).
    pub fn read(path: &Path, mut progress: impl FnMut(u64, u64)) -> Result<Self, RecordError> {
        let buf = read_file(path)?;
        let bad = |error: mcap::McapError| RecordError::NotMcap { path: path.to_path_buf(), error };
        let summary = mcap::Summary::read(&buf)
            .map_err(bad)?
            .ok_or_else(|| RecordError::NoSummary { path: path.to_path_buf() })?;
        let mut rec = Recording::default();
        for idx in &summary.metadata_indexes {
            let m = mcap::read::metadata(&buf, idx).map_err(bad)?;
            rec.metadata.insert(m.name, m.metadata);
        }
        for idx in &summary.attachment_indexes {
            if idx.name == "scenario.toml" {
                let a = mcap::read::attachment(&buf, idx).map_err(bad)?;
                rec.scenario_toml = Some(String::from_utf8_lossy(&a.data).into_owned());
            }
        }
        if let Some(stats) = &summary.stats {
            for (id, count) in &stats.channel_message_counts {
                if let Some(ch) = summary.channels.get(id).filter(|ch| !is_view_channel(&ch.topic)) {
                    rec.channel_counts.insert(ch.topic.clone(), *count);
                }
            }
        }
        // every robot index in the file is checked against this before anything is allocated for it
        let robots = rec.checked_robots(path)?;
        let total = buf.len() as u64;
        fn grow<T>(v: &mut Vec<Vec<T>>, i: usize) {
            if v.len() <= i {
                v.resize_with(i + 1, Vec::new);
            }
        }
        for (k, m) in mcap::MessageStream::new(&buf).map_err(bad)?.enumerate() {
            let m = m.map_err(bad)?;
            if is_view_channel(&m.channel.topic) {
                continue;
            }
            let topic = parse_topic(&m.channel.topic, robots, Some(path))?;
            let wrong = || RecordError::Undecodable {
                path: path.to_path_buf(),
                topic: m.channel.topic.clone(),
                def: topic.def().name,
            };
            match topic {
                Topic::Truth => {
                    let (header, robots) = schema::decode_truth_sample(&m.data).ok_or_else(wrong)?;
                    rec.truth.push(TruthSample { header, robots });
                }
                Topic::Odometry(i) => {
                    grow(&mut rec.odometry, i);
                    rec.odometry[i].push(schema::from_bytes(&m.data).ok_or_else(wrong)?);
                }
                Topic::Neighbors(i) => {
                    grow(&mut rec.neighbors, i);
                    rec.neighbors[i].push(schema::from_bytes(&m.data).ok_or_else(wrong)?);
                }
                Topic::Command(i) => {
                    grow(&mut rec.commands, i);
                    rec.commands[i].push(schema::from_bytes(&m.data).ok_or_else(wrong)?);
                }
            }
            if k % 65536 == 0 {
                progress(0, total);
            }
        }
        progress(total, total);
        Ok(rec)
    }

    /// Number of robots (from the metadata, else from the channels seen; at most `MAX_ROBOTS`).
    pub fn robots(&self) -> usize {
        self.metadata
            .get("swarm")
            .and_then(|m| m.get("robots"))
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| self.truth.first().map_or(self.odometry.len(), |t| t.robots.len()))
            .min(MAX_ROBOTS)
    }

    /// The robot count the metadata gives (`MAX_ROBOTS` without one); an error if no run can
    /// have it.
    fn checked_robots(&self, path: &Path) -> Result<usize, RecordError> {
        let Some(r) = self.metadata.get("swarm").and_then(|m| m.get("robots")) else { return Ok(MAX_ROBOTS) };
        match r.parse::<usize>() {
            Ok(n) if n <= MAX_ROBOTS => Ok(n),
            _ => Err(RecordError::RobotCount {
                path: path.to_path_buf(),
                robots: r.chars().take(40).collect(),
                max: MAX_ROBOTS,
            }),
        }
    }
}

/// The topic of channel `name`, a robot's only if its index is below `robots`.
fn parse_topic(name: &str, robots: usize, path: Option<&Path>) -> Result<Topic, RecordError> {
    let path = path.map(Path::to_path_buf);
    let out_of_range = |topic: &str| RecordError::RobotIndex { path: path.clone(), topic: topic.to_string(), robots };
    let robot_index = name.strip_prefix("swarm/robot/").and_then(|r| r.split_once('/')).map(|(i, _)| i);
    match Topic::parse(name) {
        Some(Topic::Odometry(i) | Topic::Neighbors(i) | Topic::Command(i)) if i >= robots => Err(out_of_range(name)),
        Some(t) => Ok(t),
        // an index of digits that does not parse below the cap
        None if robot_index.is_some_and(|i| !i.is_empty() && i.bytes().all(|b| b.is_ascii_digit())) => {
            Err(out_of_range(&name.chars().take(200).collect::<String>()))
        }
        None => Err(RecordError::UnknownChannel { path, topic: name.chars().take(200).collect() }),
    }
}

/// The Foxglove view channels (`/swarm/scene`, `/swarm/robot/I/live`) are pictures of the raw
/// ones, not contract messages: readers of the contract skip them.
pub fn is_view_channel(topic: &str) -> bool {
    topic.starts_with('/')
}

/// Decodes every message of an MCAP file through its schema's definition (the generic path a
/// foreign reader takes, see [`schema::flatten`]) and calls `f(topic, log_time, flat)`; an error
/// of `f` ends the loop and is returned.
pub fn for_each_flat(
    buf: &[u8],
    mut f: impl FnMut(&str, u64, &schema::Flat) -> Result<(), RecordError>,
) -> Result<u64, RecordError> {
    let mut n = 0;
    for m in mcap::MessageStream::new(buf).map_err(RecordError::NotMcapBuffer)? {
        let m = m.map_err(RecordError::NotMcapBuffer)?;
        if is_view_channel(&m.channel.topic) {
            continue;
        }
        let topic = parse_topic(&m.channel.topic, MAX_ROBOTS, None)?;
        let def = topic.def();
        if let Some(s) = &m.channel.schema {
            if s.name != def.name || s.encoding != schema::SCHEMA_ENCODING {
                return Err(RecordError::WrongSchema {
                    topic: m.channel.topic.clone(),
                    schema: s.name.clone(),
                    encoding: s.encoding.clone(),
                    expected: def.name,
                });
            }
        }
        let flat = schema::flatten(def, &m.data)
            .map_err(|error| RecordError::Decode { topic: m.channel.topic.clone(), error })?;
        f(&m.channel.topic, m.log_time, &flat)?;
        n += 1;
    }
    Ok(n)
}
