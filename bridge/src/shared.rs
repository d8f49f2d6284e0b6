//! What a bridge's threads and Zenoh callbacks share: the stop flag, the live services its
//! hello lists, the counters of its report and the clock offset of its hops. Below
//! [`crate::bridge`] and [`crate::forward`], which both use it.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::Mutex;

use swarm_runtime::ipc;
use swarm_runtime::report::latency::Histogram;

/// State the threads and callbacks share.
pub(crate) struct Shared {
    /// This bridge's run has started (it announced or heard the start): its hello says so.
    pub started: AtomicBool,
    pub stop: AtomicBool,
    /// Exported services with a local publisher now (what the hello says).
    pub live: Mutex<Vec<String>>,
    /// Per exported service: (lost, delivered) samples of the link.
    pub link: Mutex<Vec<(u64, u64)>>,
    /// Per exported service: (samples and wake-ups alone, Zenoh messages) sent.
    pub out: Mutex<Vec<(u64, u64)>>,
    /// Per imported service: samples published locally.
    pub inn: Mutex<Vec<u64>>,
    /// One-way hop of imported samples (sender's forward → local publish), converted with the
    /// clock offset.
    pub hop: Mutex<Histogram>,
    /// Peer − local clock offset, ns.
    pub offset_ns: AtomicI64,
    /// What was dropped, per key, per reason (`bridge.json` `dropped`).
    pub dropped: Mutex<Dropped>,
}

/// Per key expression, per reason: messages dropped.
pub type Dropped = BTreeMap<String, BTreeMap<String, u64>>;

impl Shared {
    /// Counters for `n.0` exported and `n.1` imported services.
    pub(crate) fn new(n: (usize, usize)) -> Self {
        Shared {
            stop: AtomicBool::new(false),
            started: AtomicBool::new(false),
            live: Mutex::new(Vec::new()),
            link: Mutex::new(vec![(0, 0); n.0]),
            out: Mutex::new(vec![(0, 0); n.0]),
            inn: Mutex::new(vec![0; n.1]),
            hop: Mutex::new(Histogram::new()),
            offset_ns: AtomicI64::new(0),
            dropped: Mutex::new(BTreeMap::new()),
        }
    }

    /// One message on `key` dropped for `why` (counted; the first drop on a key is printed).
    pub(crate) fn drop_msg(&self, key: &str, why: &str) {
        let mut d = self.dropped.lock().expect("counters");
        let first = !d.contains_key(key);
        *d.entry(key.to_string()).or_default().entry(why.to_string()).or_default() += 1;
        drop(d);
        if first {
            eprintln!(
                "swarm bridge: dropped a message on {key} ({why}); further drops on this key are only counted (bridge.json `dropped`)"
            );
        }
    }

    pub(crate) fn set_link_counts(&self, counts: &[(u64, u64)]) {
        let mut c = self.link.lock().expect("counters");
        if c[..] != counts[..] {
            c.copy_from_slice(counts);
        }
    }

    /// One message of `samples` samples (0: a wake-up alone) sent on exported service `port`.
    pub(crate) fn count_out(&self, port: usize, samples: usize) {
        let c = &mut self.out.lock().expect("counters")[port];
        c.0 += samples.max(1) as u64;
        c.1 += 1;
    }

    /// `samples` samples of one message published on imported service `port`: each one's hop.
    pub(crate) fn count_in(&self, port: usize, samples: usize, sent_ns: u64) {
        if samples > 0 {
            self.inn.lock().expect("counters")[port] += samples as u64;
            let sent_local = sent_ns as i128 - self.offset_ns.load(Ordering::Relaxed) as i128;
            let hop = (ipc::monotonic_ns() as i128 - sent_local).max(0) as u64;
            let mut h = self.hop.lock().expect("hop");
            for _ in 0..samples {
                h.record_ns(hop);
            }
        }
    }
}
