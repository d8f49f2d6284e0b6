//! Injected link faults on what a bridge sends: the scenario's `[link]` table
//! ([`swarm_runtime::model::link`]; `--link FILE` takes the same table from a file), applied by each
//! bridge to the services it exports — the stream fixes the direction. Seeded, so a run is
//! repeatable.
//!
//! A message is what one wake-up of the out loop drained from one service: 1..n whole samples,
//! oldest first (or none: a wake-up alone).
//!
//! * **Loss** is the runtime's pure function of (seed, stream, robot, sample time), decided per
//!   sample. Realtime: a lost sample's bytes are cut out of its message; a message left with no
//!   sample still goes if it carries the wake-up (as an empty message). Lock-step (`modelled`):
//!   the sample is forwarded and counted as lost — the receiving task decides the very same loss
//!   and takes it as "nothing for this tick", exactly as `swarm sim` does, so a lock-step
//!   receiver is never left waiting and the run equals the simulation.
//! * **Delay and jitter** hold each message back (one draw per message: its samples travel
//!   together, as one radio frame would); **bandwidth** costs each message the time of its bytes
//!   (so per byte, as if the samples went one by one). Order is kept; in lock-step they cost wall
//!   time only.

use std::collections::VecDeque;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
pub use swarm_runtime::model::link::{LinkEntry, LinkSpec};
use swarm_runtime::wire::msg::MAX_ROBOTS;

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

/// One message waiting on the link: whole samples of one service, oldest first.
#[derive(Debug)]
pub(crate) struct Pending {
    pub due_ns: u64,
    pub port: usize,
    pub bytes: Vec<u8>,
    /// How many samples `bytes` holds.
    pub samples: usize,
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
    #[cfg(test)]
    pub fn applies(&self, port: usize) -> bool {
        self.ports[port].is_some()
    }

    /// Puts a message on the link at `now_ns` (lost, delayed, rate-limited as the table says):
    /// `bytes` holds whole samples of `sample_len` bytes each, oldest first (empty: a wake-up
    /// alone), the listeners to be woken after the last if `notify`. `link_time`: the sample time
    /// a sample's loss is decided by (`None`: nothing to lose, e.g. a lock-step placeholder).
    pub fn push(
        &mut self,
        now_ns: u64,
        port: usize,
        mut bytes: Vec<u8>,
        sample_len: usize,
        notify: bool,
        link_time: &dyn Fn(&[u8]) -> Option<u64>,
    ) {
        let samples = bytes.len().checked_div(sample_len).unwrap_or(0);
        let Some(pl) = &self.ports[port] else {
            self.queue.push_back(Pending { due_ns: now_ns, port, bytes, samples, notify });
            return;
        };
        let e = &pl.e;
        let mut kept = samples;
        if let Service::Robot(topic, robot) = pl.service {
            // per sample: None (nothing to lose), Some(lost)
            let fate: Vec<Option<bool>> = bytes
                .chunks_exact(sample_len.max(1))
                .map(|b| link_time(b).map(|t| swarm_runtime::model::link::is_lost(self.seed, topic, robot, t, e.loss)))
                .collect();
            let n_lost = fate.iter().filter(|f| **f == Some(true)).count();
            self.counts[port].0 += n_lost as u64;
            self.counts[port].1 += fate.iter().filter(|f| **f == Some(false)).count() as u64;
            if n_lost > 0 && !self.modelled {
                bytes = bytes
                    .chunks_exact(sample_len)
                    .zip(&fate)
                    .filter(|(_, f)| **f != Some(true))
                    .flat_map(|(b, _)| b.iter().copied())
                    .collect();
                kept = samples - n_lost;
                if kept == 0 && !notify {
                    return;
                }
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
        self.queue.push_back(Pending { due_ns: due, port, bytes, samples: kept, notify });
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
                q.push(k * 1000, 0, vec![1; 8], 8, true, &|_| Some(k * 20_000_000));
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
            .filter(|&k| swarm_runtime::model::link::is_lost(1, RobotTopic::Command, 0, k * 20_000_000, 0.5))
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
            q.push(0, 0, vec![1; 8], 8, false, &|_| Some(k * 20_000_000));
            q.push(0, 1, vec![2; 8], 8, false, &|_| None);
        }
        q.push(0, 0, vec![1; 8], 8, false, &|_| None); // a placeholder: nothing to lose
        let out: Vec<Pending> = q.take_due(0).collect();
        assert_eq!(out.len(), 201);
        assert!(out.iter().all(|p| !p.bytes.is_empty()), "the receiver decides");
        let (lost, delivered) = q.counts[0];
        assert!(lost > 10 && lost + delivered == 100, "{lost} {delivered}");
        assert_eq!(q.counts[1], (0, 0));
    }

    /// Samples whose 8 bytes are their sample time, `ks` in ms.
    fn samples(ks: impl Iterator<Item = u64>) -> Vec<u8> {
        ks.flat_map(|k| (k * 1_000_000).to_le_bytes()).collect()
    }

    fn time_of(b: &[u8]) -> Option<u64> {
        Some(u64::from_le_bytes(b.try_into().unwrap()))
    }

    #[test]
    fn a_message_of_many_samples_loses_them_one_by_one() {
        let s = [Service::Robot(RobotTopic::Odometry, 1)];
        let t = spec(&["odometry:1"], LinkEntry { loss: 0.3, delay_s: 0.001, ..Default::default() });
        let is_lost = |k: u64| swarm_runtime::model::link::is_lost(1, RobotTopic::Odometry, 1, k * 1_000_000, 0.3);
        // realtime: the lost samples are cut out of their message, the rest keep their order
        let mut q = LinkQueue::new(&t, &s, false);
        q.push(0, 0, samples(0..40), 8, false, &time_of);
        let out: Vec<Pending> = q.take_due(u64::MAX).collect();
        let kept: Vec<u64> = (0..40).filter(|&k| !is_lost(k)).collect();
        assert!(kept.len() < 40 && !kept.is_empty());
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].bytes, samples(kept.iter().copied()));
        assert_eq!(out[0].samples, kept.len());
        assert_eq!(q.counts[0], (40 - kept.len() as u64, kept.len() as u64));
        // a message whose every sample is lost goes only for its wake-up
        let lost: Vec<u64> = (0..200).filter(|&k| is_lost(k)).take(3).collect();
        q.push(0, 0, samples(lost.iter().copied()), 8, false, &time_of);
        assert_eq!(q.take_due(u64::MAX).count(), 0);
        q.push(0, 0, samples(lost.iter().copied()), 8, true, &time_of);
        let out: Vec<Pending> = q.take_due(u64::MAX).collect();
        assert_eq!((out.len(), out[0].bytes.len(), out[0].samples, out[0].notify), (1, 0, 0, true));
        // lock-step: all forwarded as they came, counted alike
        let mut q = LinkQueue::new(&t, &s, true);
        q.push(0, 0, samples(0..40), 8, true, &time_of);
        let out: Vec<Pending> = q.take_due(u64::MAX).collect();
        assert_eq!((out[0].bytes.clone(), out[0].samples), (samples(0..40), 40));
        assert_eq!(q.counts[0], (40 - kept.len() as u64, kept.len() as u64));
    }

    #[test]
    fn bandwidth_costs_a_message_the_time_of_its_bytes() {
        let s = [Service::Robot(RobotTopic::Command, 0)];
        // 8000 bit/s: one 8-byte sample takes 8 ms
        let t = spec(&["command:0"], LinkEntry { bandwidth_bps: 8000.0, ..Default::default() });
        let mut q = LinkQueue::new(&t, &s, true);
        q.push(0, 0, samples(0..5), 8, true, &time_of);
        q.push(0, 0, samples(5..6), 8, true, &time_of);
        let due: Vec<u64> = q.take_due(u64::MAX).map(|p| p.due_ns).collect();
        assert_eq!(due, vec![40_000_000, 48_000_000]);
    }
}
