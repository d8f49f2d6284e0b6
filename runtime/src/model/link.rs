//! Link faults of a scenario (`[link]`, docs/MODEL.md §8.8): per stream of each robot, injected
//! delay, jitter, loss and a bandwidth limit on the way from its publisher to its receiver, one
//! seed for the whole table.
//!
//! ```toml
//! [link]
//! seed = 7
//! [[link.entry]]
//! services = ["neighbors:0-4", "command:0-4"]   # STREAM:ROBOTS, as `--external` takes them
//! loss = 0.1           # probability that a sample is lost
//! delay_s = 0.005      # added one-way delay (a bridge in realtime)
//! jitter_s = 0.002     # uniform in ±jitter around the delay (order is kept)
//! bandwidth_bps = 2e6  # serialisation time bytes·8/bandwidth (0: unlimited)
//! ```
//!
//! **Loss is a pure function** ([`is_lost`]) of (seed, stream, robot, sample time): the same
//! samples are lost wherever it is evaluated — by a Zenoh bridge in realtime (the sample is not
//! delivered), and by the receiving task, which takes a lost sample as the contract's "nothing
//! for this tick" ([`LinkSample`]): a lost neighbour set as a sensor drop-out's placeholder, a
//! lost odometry sample as a stale one, a lost command as an agent's `FLAG_NO_COMMAND`. The
//! tasks run the same way in the processes and in `swarm sim`, so a lock-step run equals the
//! simulation with the same table. Delay, jitter and bandwidth are wall-clock effects of a
//! bridge; in lock-step (time is the world's) they change nothing.

use serde::{Deserialize, Serialize};

use crate::model::faults::{hash, uniform};
use crate::model::scenario::{ExternalOverride, RobotSet, RobotTopic, ScenarioError};
use crate::wire::msg::{Command, Neighbors, Odometry, Truth, FLAG_NO_COMMAND};

/// Most entries of a `[link]` table.
pub const MAX_LINK_ENTRIES: usize = 64;
/// Longest injected delay or jitter (s).
pub const MAX_LINK_DELAY_S: f64 = 10.0;
/// Slowest link rate (bit/s) other than 0 (unlimited).
pub const MIN_LINK_BANDWIDTH_BPS: f64 = 1e3;
/// Fastest link rate (bit/s).
pub const MAX_LINK_BANDWIDTH_BPS: f64 = 1e12;

/// Stream tag of the link's loss decisions (independent of the other faults' draws).
const STREAM_LINK_LOSS: u64 = 0x6c69_6e6b_6c6f_7373; // "linkloss"

/// The `[link]` table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    /// Seed of the loss decisions (and of a bridge's jitter draws).
    #[serde(default)]
    pub seed: u64,
    /// `[[link.entry]]`: the faults of some streams.
    #[serde(default, rename = "entry", skip_serializing_if = "Vec::is_empty")]
    pub entries: Vec<LinkEntry>,
}

/// One `[[link.entry]]`: the faults on the streams it names.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkEntry {
    /// Streams, `STREAM:ROBOTS` (`command:0-4`, `neighbors:2`, `odometry:0,3`, `command:all`).
    /// The stream fixes the direction: commands go agents → world, odometry and neighbours
    /// world → agents.
    pub services: Vec<String>,
    /// Added one-way delay, s (a bridge in realtime).
    #[serde(default)]
    pub delay_s: f64,
    /// Jitter, s: the delay is drawn uniformly in `delay_s ± jitter_s` (at least 0).
    #[serde(default)]
    pub jitter_s: f64,
    /// Probability that a sample is lost, in [0, 1].
    #[serde(default)]
    pub loss: f64,
    /// Link rate, bit/s (0: unlimited).
    #[serde(default)]
    pub bandwidth_bps: f64,
}

impl LinkEntry {
    /// No fault at all.
    pub fn is_clean(&self) -> bool {
        self.delay_s == 0.0 && self.jitter_s == 0.0 && self.loss == 0.0 && self.bandwidth_bps == 0.0
    }
}

fn err(field: String, message: String) -> ScenarioError {
    ScenarioError { field, message }
}

/// The (stream, robot) pairs of one `services` element; `robots`: the scenario's count.
fn parse_service(spec: &str, robots: usize) -> Result<Vec<(RobotTopic, usize)>, String> {
    if spec.trim() == "truth" {
        return Err(
            "`truth` has no receiving task that models a loss: the table takes odometry, neighbors and command streams"
                .into(),
        );
    }
    let o: ExternalOverride = spec.trim().parse().map_err(|e| format!("{e}"))?;
    let list: Vec<usize> = match o.robots {
        RobotSet::All => (0..robots).collect(),
        RobotSet::List(l) => l,
    };
    if let Some(r) = list.iter().find(|&&r| r >= robots) {
        return Err(format!("`{spec}`: robot {r} is out of range (the run has {robots} robots, 0..{robots})"));
    }
    Ok(list.into_iter().map(|r| (o.stream, r)).collect())
}

impl LinkSpec {
    /// No entry: no link faults.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Refuses bad numbers, bad or unknown streams, robots ≥ `robots` and a stream named by two
    /// entries; the error names the field (`link.entry[1].loss`).
    pub fn validate(&self, robots: usize) -> Result<(), ScenarioError> {
        if self.entries.len() > MAX_LINK_ENTRIES {
            return Err(err(
                "link.entry".into(),
                format!("at most {MAX_LINK_ENTRIES} entries, got {}", self.entries.len()),
            ));
        }
        let mut seen: Vec<(RobotTopic, usize, usize)> = Vec::new();
        for (k, e) in self.entries.iter().enumerate() {
            let field = |f: &str| format!("link.entry[{k}].{f}");
            for (f, v) in [("delay_s", e.delay_s), ("jitter_s", e.jitter_s)] {
                if !(v.is_finite() && (0.0..=MAX_LINK_DELAY_S).contains(&v)) {
                    return Err(err(
                        field(f),
                        format!("must be a number of seconds in [0, {MAX_LINK_DELAY_S}], got {v}"),
                    ));
                }
            }
            if !(e.loss.is_finite() && (0.0..=1.0).contains(&e.loss)) {
                return Err(err(field("loss"), format!("must be a probability in [0, 1], got {}", e.loss)));
            }
            let bw = e.bandwidth_bps;
            if !(bw == 0.0 || (bw.is_finite() && (MIN_LINK_BANDWIDTH_BPS..=MAX_LINK_BANDWIDTH_BPS).contains(&bw))) {
                return Err(err(
                    field("bandwidth_bps"),
                    format!("must be 0 (unlimited) or in [{MIN_LINK_BANDWIDTH_BPS}, {MAX_LINK_BANDWIDTH_BPS}] bit/s, got {bw}"),
                ));
            }
            if e.services.is_empty() {
                return Err(err(field("services"), "is empty: name the streams, e.g. [\"command:0-4\"]".into()));
            }
            for spec in &e.services {
                for (t, r) in parse_service(spec, robots).map_err(|m| err(field("services"), m))? {
                    if let Some((_, _, j)) = seen.iter().find(|s| (s.0, s.1) == (t, r)) {
                        let m = format!("{}:{r} is already in link.entry[{j}]: a stream has one entry", t.suffix());
                        return Err(err(field("services"), m));
                    }
                    seen.push((t, r, k));
                }
            }
        }
        Ok(())
    }

    /// The entry that names robot `robot`'s `topic` (of a validated table), with its index.
    pub fn entry_for(&self, topic: RobotTopic, robot: usize) -> Option<(usize, &LinkEntry)> {
        let names = |s: &String| {
            s.trim().parse::<ExternalOverride>().is_ok_and(|o| {
                o.stream == topic
                    && match o.robots {
                        RobotSet::All => true,
                        RobotSet::List(l) => l.contains(&robot),
                    }
            })
        };
        self.entries.iter().enumerate().find(|(_, e)| e.services.iter().any(names))
    }
}

/// Is sample (`topic`, `robot`, `sample_time_ns`) lost on a link of loss probability `loss`
/// seeded `seed`? splitmix64 of the tuple mapped to [0, 1), compared with `loss`: deterministic,
/// independent between samples, rate `loss`.
pub fn is_lost(seed: u64, topic: RobotTopic, robot: usize, sample_time_ns: u64, loss: f64) -> bool {
    let tag = match topic {
        RobotTopic::Odometry => 1,
        RobotTopic::Neighbors => 2,
        RobotTopic::Command => 3,
    };
    loss > 0.0 && uniform(hash(&[STREAM_LINK_LOSS, seed, tag, robot as u64, sample_time_ns])) < loss
}

/// A message the link can lose: the sample time its loss is decided by, or `None` if it carries
/// nothing a loss could take (a lock-step neighbours placeholder, a `FLAG_NO_COMMAND` answer,
/// truth).
pub trait LinkSample {
    fn link_time(&self) -> Option<u64>;
}

impl LinkSample for Odometry {
    fn link_time(&self) -> Option<u64> {
        Some(self.header.sample_time_ns)
    }
}

impl LinkSample for Neighbors {
    fn link_time(&self) -> Option<u64> {
        (!self.is_placeholder()).then_some(self.header.sample_time_ns)
    }
}

impl LinkSample for Command {
    fn link_time(&self) -> Option<u64> {
        (self.flags & FLAG_NO_COMMAND == 0).then_some(self.header.sample_time_ns)
    }
}

impl LinkSample for Truth {
    fn link_time(&self) -> Option<u64> {
        None
    }
}

/// A validated table resolved for a run of `robots` robots: the loss probability of each stream.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Link {
    seed: u64,
    /// Per stream (odometry, neighbours, command), per robot.
    loss: [Vec<f64>; 3],
}

fn idx(topic: RobotTopic) -> usize {
    match topic {
        RobotTopic::Odometry => 0,
        RobotTopic::Neighbors => 1,
        RobotTopic::Command => 2,
    }
}

impl Link {
    /// The loss of every stream of `spec` (validated) for `robots` robots.
    pub fn new(spec: &LinkSpec, robots: usize) -> Self {
        let per = |t: RobotTopic| (0..robots).map(|r| spec.entry_for(t, r).map_or(0.0, |(_, e)| e.loss)).collect();
        Self {
            seed: spec.seed,
            loss: [per(RobotTopic::Odometry), per(RobotTopic::Neighbors), per(RobotTopic::Command)],
        }
    }

    /// Loss probability of robot `robot`'s `topic` (0 without an entry).
    pub fn loss(&self, topic: RobotTopic, robot: usize) -> f64 {
        self.loss[idx(topic)].get(robot).copied().unwrap_or(0.0)
    }

    /// Does the link lose `sample` of robot `robot`'s `topic` ([`is_lost`])?
    pub fn loses<T: LinkSample>(&self, topic: RobotTopic, robot: usize, sample: &T) -> bool {
        let loss = self.loss(topic, robot);
        loss > 0.0 && sample.link_time().is_some_and(|t| is_lost(self.seed, topic, robot, t, loss))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 20_000_000;

    #[test]
    fn the_loss_rate_is_close_to_loss_and_decisions_are_deterministic() {
        for loss in [0.0, 0.05, 0.3, 1.0] {
            let n = 20_000u64;
            let lost = (0..n).filter(|&k| is_lost(7, RobotTopic::Command, 3, k * T, loss)).count() as f64;
            let rate = lost / n as f64;
            // 4.5 σ of a binomial: never fails by chance for a fixed seed, and catches a biased map
            let tol = 4.5 * (loss * (1.0 - loss) / n as f64).sqrt() + 1e-12;
            assert!((rate - loss).abs() <= tol, "loss {loss}: rate {rate}");
        }
        let pick =
            |seed, topic, robot| -> Vec<bool> { (0..500).map(|k| is_lost(seed, topic, robot, k * T, 0.2)).collect() };
        assert_eq!(pick(1, RobotTopic::Neighbors, 2), pick(1, RobotTopic::Neighbors, 2), "deterministic");
        assert_ne!(pick(1, RobotTopic::Neighbors, 2), pick(2, RobotTopic::Neighbors, 2), "seeded");
        assert_ne!(pick(1, RobotTopic::Neighbors, 2), pick(1, RobotTopic::Command, 2), "per stream");
        assert_ne!(pick(1, RobotTopic::Neighbors, 2), pick(1, RobotTopic::Neighbors, 3), "per robot");
    }

    #[test]
    fn placeholders_and_no_command_answers_are_never_lost() {
        let link = Link::new(
            &LinkSpec {
                seed: 1,
                entries: vec![LinkEntry {
                    services: vec!["neighbors:0".into(), "command:0".into()],
                    loss: 1.0,
                    ..Default::default()
                }],
            },
            2,
        );
        assert!(link.loses(RobotTopic::Neighbors, 0, &Neighbors::default()));
        assert!(!link.loses(RobotTopic::Neighbors, 0, &Neighbors::placeholder(T)));
        assert!(!link.loses(RobotTopic::Neighbors, 1, &Neighbors::default()), "robot 1 has no entry");
        assert!(link.loses(RobotTopic::Command, 0, &Command::default()));
        assert!(!link.loses(RobotTopic::Command, 0, &Command { flags: FLAG_NO_COMMAND, ..Default::default() }));
        assert!(!link.loses(RobotTopic::Odometry, 0, &Odometry::default()));
    }

    #[test]
    fn bad_tables_name_the_field() {
        let entry = |services: &[&str]| LinkEntry {
            services: services.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        };
        let cases: Vec<(LinkEntry, &str, &str)> = vec![
            (LinkEntry { loss: 1.5, ..entry(&["command:0"]) }, "link.entry[0].loss", "probability"),
            (LinkEntry { loss: f64::NAN, ..entry(&["command:0"]) }, "link.entry[0].loss", "probability"),
            (LinkEntry { delay_s: -1.0, ..entry(&["command:0"]) }, "link.entry[0].delay_s", "seconds"),
            (LinkEntry { jitter_s: 11.0, ..entry(&["command:0"]) }, "link.entry[0].jitter_s", "seconds"),
            (LinkEntry { bandwidth_bps: 5.0, ..entry(&["command:0"]) }, "link.entry[0].bandwidth_bps", "unlimited"),
            (entry(&[]), "link.entry[0].services", "empty"),
            (entry(&["truth"]), "link.entry[0].services", "truth"),
            (entry(&["lidar:0"]), "link.entry[0].services", "unknown stream"),
            (entry(&["command:9"]), "link.entry[0].services", "out of range"),
        ];
        for (e, field, says) in cases {
            let r = LinkSpec { seed: 0, entries: vec![e] }.validate(6).unwrap_err();
            assert_eq!(r.field, field, "{r}");
            assert!(r.message.contains(says), "{r}");
        }
        let twice = LinkSpec { seed: 0, entries: vec![entry(&["command:0-2"]), entry(&["neighbors:1", "command:2"])] };
        let r = twice.validate(6).unwrap_err();
        assert_eq!(r.field, "link.entry[1].services", "{r}");
        assert!(r.message.contains("link.entry[0]"), "{r}");
        let ok = LinkSpec { seed: 0, entries: vec![entry(&["command:all"]), entry(&["neighbors:1,3"])] };
        ok.validate(6).unwrap();
        assert_eq!(ok.entry_for(RobotTopic::Neighbors, 3).map(|e| e.0), Some(1));
        assert!(ok.entry_for(RobotTopic::Odometry, 3).is_none());
    }
}
