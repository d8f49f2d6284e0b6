//! `swarm export --rosbag2`: a rosbag2 directory of a recording — the ROS 2 topics of
//! docs/ROS2.md made from `record.mcap` by the bridge's own mapping ([`crate::map::Mapper`]), in
//! one MCAP file (profile `ros2`, `ros2msg` schemas, CDR messages, zstd chunks) and the
//! `metadata.yaml` beside it as rosbag2 (Jazzy, version 9) writes it. `ros2 bag play` plays it.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use mcap::records::MessageHeader;
use serde::Serialize;
use swarm_record::Recording;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::wire::{msg as wire, schema};

use crate::dds::QosKind;
use crate::map::{Mapper, Out, Rates};
use crate::msg::{schema_text, RosMessage};

/// The CDR encapsulation header of a little-endian, plain CDR payload.
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// A message's bag bytes: encapsulation header, then its CDR.
pub fn cdr<M: Serialize>(m: &M) -> anyhow::Result<Vec<u8>> {
    let body = rustdds::cdr_encoding::to_vec::<M, byteorder::LittleEndian>(m).map_err(|e| anyhow!("CDR: {e}"))?;
    let mut out = CDR_LE.to_vec();
    out.extend(body);
    Ok(out)
}

/// The inverse of [`cdr`] after its encapsulation header: a little-endian CDR body decoded as
/// `M` (what `swarm play` reads from a bag).
pub fn from_cdr_body<M: serde::de::DeserializeOwned>(body: &[u8]) -> Result<M, String> {
    rustdds::cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(body)
        .map(|(m, _)| m)
        .map_err(|e| format!("CDR: {e}"))
}

/// What the export wrote.
#[derive(Debug, Clone, Default)]
pub struct Exported {
    /// The bag's MCAP file.
    pub file: PathBuf,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
}

/// rosbag2's QoS YAML of a topic of `kind` (one offered profile).
fn qos_yaml(kind: QosKind, indent: &str) -> String {
    let q = crate::dds::qos(kind);
    let depth = match q.history {
        ros2_client::qos::History::KeepLast { depth } => depth,
        ros2_client::qos::History::KeepAll => 0,
    };
    let rel = match q.reliability {
        ros2_client::qos::Reliability::BestEffort => "best_effort",
        ros2_client::qos::Reliability::Reliable { .. } => "reliable",
    };
    let inf = "\n    sec: 9223372036\n    nsec: 854775807".replace('\n', &format!("\n{indent}"));
    format!(
        "{indent}- history: keep_last\n{indent}  depth: {depth}\n{indent}  reliability: {rel}\n{indent}  durability: volatile\n\
         {indent}  deadline:{inf}\n{indent}  lifespan:{inf}\n{indent}  liveliness: automatic\n\
         {indent}  liveliness_lease_duration:{inf}\n{indent}  avoid_ros_namespace_conventions: false\n"
    )
}

struct Chan {
    id: u16,
    ty: String,
    kind: QosKind,
    seq: u32,
    count: u64,
}

struct Bag<W: Write + std::io::Seek> {
    w: mcap::Writer<W>,
    schemas: BTreeMap<String, u16>,
    chans: BTreeMap<String, Chan>,
    first: Option<u64>,
    last: u64,
}

impl<W: Write + std::io::Seek> Bag<W> {
    fn write<M: RosMessage>(&mut self, topic: &str, kind: QosKind, m: &M, log_ns: u64) -> anyhow::Result<()> {
        if !self.chans.contains_key(topic) {
            let ty = M::type_name();
            let sid = match self.schemas.get(&ty) {
                Some(&s) => s,
                None => {
                    let s = self.w.add_schema(&ty, "ros2msg", schema_text::<M>().as_bytes())?;
                    self.schemas.insert(ty.clone(), s);
                    s
                }
            };
            let meta = BTreeMap::from([("offered_qos_profiles".to_string(), qos_yaml(kind, ""))]);
            let id = self.w.add_channel(sid, topic, "cdr", &meta)?;
            self.chans.insert(topic.to_string(), Chan { id, ty, kind, seq: 0, count: 0 });
        }
        let c = self.chans.get_mut(topic).expect("added above");
        let h = MessageHeader { channel_id: c.id, sequence: c.seq, log_time: log_ns, publish_time: log_ns };
        self.w.write_to_known_channel(&h, &cdr(m)?)?;
        c.seq = c.seq.wrapping_add(1);
        c.count += 1;
        self.first.get_or_insert(log_ns);
        self.last = self.last.max(log_ns);
        Ok(())
    }

    fn out(&mut self, o: Out, log_ns: u64) -> anyhow::Result<()> {
        let topic = o.topic();
        match &o {
            Out::Odom(_, m) | Out::Estimate(_, m) => self.write(&topic, QosKind::State, m, log_ns),
            Out::Neighbors(_, m) => self.write(&topic, QosKind::State, m, log_ns),
            Out::Cmd(_, m) => self.write(&topic, QosKind::Default, m, log_ns),
            Out::Tf(m) => self.write(&topic, QosKind::Tf, m, log_ns),
            Out::Clock(m) => self.write(&topic, QosKind::Clock, m, log_ns),
            Out::Markers(m) => self.write(&topic, QosKind::Default, m, log_ns),
            Out::States(m) => self.write(&topic, QosKind::State, m, log_ns),
        }
    }
}

/// The Unix ns of the run's start in `record.mcap` (a message's log time minus its sample time;
/// 0 if the file has no truth message).
fn log_anchor(buf: &[u8]) -> anyhow::Result<u64> {
    for m in mcap::MessageStream::new(buf)? {
        let m = m?;
        if m.channel.topic == swarm_runtime::ipc::services::TRUTH_SERVICE {
            let t = schema::decode_truth(&m.data).ok_or_else(|| anyhow!("an undecodable truth message"))?;
            return Ok(m.log_time.saturating_sub(t.header.sample_time_ns));
        }
    }
    Ok(0)
}

/// Writes the rosbag2 directory `out_dir` (which must not exist yet, as for `ros2 bag record`)
/// from `run_dir/record.mcap`, the state topics at `rate_hz`.
pub fn export(run_dir: &Path, out_dir: &Path, rate_hz: f64) -> anyhow::Result<Exported> {
    let path = run_dir.join(swarm_record::RECORD_FILE);
    if !path.is_file() {
        bail!(
            "{} has no recording ({}): record the run (swarm run records by default)",
            run_dir.display(),
            path.display()
        );
    }
    if out_dir.exists() {
        bail!("{} exists already: give a new directory for the bag (rosbag2 writes one per bag)", out_dir.display());
    }
    let rec = Recording::read(&path, |_, _| {})?;
    let sc = match &rec.scenario_toml {
        Some(t) => Scenario::from_toml_str(t, &path.display().to_string())?,
        None => Scenario::load(&run_dir.join("scenario.toml").display().to_string())?,
    };
    let prep = sc.prepare()?;
    let rates = Rates::new(rate_hz, prep.scenario.timing.dt_ns()).map_err(|e| anyhow!(e))?;
    let anchor = log_anchor(&swarm_record::read_file(&path)?)?;
    let n = rec.robots();
    let mut mapper = Mapper::new(rates, n, &prep.tube, prep.scenario.controller.r_s);

    let name = out_dir.file_name().and_then(|s| s.to_str()).unwrap_or("bag").to_string();
    std::fs::create_dir_all(out_dir).with_context(|| format!("cannot create {}", out_dir.display()))?;
    let file_name = format!("{name}_0.mcap");
    let file = out_dir.join(&file_name);
    let f = File::create(&file).with_context(|| format!("cannot create {}", file.display()))?;
    let w = mcap::WriteOptions::new()
        .profile("ros2")
        .library(format!("swarm {}", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(f))?;
    let mut bag = Bag { w, schemas: BTreeMap::new(), chans: BTreeMap::new(), first: None, last: 0 };

    // every sample in time order: per sample time the truth, then each robot's odometry,
    // neighbours and command (as the live bridge takes them)
    let mut events: Vec<(u64, u8, usize, usize)> = Vec::new();
    for (k, t) in rec.truth.iter().enumerate() {
        events.push((t.header.sample_time_ns, 0, 0, k));
    }
    for i in 0..n {
        for k in 0..rec.odometry.get(i).map_or(0, Vec::len) {
            events.push((rec.odometry[i][k].header.sample_time_ns, 1, i, k));
        }
        for k in 0..rec.neighbors.get(i).map_or(0, Vec::len) {
            events.push((rec.neighbors[i][k].header.sample_time_ns, 2, i, k));
        }
        for k in 0..rec.commands.get(i).map_or(0, Vec::len) {
            events.push((rec.commands[i][k].header.sample_time_ns, 3, i, k));
        }
    }
    events.sort_unstable();
    let mut outs = Vec::new();
    for (t, kind, i, k) in events {
        let mut push = |o: Out| outs.push(o);
        match kind {
            0 => {
                let s = &rec.truth[k];
                let mut truth = wire::Truth { header: s.header, count: s.robots.len() as u32, ..Default::default() };
                truth.robots[..s.robots.len()].copy_from_slice(&s.robots);
                mapper.truth(&truth, &mut push);
            }
            1 => mapper.odometry(i, &rec.odometry[i][k], &mut push),
            2 => mapper.neighbors(i, &rec.neighbors[i][k], &mut push),
            _ => mapper.command(i, &rec.commands[i][k], &mut push),
        }
        for o in outs.drain(..) {
            bag.out(o, anchor + t)?;
        }
    }
    let mut w = bag.w;
    w.finish()?;
    drop(w);
    let (first, last) = (bag.first.unwrap_or(anchor), bag.last);
    let total: u64 = bag.chans.values().map(|c| c.count).sum();
    write_metadata(out_dir, &file_name, &bag.chans, first, last.saturating_sub(first), total)?;
    Ok(Exported { file, topics: bag.chans.iter().map(|(t, c)| (t.clone(), c.count)).collect() })
}

fn write_metadata(
    dir: &Path,
    file: &str,
    chans: &BTreeMap<String, Chan>,
    start: u64,
    duration: u64,
    total: u64,
) -> anyhow::Result<()> {
    let mut y = String::from("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n");
    y += &format!("  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n");
    y += &format!("  message_count: {total}\n  topics_with_message_count:\n");
    for (topic, c) in chans {
        y += &format!(
            "    - topic_metadata:\n        name: {topic}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles:\n{}        type_description_hash: \"\"\n      message_count: {}\n",
            c.ty,
            qos_yaml(c.kind, "          "),
            c.count
        );
    }
    y += "  compression_format: \"\"\n  compression_mode: \"\"\n";
    y += &format!("  relative_file_paths:\n    - {file}\n  files:\n    - path: {file}\n");
    y += &format!("      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {duration}\n      message_count: {total}\n");
    y += "  custom_data: ~\n  ros_distro: jazzy\n";
    let p = dir.join("metadata.yaml");
    std::fs::write(&p, y).with_context(|| format!("cannot write {}", p.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg;

    #[test]
    fn a_bag_message_is_the_cdr_header_then_the_cdr() {
        let b = cdr(&msg::Clock { clock: msg::Time { sec: 2, nanosec: 5 } }).unwrap();
        assert_eq!(b, [0, 1, 0, 0, 2, 0, 0, 0, 5, 0, 0, 0]);
    }

    #[test]
    fn qos_yaml_names_the_profile() {
        let y = qos_yaml(QosKind::Tf, "  ");
        assert!(y.starts_with("  - history: keep_last\n    depth: 100\n    reliability: reliable\n"), "{y}");
        assert!(y.contains("    deadline:\n      sec: 9223372036\n      nsec: 854775807\n"), "{y}");
    }
}
