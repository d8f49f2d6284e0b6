//! Injected link faults on what a bridge sends: the scenario's `[link]` table
//! ([`swarm_runtime::link`]; `--link FILE` takes the same table from a file), applied by each
//! bridge to the services it exports — the stream fixes the direction. Seeded, so a run is
//! repeatable.
//!
//! * **Loss** is the runtime's pure function of (seed, stream, robot, sample time). Realtime: a
//!   lost sample loses its data; its wake-up still goes (as an empty message). Lock-step
//!   (`modelled`): the sample is forwarded and counted as lost — the receiving task decides the
//!   very same loss and takes it as "nothing for this tick", exactly as `swarm sim` does, so a
//!   lock-step receiver is never left waiting and the run equals the simulation.
//! * **Delay, jitter, bandwidth** hold each message back (order is kept); in lock-step they
//!   cost wall time only.

use std::collections::VecDeque;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
pub use swarm_runtime::link::{LinkEntry, LinkSpec};
use swarm_runtime::msg::MAX_ROBOTS;

use crate::keys::Service;
use crate::BridgeError;

#[derive(Deserialize)]
struct LinkFile {
    link: LinkSpec,
}

/// Reads the `[link]` table of a TOML file (a scenario file works too: its other keys are not
/// read) and validates it.
pub fn load(path: &Path) -> Result<LinkSpec, BridgeError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| BridgeError::Invalid(format!("cannot read the link table {}: {e}", path.display())))?;
    let f: LinkFile =
        toml::from_str(&text).map_err(|e| BridgeError::Invalid(format!("link table {}: {e}", path.display())))?;
    validate(&f.link).map_err(|e| BridgeError::Invalid(format!("link table {}: {e}", path.display())))?;
    Ok(f.link)
}

/// Validates a table for any run (robots below [`MAX_ROBOTS`]).
pub fn validate(spec: &LinkSpec) -> Result<(), BridgeError> {
    spec.validate(MAX_ROBOTS).map_err(|e| BridgeError::Invalid(e.to_string()))
}

/// What the link did to one exported service (`bridge.json` `link`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LinkCount {
    /// The Zenoh key expression.
    pub service: String,
    /// Samples the link lost (realtime: not delivered; lock-step: forwarded, the receiver takes
    /// them as lost).
    pub lost: u64,
    /// Samples it delivered.
    pub delivered: u64,
}

/// One message waiting on the link.
#[derive(Debug)]
pub(crate) struct Pending {
    pub due_ns: u64,
    pub port: usize,
    pub bytes: Vec<u8>,
    pub notify: bool,
}

/// One exported service's link: its entry and the stream whose loss it decides.
#[derive(Debug, Clone)]
struct PortLink {
    entry: usize,
    e: LinkEntry,
    service: Service,
}

/// The link of one bridge's sending side: a FIFO of messages with their due times.
pub(crate) struct LinkQueue {
    seed: u64,
    /// Lock-step: the receiver models the loss; a lost sample is forwarded (and counted).
    modelled: bool,
    ports: Vec<Option<PortLink>>,
    rng: ChaCha8Rng,
    queue: VecDeque<Pending>,
    last_due_ns: u64,
    /// Per entry: the link is busy sending until then (bandwidth).
    busy_until_ns: Vec<u64>,
    /// Per port: samples lost, samples delivered.
    pub counts: Vec<(u64, u64)>,
}

impl LinkQueue {
    pub fn new(spec: &LinkSpec, services: &[Service], modelled: bool) -> Self {
        let port = |s: &Service| match *s {
            Service::Robot(t, i) => spec.entry_for(t, i).filter(|(_, e)| !e.is_clean()).map(|(entry, e)| PortLink {
                entry,
                e: e.clone(),
                service: *s,
            }),
            Service::Truth => None,
        };
        LinkQueue {
            seed: spec.seed,
            modelled,
            ports: services.iter().map(port).collect(),
            rng: ChaCha8Rng::seed_from_u64(spec.seed),
            queue: VecDeque::new(),
            last_due_ns: 0,
            busy_until_ns: vec![0; spec.entries.len()],
            counts: vec![(0, 0); services.len()],
        }
    }

    /// Does the table apply to port `port`?
    pub fn applies(&self, port: usize) -> bool {
        self.ports[port].is_some()
    }

    /// Puts a message on the link at `now_ns` (lost, delayed, rate-limited as the table says).
    /// `link_time`: the sample time its loss is decided by (`None`: nothing to lose, e.g. a
    /// wake-up alone or a lock-step placeholder).
    pub fn push(&mut self, now_ns: u64, port: usize, mut bytes: Vec<u8>, notify: bool, link_time: Option<u64>) {
        let Some(pl) = &self.ports[port] else {
            self.queue.push_back(Pending { due_ns: now_ns, port, bytes, notify });
            return;
        };
        let e = &pl.e;
        if let (Some(t), Service::Robot(topic, robot)) = (link_time, pl.service) {
            if swarm_runtime::link::is_lost(self.seed, topic, robot, t, e.loss) {
                self.counts[port].0 += 1;
                if !self.modelled {
                    bytes.clear();
                    if !notify {
                        return;
                    }
                }
            } else {
                self.counts[port].1 += 1;
            }
        }
        let jitter = if e.jitter_s > 0.0 { self.rng.random_range(-e.jitter_s..=e.jitter_s) } else { 0.0 };
        let mut due = now_ns + ((e.delay_s + jitter).max(0.0) * 1e9) as u64;
        if e.bandwidth_bps > 0.0 {
            let tx = (bytes.len() as f64 * 8.0 / e.bandwidth_bps * 1e9) as u64;
            let busy = &mut self.busy_until_ns[pl.entry];
            *busy = (*busy).max(now_ns) + tx;
            due = due.max(*busy);
        }
        due = due.max(self.last_due_ns);
        self.last_due_ns = due;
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

    fn spec(services: &[&str], e: LinkEntry) -> LinkSpec {
        LinkSpec {
            seed: 1,
            entries: vec![LinkEntry { services: services.iter().map(|s| s.to_string()).collect(), ..e }],
        }
    }

    #[test]
    fn bad_tables_are_refused_by_field() {
        let dir = std::env::temp_dir().join(format!("swarm-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("l.toml");
        std::fs::write(&f, "[link]\nseed = 3\n[[link.entry]]\nservices = [\"command:0-1\"]\nloss = 1.5\n").unwrap();
        let e = load(&f).unwrap_err().to_string();
        assert!(e.contains("link.entry[0].loss"), "{e}");
        std::fs::write(&f, "[link]\n[[link.entry]]\nservices = [\"command:0\"]\nlos = 0.1\n").unwrap();
        assert!(load(&f).unwrap_err().to_string().contains("los"));
        std::fs::write(
            &f,
            "name = \"x\"\n[link]\nseed = 3\n[[link.entry]]\nservices = [\"command:0-1\"]\nloss = 0.1\n",
        )
        .unwrap();
        let t = load(&f).unwrap();
        assert_eq!(t.entry_for(RobotTopic::Command, 1).map(|e| e.0), Some(0));
        assert!(t.entry_for(RobotTopic::Command, 2).is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn realtime_loss_drops_the_data_and_keeps_wakeups_and_delay_keeps_order() {
        let s = [Service::Robot(RobotTopic::Command, 0)];
        let t = spec(&["command:0"], LinkEntry { loss: 0.5, delay_s: 0.01, jitter_s: 0.005, ..Default::default() });
        let run = || {
            let mut q = LinkQueue::new(&t, &s, false);
            for k in 0..200 {
                q.push(k * 1000, 0, vec![1; 8], true, Some(k * 20_000_000));
            }
            let out: Vec<Pending> = q.take_due(u64::MAX).collect();
            (q.counts[0], out)
        };
        let ((lost, delivered), out) = run();
        assert_eq!(lost, run().0 .0, "seeded");
        assert!((60..140).contains(&lost), "{lost}");
        assert_eq!(lost + delivered, 200);
        assert_eq!(out.len(), 200, "every wake-up goes");
        assert_eq!(out.iter().filter(|p| p.bytes.is_empty()).count() as u64, lost);
        assert!(out.windows(2).all(|w| w[0].due_ns <= w[1].due_ns));
        assert!(out.iter().all(|p| p.due_ns >= 5_000_000));
        // the same samples as the runtime's loss function says
        let lost_k: Vec<u64> = (0..200)
            .filter(|&k| swarm_runtime::link::is_lost(1, RobotTopic::Command, 0, k * 20_000_000, 0.5))
            .collect();
        assert_eq!(lost_k.len() as u64, lost);
    }

    #[test]
    fn lockstep_forwards_lost_samples_and_counts_them() {
        let s = [Service::Robot(RobotTopic::Neighbors, 2), Service::Truth];
        let t = spec(&["neighbors:2"], LinkEntry { loss: 0.3, ..Default::default() });
        let mut q = LinkQueue::new(&t, &s, true);
        assert!(q.applies(0) && !q.applies(1));
        for k in 0..100 {
            q.push(0, 0, vec![1; 8], false, Some(k * 20_000_000));
            q.push(0, 1, vec![2; 8], false, None);
        }
        q.push(0, 0, vec![1; 8], false, None); // a placeholder: nothing to lose
        let out: Vec<Pending> = q.take_due(0).collect();
        assert_eq!(out.len(), 201);
        assert!(out.iter().all(|p| !p.bytes.is_empty()), "the receiver decides");
        let (lost, delivered) = q.counts[0];
        assert!(lost > 10 && lost + delivered == 100, "{lost} {delivered}");
        assert_eq!(q.counts[1], (0, 0));
    }
}
