//! Injected link faults on what a bridge sends (the `[link]` table): delay, jitter, loss and a
//! bandwidth limit, per direction (each bridge applies its table to the services it exports)
//! and optionally only to some services; seeded, so a run is repeatable.
//!
//! ```toml
//! [link]
//! seed = 7
//! delay_s = 0.005      # added one-way delay
//! jitter_s = 0.002     # uniform in ±jitter around the delay (order is kept)
//! loss = 0.05          # probability that a sample is lost
//! bandwidth_bps = 2e6  # serialisation time bytes·8/bandwidth, one sample after another
//! services = ["command:0-4"]  # default: every exported service
//! ```
//!
//! A lost sample loses its data; its wake-up still goes (as an empty message) so a lockstep
//! receiver is never left waiting for a tick — the receiver then acts on its newest valid
//! input, as its stream guards do for a silent stream.

use std::collections::VecDeque;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use crate::keys::{parse_services, Service};
use crate::BridgeError;

/// The `[link]` table.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinkTable {
    /// Seed of the loss and jitter draws.
    #[serde(default)]
    pub seed: u64,
    /// Added one-way delay, s.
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
    /// Services the table applies to (empty: all exported ones).
    #[serde(default)]
    pub services: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LinkFile {
    link: LinkTable,
}

impl LinkTable {
    /// Reads the `[link]` table of a TOML file.
    pub fn load(path: &Path) -> Result<Self, BridgeError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| BridgeError::Invalid(format!("cannot read the link table {}: {e}", path.display())))?;
        let f: LinkFile =
            toml::from_str(&text).map_err(|e| BridgeError::Invalid(format!("link table {}: {e}", path.display())))?;
        f.link.validate()?;
        Ok(f.link)
    }

    /// Refuses negative or non-finite times, a loss outside [0, 1], bad services.
    pub fn validate(&self) -> Result<(), BridgeError> {
        let bad = |k: &str, v: f64, want: &str| Err(BridgeError::Invalid(format!("[link] {k} = {v}: must be {want}")));
        for (k, v) in [("delay_s", self.delay_s), ("jitter_s", self.jitter_s), ("bandwidth_bps", self.bandwidth_bps)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, v, "a finite number ≥ 0");
            }
        }
        if !(self.loss.is_finite() && (0.0..=1.0).contains(&self.loss)) {
            return bad("loss", self.loss, "a probability in [0, 1]");
        }
        parse_services(&self.services, usize::MAX)?;
        Ok(())
    }

    /// No fault at all.
    pub fn is_clean(&self) -> bool {
        self.delay_s == 0.0 && self.jitter_s == 0.0 && self.loss == 0.0 && self.bandwidth_bps == 0.0
    }

    /// Does the table apply to `s`?
    pub fn applies_to(&self, s: Service) -> bool {
        self.services.is_empty() || parse_services(&self.services, usize::MAX).is_ok_and(|v| v.contains(&s))
    }
}

/// One message waiting on the link.
#[derive(Debug)]
pub(crate) struct Pending {
    pub due_ns: u64,
    pub port: usize,
    pub bytes: Vec<u8>,
    pub notify: bool,
}

/// The link of one bridge's sending side: a FIFO of messages with their due times.
pub(crate) struct LinkQueue {
    table: LinkTable,
    applies: Vec<bool>,
    rng: ChaCha8Rng,
    queue: VecDeque<Pending>,
    last_due_ns: u64,
    busy_until_ns: u64,
    pub lost: u64,
}

impl LinkQueue {
    pub fn new(table: &LinkTable, services: &[Service]) -> Self {
        LinkQueue {
            table: table.clone(),
            applies: services.iter().map(|&s| !table.is_clean() && table.applies_to(s)).collect(),
            rng: ChaCha8Rng::seed_from_u64(table.seed),
            queue: VecDeque::new(),
            last_due_ns: 0,
            busy_until_ns: 0,
            lost: 0,
        }
    }

    /// Puts a message on the link at `now_ns` (lost, delayed, rate-limited as the table says).
    pub fn push(&mut self, now_ns: u64, port: usize, mut bytes: Vec<u8>, notify: bool) {
        let mut due = now_ns;
        if self.applies[port] {
            let t = &self.table;
            if t.loss > 0.0 && !bytes.is_empty() && self.rng.random::<f64>() < t.loss {
                self.lost += 1;
                bytes.clear();
                if !notify {
                    return;
                }
            }
            let jitter = if t.jitter_s > 0.0 { self.rng.random_range(-t.jitter_s..=t.jitter_s) } else { 0.0 };
            due += ((t.delay_s + jitter).max(0.0) * 1e9) as u64;
            if t.bandwidth_bps > 0.0 {
                let tx = (bytes.len() as f64 * 8.0 / t.bandwidth_bps * 1e9) as u64;
                self.busy_until_ns = self.busy_until_ns.max(now_ns) + tx;
                due = due.max(self.busy_until_ns);
            }
            due = due.max(self.last_due_ns);
            self.last_due_ns = due;
        }
        self.queue.push_back(Pending { due_ns: due, port, bytes, notify });
    }

    /// When the next message is due.
    pub fn next_due(&self) -> Option<u64> {
        self.queue.front().map(|p| p.due_ns)
    }

    /// The messages due at `now_ns`, in order.
    pub fn take_due(&mut self, now_ns: u64) -> impl Iterator<Item = Pending> + '_ {
        std::iter::from_fn(move || {
            if self.queue.front().is_some_and(|p| p.due_ns <= now_ns) {
                self.queue.pop_front()
            } else {
                None
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::ipc::RobotTopic;

    #[test]
    fn bad_tables_are_refused_by_key() {
        for (t, key) in [
            (LinkTable { loss: 1.5, ..Default::default() }, "loss"),
            (LinkTable { delay_s: -1.0, ..Default::default() }, "delay_s"),
            (LinkTable { jitter_s: f64::NAN, ..Default::default() }, "jitter_s"),
        ] {
            assert!(t.validate().unwrap_err().to_string().contains(key));
        }
        let t: LinkFile = toml::from_str("[link]\nloss = 0.1\nseed = 3\nservices = [\"command:0-1\"]").unwrap();
        assert!(t.link.applies_to(Service::Robot(RobotTopic::Command, 1)));
        assert!(!t.link.applies_to(Service::Robot(RobotTopic::Command, 2)));
        assert!(toml::from_str::<LinkFile>("[link]\nlos = 0.1").is_err());
    }

    #[test]
    fn loss_is_seeded_and_keeps_wakeups_and_delay_keeps_order() {
        let s = [Service::Robot(RobotTopic::Command, 0)];
        let t = LinkTable { seed: 1, loss: 0.5, delay_s: 0.01, jitter_s: 0.005, ..Default::default() };
        let run = || {
            let mut q = LinkQueue::new(&t, &s);
            for k in 0..200 {
                q.push(k * 1000, 0, vec![1; 8], true);
            }
            let out: Vec<Pending> = q.take_due(u64::MAX).collect();
            (q.lost, out)
        };
        let (lost, out) = run();
        assert_eq!(lost, run().0, "seeded");
        assert!((60..140).contains(&lost), "{lost}");
        assert_eq!(out.len(), 200, "every wake-up goes");
        assert!(out.windows(2).all(|w| w[0].due_ns <= w[1].due_ns));
        assert!(out.iter().all(|p| p.due_ns >= 5_000_000));
    }
}
