//! The order a recording is played in: every selected message of the recording as one
//! [`Event`], at the instant of the run it was published at, in the order the run's publishers
//! published it.
//!
//! A truth or odometry sample is published at its own sample time (the world publishes state k
//! at k·dt). A neighbour set or a command can be published later than the state it describes
//! (a sensor delay, an agent's compute): its instant is the sample time of the newest truth
//! sample published before it (by the recorded publish stamps, one host's CLOCK_MONOTONIC),
//! never earlier than its own sample time. Within one instant the world's order holds:
//! odometry, truth, neighbours, commands.

use std::collections::BTreeSet;

use swarm_record::Recording;
use swarm_runtime::wire::msg::Header;

/// The payloads of a recording, as `--topics` names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    Odometry,
    Truth,
    Neighbors,
    Command,
}

impl Kind {
    /// Every kind, in the order they are published within one instant.
    pub const ALL: [Kind; 4] = [Kind::Odometry, Kind::Truth, Kind::Neighbors, Kind::Command];

    /// Its `--topics` name.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Odometry => "odometry",
            Kind::Truth => "truth",
            Kind::Neighbors => "neighbors",
            Kind::Command => "command",
        }
    }
}

impl std::str::FromStr for Kind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Kind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("--topics: unknown topic {s:?}; the topics are truth, odometry, neighbors, command"))
    }
}

/// One message to publish: its kind, robot (`None`: truth), index in its recorded stream, and
/// the instant of the run (ns of simulated time) it goes out at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Event {
    pub at_ns: u64,
    pub kind: Kind,
    pub robot: usize,
    pub index: usize,
}

/// What of a recording is played.
#[derive(Debug, Clone)]
pub struct Selection {
    pub kinds: BTreeSet<Kind>,
    /// Robots whose streams are played (`None`: every robot).
    pub robots: Option<BTreeSet<usize>>,
    /// Simulated time span (ns), both ends included.
    pub start_ns: u64,
    pub end_ns: u64,
}

impl Selection {
    fn robot(&self, i: usize) -> bool {
        self.robots.as_ref().is_none_or(|r| r.contains(&i))
    }
}

/// The instant a sample published at `publish_ns` goes out at: the sample time of the newest
/// truth sample published before it (`truth`: publish and sample stamps in file order), not
/// before its own time.
fn instant(truth: &[(u64, u64)], h: &Header) -> u64 {
    let k = truth.partition_point(|(p, _)| *p <= h.publish_time_ns);
    let newest = if k == 0 { 0 } else { truth[k - 1].1 };
    newest.max(h.sample_time_ns)
}

/// The events of `sel` in the order they are published.
pub fn events(rec: &Recording, sel: &Selection) -> Vec<Event> {
    let truth: Vec<(u64, u64)> =
        rec.truth.iter().map(|t| (t.header.publish_time_ns, t.header.sample_time_ns)).collect();
    let mut out = Vec::new();
    let mut push = |at_ns: u64, kind: Kind, robot: usize, index: usize| {
        if sel.kinds.contains(&kind) && (sel.start_ns..=sel.end_ns).contains(&at_ns) {
            out.push(Event { at_ns, kind, robot, index });
        }
    };
    for (k, t) in rec.truth.iter().enumerate() {
        push(t.header.sample_time_ns, Kind::Truth, 0, k);
    }
    for i in (0..rec.robots()).filter(|&i| sel.robot(i)) {
        for (k, o) in rec.odometry.get(i).into_iter().flatten().enumerate() {
            push(o.header.sample_time_ns, Kind::Odometry, i, k);
        }
        for (k, n) in rec.neighbors.get(i).into_iter().flatten().enumerate() {
            push(instant(&truth, &n.header), Kind::Neighbors, i, k);
        }
        for (k, c) in rec.commands.get(i).into_iter().flatten().enumerate() {
            push(instant(&truth, &c.header), Kind::Command, i, k);
        }
    }
    // stable: within one instant and kind, robots in order and each stream in file order
    out.sort_by_key(|e| (e.at_ns, e.kind, e.robot));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_record::TruthSample;
    use swarm_runtime::wire::msg::{Command, Neighbors, Odometry};

    fn h(sample: u64, publish: u64) -> Header {
        Header { sample_time_ns: sample, publish_time_ns: publish, ..Default::default() }
    }

    #[test]
    fn a_delayed_sample_goes_out_when_it_was_published_and_the_world_order_holds() {
        let ms = 1_000_000;
        let mut rec = Recording::default();
        rec.metadata.insert("swarm".into(), [("robots".to_string(), "1".to_string())].into());
        for k in 0..5 {
            rec.truth.push(TruthSample { header: h(k * ms, 100 + 10 * k), robots: vec![Default::default()] });
        }
        rec.odometry =
            vec![(0..5).map(|k| Odometry { header: h(k * ms, 100 + 10 * k), ..Default::default() }).collect()];
        // computed from the state at 1 ms, published after the truth of 3 ms
        rec.neighbors = vec![vec![Neighbors { header: h(ms, 135), ..Default::default() }]];
        rec.commands = vec![vec![Command { header: h(0, 101), ..Default::default() }]];
        let sel = Selection { kinds: Kind::ALL.into(), robots: None, start_ns: 0, end_ns: u64::MAX };
        let ev = events(&rec, &sel);
        let at = |kind| ev.iter().find(|e| e.kind == kind).unwrap().at_ns;
        assert_eq!((at(Kind::Neighbors), at(Kind::Command)), (3 * ms, 0));
        let order: Vec<Kind> = ev.iter().filter(|e| e.at_ns == 0).map(|e| e.kind).collect();
        assert_eq!(order, vec![Kind::Odometry, Kind::Truth, Kind::Command]);
        let sel = Selection { kinds: [Kind::Truth].into(), start_ns: ms, end_ns: 2 * ms, ..sel };
        assert_eq!(events(&rec, &sel).iter().map(|e| e.index).collect::<Vec<_>>(), vec![1, 2]);
    }
}
