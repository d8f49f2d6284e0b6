//! `swarm play BAG_DIR`: a rosbag2 directory (`metadata.yaml` and its MCAP files, as `swarm
//! export --rosbag2` and `ros2 bag record -s mcap` write them) of the swarm's ROS 2 topics read
//! into a [`Recording`], so that it plays like a run directory.
//!
//! The topics and their mapping are docs/ROS2.md's, decoded by the bridge's own inverse mapping
//! ([`swarm_ros2::substitute`]: the functions that turn a ROS 2 node's messages into contract
//! samples): `/swarm/robot_<i>/odom_estimate` → robot i's odometry (p̂, v̂),
//! `/swarm/robot_<i>/neighbors` → its neighbour sets, `/swarm/robot_<i>/cmd` → its commands
//! (a_c), `/swarm/robot_<i>/odom` of every robot at one stamp → one truth sample (p, v). Other
//! topics (`/tf`, `/clock`, markers, anything else) are skipped.
//!
//! What ROS 2 messages do not carry is made as the contract makes it: `seq` numbers each
//! topic's messages from 0 in bag order (one publisher per stream), `publish_time_ns` is the
//! bag's log time, odometry `source` is the robot and its `flags` active; truth has no `a` or
//! `drift` (0) and every robot active. The scenario is not in a bag: the caller gives it.
//!
//! Refused, with the reason: no `metadata.yaml`, a storage other than MCAP, a file it names that
//! is missing, cut (no summary section) or damaged, a swarm topic with another schema or
//! encoding, a message that does not decode, a robot index the scenario does not have, and a
//! bag with none of the topics an agent needs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use swarm_record::{Recording, TruthSample};
use swarm_ros2::msg::{self as ros, RosMessage};
use swarm_ros2::substitute::{command_in, neighbors_in, odometry_in};
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::wire::msg::{Header, RobotTruth, FLAG_ACTIVE, MAX_ROBOTS};

use crate::ReplayError;

/// Largest `metadata.yaml` read.
const MAX_METADATA: u64 = 1 << 20;
/// Largest bag file read (it is read whole).
const MAX_FILE: u64 = 8 << 30;
/// Largest message decoded (a full neighbour table is under 2 KiB).
const MAX_MESSAGE: usize = 64 << 10;
/// The CDR encapsulation header of a little-endian plain CDR payload.
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// Whether `path` is a rosbag2 directory (it has a `metadata.yaml`).
pub fn is_bag(path: &Path) -> bool {
    path.is_dir() && path.join("metadata.yaml").is_file()
}

fn bad(dir: &Path, why: impl Into<String>) -> ReplayError {
    ReplayError::Bag { dir: dir.to_path_buf(), why: why.into() }
}

/// The bag's files, from `metadata.yaml` (`storage_identifier: mcap`, `relative_file_paths`).
fn files(dir: &Path) -> Result<Vec<PathBuf>, ReplayError> {
    let meta = dir.join("metadata.yaml");
    let len = std::fs::metadata(&meta).map_err(|e| bad(dir, format!("cannot read metadata.yaml: {e}")))?.len();
    if len > MAX_METADATA {
        return Err(bad(dir, format!("metadata.yaml is {len} bytes, more than a bag's (at most {MAX_METADATA})")));
    }
    let text = std::fs::read_to_string(&meta).map_err(|e| bad(dir, format!("cannot read metadata.yaml: {e}")))?;
    let value = |key: &str| text.lines().find_map(|l| l.trim().strip_prefix(key).map(str::trim));
    match value("storage_identifier:") {
        Some("mcap") => {}
        Some(other) => {
            return Err(bad(dir, format!("its storage is `{other}`: only MCAP bags play (ros2 bag record -s mcap)")))
        }
        None => return Err(bad(dir, "metadata.yaml has no storage_identifier: not a rosbag2 bag")),
    }
    let mut out = Vec::new();
    let mut lines = text.lines().skip_while(|l| l.trim() != "relative_file_paths:").skip(1);
    while let Some(name) = lines.next().and_then(|l| l.trim().strip_prefix("- ")) {
        let name = name.trim().trim_matches('"');
        if name.is_empty() || name.contains('/') || name == ".." {
            return Err(bad(dir, format!("metadata.yaml names the file {name:?}: a bag's files lie beside it")));
        }
        out.push(dir.join(name));
    }
    if out.is_empty() {
        return Err(bad(dir, "metadata.yaml lists no relative_file_paths"));
    }
    Ok(out)
}

/// `/swarm/robot_<i>/<leaf>` → (i, leaf).
fn robot_topic(topic: &str) -> Option<(usize, &str)> {
    let rest = topic.strip_prefix("/swarm/robot_")?;
    let (i, leaf) = rest.split_once('/')?;
    if i.is_empty() || i.len() > 4 || !i.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((i.parse().ok()?, leaf))
}

/// A message's bag bytes (encapsulation header, then CDR) decoded as `M`.
fn decode<M: RosMessage>(data: &[u8]) -> Result<M, String> {
    if data.len() > MAX_MESSAGE {
        return Err(format!("a message of {} bytes (at most {MAX_MESSAGE})", data.len()));
    }
    match data.get(..4) {
        Some(h) if h == CDR_LE => {}
        Some(h) => return Err(format!("encapsulation {h:?}: only little-endian plain CDR (0 1 0 0)")),
        None => return Err("a message shorter than its CDR header".into()),
    }
    swarm_ros2::rosbag2::from_cdr_body::<M>(&data[4..])
}

/// The streams being read.
#[derive(Default)]
struct Streams {
    odometry: Vec<Vec<swarm_runtime::wire::msg::Odometry>>,
    neighbors: Vec<Vec<swarm_runtime::wire::msg::Neighbors>>,
    commands: Vec<Vec<swarm_runtime::wire::msg::Command>>,
    /// Truth per stamp: (newest log time, per robot (p, v)).
    truth: BTreeMap<u64, (u64, Vec<Option<([f64; 2], [f64; 2])>>)>,
}

/// The contract's header of the `seq`-th message of a stream, logged at `log_ns`.
fn stamped(h: Header, seq: usize, log_ns: u64, source: Option<u32>) -> Header {
    Header { seq: seq as u64, publish_time_ns: log_ns, source: source.unwrap_or(h.source), ..h }
}

/// Reads the rosbag2 directory `dir` of a run of scenario `sc` (see the module documentation).
pub fn read(dir: &Path, sc: &Scenario) -> Result<Recording, ReplayError> {
    let n = sc.robots.min(MAX_ROBOTS);
    let mut s = Streams {
        odometry: vec![Vec::new(); n],
        neighbors: vec![Vec::new(); n],
        commands: vec![Vec::new(); n],
        ..Default::default()
    };
    for file in files(dir)? {
        read_file(dir, &file, n, &mut s)?;
    }
    let mut rec = Recording::default();
    for (k, (t, (log, robots))) in s.truth.into_iter().enumerate() {
        // an instant at which every robot's true state is in the bag
        let Some(all): Option<Vec<_>> = robots.into_iter().collect() else { continue };
        let robots = all.into_iter().map(|(p, v)| RobotTruth { p, v, active: FLAG_ACTIVE, ..Default::default() });
        let header = Header { seq: k as u64, sample_time_ns: t, publish_time_ns: log, ..Default::default() };
        rec.truth.push(TruthSample { header, robots: robots.collect() });
    }
    if s.odometry.iter().all(Vec::is_empty) && s.neighbors.iter().all(Vec::is_empty) {
        return Err(bad(
            dir,
            "it holds none of the swarm's input topics (/swarm/robot_<i>/odom_estimate, /swarm/robot_<i>/neighbors; docs/ROS2.md)",
        ));
    }
    (rec.odometry, rec.neighbors, rec.commands) = (s.odometry, s.neighbors, s.commands);
    let meta = [
        ("scenario", sc.name.clone()),
        ("robots", n.to_string()),
        ("mode", "lockstep".to_string()),
        ("source", format!("rosbag2 {}", dir.display())),
    ];
    rec.metadata.insert("swarm".into(), meta.into_iter().map(|(k, v)| (k.to_string(), v)).collect());
    rec.scenario_toml = Some(sc.to_toml());
    Ok(rec)
}

fn read_file(dir: &Path, file: &Path, n: usize, s: &mut Streams) -> Result<(), ReplayError> {
    let name = file.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
    let len = std::fs::metadata(file).map_err(|e| bad(dir, format!("{name}: {e}")))?.len();
    if len > MAX_FILE {
        return Err(bad(dir, format!("{name} is {len} bytes, more than this reader takes ({MAX_FILE})")));
    }
    let buf = std::fs::read(file).map_err(|e| bad(dir, format!("{name}: {e}")))?;
    let unusable = |e: mcap::McapError| bad(dir, format!("{name} is unusable: {e}"));
    if mcap::Summary::read(&buf).map_err(unusable)?.is_none() {
        return Err(bad(dir, format!("{name} is cut: it has no summary section (the recorder did not finish it)")));
    }
    for m in mcap::MessageStream::new(&buf).map_err(unusable)? {
        let m = m.map_err(unusable)?;
        let Some((i, leaf)) = robot_topic(&m.channel.topic) else { continue };
        let expect = match leaf {
            "odom" | "odom_estimate" => ros::Odometry::type_name(),
            "neighbors" => ros::Neighbors::type_name(),
            "cmd" => ros::AccelStamped::type_name(),
            _ => continue,
        };
        let topic = &m.channel.topic;
        let schema = m.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("none");
        if schema != expect || m.channel.message_encoding != "cdr" {
            return Err(bad(
                dir,
                format!(
                    "{topic} is `{schema}` in `{}`: the swarm's topic is `{expect}` in cdr (docs/ROS2.md)",
                    m.channel.message_encoding
                ),
            ));
        }
        if i >= n {
            return Err(bad(dir, format!("{topic}: robot {i}, but the scenario has {n} robots (give its --scenario)")));
        }
        let undecodable = |e: String| bad(dir, format!("{topic}: a message that does not decode as {expect}: {e}"));
        let dead = |e: &str| bad(dir, format!("{topic}: {e}"));
        let log = m.log_time;
        match leaf {
            "odom" => {
                let o: ros::Odometry = decode(&m.data).map_err(undecodable)?;
                let t = o.header.stamp.to_ns().ok_or_else(|| dead("a negative or malformed stamp"))?;
                let (p, v) = (o.pose.pose.position, o.twist.twist.linear);
                let e = s.truth.entry(t).or_insert_with(|| (log, vec![None; n]));
                e.0 = e.0.max(log);
                e.1[i] = Some(([p.x, p.y], [v.x, v.y]));
            }
            "odom_estimate" => {
                let mut w = odometry_in(&decode(&m.data).map_err(undecodable)?).map_err(dead)?;
                w.header = stamped(w.header, s.odometry[i].len(), log, Some(i as u32));
                s.odometry[i].push(w);
            }
            "neighbors" => {
                let mut w = neighbors_in(&decode(&m.data).map_err(undecodable)?).map_err(dead)?;
                w.header = stamped(w.header, s.neighbors[i].len(), log, None);
                s.neighbors[i].push(w);
            }
            _ => {
                let mut w = command_in(&decode(&m.data).map_err(undecodable)?).map_err(dead)?;
                w.header = stamped(w.header, s.commands[i].len(), log, Some(i as u32));
                s.commands[i].push(w);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_topics_parse_and_strangers_do_not() {
        assert_eq!(robot_topic("/swarm/robot_3/odom_estimate"), Some((3, "odom_estimate")));
        assert_eq!(robot_topic("/swarm/robot_12/cmd"), Some((12, "cmd")));
        for t in ["/tf", "/swarm/robot_/odom", "/swarm/robot_x/odom", "/swarm/robot_99999/odom", "/swarm/robot_1"] {
            assert_eq!(robot_topic(t), None, "{t}");
        }
    }

    #[test]
    fn a_message_needs_little_endian_cdr_and_a_bounded_size() {
        let clock = swarm_ros2::rosbag2::cdr(&ros::Header::default()).unwrap();
        assert!(decode::<ros::Header>(&clock).is_ok());
        assert!(decode::<ros::Header>(&[0, 0, 0, 0, 1]).unwrap_err().contains("little-endian"));
        assert!(decode::<ros::Header>(&[0, 1]).unwrap_err().contains("shorter"));
        assert!(decode::<ros::Header>(&vec![0; MAX_MESSAGE + 1]).unwrap_err().contains("at most"));
        // a length prefix far beyond the bytes given does not allocate for it
        let mut huge = CDR_LE.to_vec();
        huge.extend([0u8; 8]); // stamp
        huge.extend(u32::MAX.to_le_bytes());
        assert!(decode::<ros::Neighbors>(&huge).is_err());
    }
}
