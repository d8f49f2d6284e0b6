//! One bridge: a Zenoh session and an iceoryx2 domain, the hello queryable, the peer check at
//! connect, the two forwarding threads, the continuous clock estimate and the run's start and
//! stop messages.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use swarm_runtime::ipc;
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::latency::{Histogram, HostClock};
use zenoh::Wait;

use crate::config::BridgeConfig;
use crate::forward::{in_loop, out_loop, parse_attachment, Inbound};
use crate::hello::{contract_hash, query_peers, Answer, Clocks, Hello, HELLO_EVERY, PEER_LOST};
use crate::keys::{hello_key, hello_selector, run_key, Service};
use crate::ports::local_publishers;
use crate::BridgeError;

/// State the threads and callbacks share.
pub(crate) struct Shared {
    pub stop: AtomicBool,
    /// Exported services with a local publisher now (what the hello says).
    pub live: Mutex<Vec<String>>,
    /// Per exported service: (lost, delivered) samples of the link.
    link: Mutex<Vec<(u64, u64)>>,
    /// Per exported service: (samples and wake-ups alone, Zenoh messages) sent.
    out: Mutex<Vec<(u64, u64)>>,
    /// Per imported service: samples published locally.
    inn: Mutex<Vec<u64>>,
    /// One-way hop of imported samples (sender's forward → local publish), converted with the
    /// clock offset.
    hop: Mutex<Histogram>,
    /// Peer − local clock offset, ns.
    offset_ns: AtomicI64,
}

impl Shared {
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

/// A run's start or stop, as one bridge tells the others on `swarm/<domain>/@run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RunEvent {
    /// The run starts at `t0_ns` (the sender's CLOCK_MONOTONIC; converted to the local clock by
    /// [`Bridge::tick`] when it hands it on).
    Start { t0_ns: u64, from: String },
    /// The run is over.
    Stop { from: String },
}

/// What a bridge did, for `bridge.json` and its last line.
#[derive(Debug, Clone, Serialize)]
pub struct BridgeReport {
    pub zid: String,
    pub contract: String,
    /// Per exported service: samples and wake-ups alone sent.
    pub sent: Vec<(String, u64)>,
    /// Per exported service: Zenoh messages sent (each 1..n samples, or a wake-up alone).
    pub messages: Vec<(String, u64)>,
    /// Per imported service: samples published locally.
    pub received: Vec<(String, u64)>,
    /// Samples the link table lost, all services.
    pub lost: u64,
    /// Per exported service the link table applies to: samples lost and delivered.
    pub link: Vec<crate::link::LinkCount>,
    /// One-way hop of the imported samples: p50, p99, max (µs) and count.
    pub hop_us: [f64; 3],
    pub hop_count: u64,
    /// Clock estimate of each peer.
    pub clocks: Clocks,
}

/// A running bridge.
pub struct Bridge {
    cfg: BridgeConfig,
    session: zenoh::Session,
    zid: String,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<Result<(), BridgeError>>>,
    import_tx: mpsc::Sender<Inbound>,
    import_rx: Option<mpsc::Receiver<Inbound>>,
    run_rx: mpsc::Receiver<RunEvent>,
    _hello: zenoh::query::Queryable<()>,
    _run_sub: zenoh::pubsub::Subscriber<()>,
    subs: Vec<zenoh::pubsub::Subscriber<()>>,
    clocks: Clocks,
    /// Per peer: the robots whose commands it has exported to us (stamped by its clock).
    peer_robots: BTreeMap<String, BTreeSet<usize>>,
    live_sent: BTreeSet<usize>,
    last_answer: Option<Instant>,
    next_hello: Instant,
}

impl Bridge {
    /// Checks the configuration and that no local process owns an imported service, opens the
    /// Zenoh session and answers hellos.
    pub fn open(cfg: BridgeConfig) -> Result<Self, BridgeError> {
        cfg.validate()?;
        check_local_owners(&cfg)?;
        let zcfg = cfg.zenoh.to_config()?;
        let session = zenoh::open(zcfg)
            .wait()
            .map_err(|e| BridgeError::Open { endpoints: cfg.zenoh.describe(), why: e.to_string() })?;
        let zid = session.zid().to_string();
        let n = (cfg.export.len(), cfg.import.len());
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            live: Mutex::new(Vec::new()),
            link: Mutex::new(vec![(0, 0); n.0]),
            out: Mutex::new(vec![(0, 0); n.0]),
            inn: Mutex::new(vec![0; n.1]),
            hop: Mutex::new(Histogram::new()),
            offset_ns: AtomicI64::new(0),
        });
        let hello = declare_hello(&session, &cfg.key_domain, &zid, cfg.run.clone(), &shared)?;
        let (run_tx, run_rx) = mpsc::channel();
        let run_sub = session
            .declare_subscriber(run_key(&cfg.key_domain))
            .callback(move |s| {
                if let Ok(ev) = serde_json::from_slice::<RunEvent>(&s.payload().to_bytes()) {
                    let _ = run_tx.send(ev);
                }
            })
            .wait()
            .map_err(|e| BridgeError::zenoh("subscribing to the run's start and stop", e))?;
        let (import_tx, import_rx) = mpsc::channel();
        Ok(Bridge {
            cfg,
            session,
            zid,
            shared,
            threads: Vec::new(),
            import_tx,
            import_rx: Some(import_rx),
            run_rx,
            _hello: hello,
            _run_sub: run_sub,
            subs: Vec::new(),
            clocks: Clocks::new(),
            peer_robots: BTreeMap::new(),
            live_sent: BTreeSet::new(),
            last_answer: None,
            next_hello: Instant::now(),
        })
    }

    /// This bridge's Zenoh id.
    pub fn zid(&self) -> &str {
        &self.zid
    }

    /// The configuration.
    pub fn config(&self) -> &BridgeConfig {
        &self.cfg
    }

    /// Waits until a peer bridge of the domain answers (`stop` ends the wait), refusing one of
    /// another contract. Returns its hello.
    pub fn wait_peer(&mut self, stop: &AtomicBool) -> Result<Hello, BridgeError> {
        let deadline = Instant::now() + self.cfg.peer_timeout;
        let selector = hello_selector(&self.cfg.key_domain);
        loop {
            let answers = query_peers(&self.session, &selector, &self.zid, Duration::from_millis(300))?;
            if let Some(first) = answers.first() {
                let hello = first.hello.clone();
                if let Err(e) = self.take(&answers) {
                    if matches!(e, BridgeError::RunMismatch { .. }) {
                        // still answer the peer's next queries (every ~0.4 s while it waits),
                        // so that its host is told why too, not only that we went silent
                        std::thread::sleep(REFUSAL_LINGER);
                    }
                    return Err(e);
                }
                return Ok(hello);
            }
            if stop.load(Ordering::SeqCst) || Instant::now() >= deadline {
                return Err(BridgeError::NoPeer {
                    domain: self.cfg.domain.clone(),
                    key: selector,
                    timeout: self.cfg.peer_timeout,
                    endpoints: self.cfg.zenoh.describe(),
                });
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Starts forwarding: the out and in threads and one Zenoh subscriber per imported service.
    pub fn start(&mut self) -> Result<(), BridgeError> {
        let d = self.cfg.domain.clone();
        if !self.cfg.export.is_empty() {
            let (s, svc, sh) = (self.session.clone(), self.cfg.export.clone(), self.shared.clone());
            let link = (self.cfg.link.clone(), self.cfg.modelled_loss);
            let doms = (d.clone(), self.cfg.key_domain.clone());
            self.threads.push(spawn("bridge-out", move || out_loop(doms, svc, s, link, sh)));
        }
        if let Some(rx) = self.import_rx.take() {
            let (svc, sh) = (self.cfg.import.clone(), self.shared.clone());
            let d2 = d.clone();
            self.threads.push(spawn("bridge-in", move || in_loop(d2, svc, rx, sh)));
        }
        for (port, s) in self.cfg.import.iter().enumerate() {
            let tx = self.import_tx.clone();
            let sub = self
                .session
                .declare_subscriber(s.key(&self.cfg.key_domain))
                .callback(move |sample| {
                    let Some((notify, sent_ns)) = sample.attachment().and_then(|a| parse_attachment(&a.to_bytes()))
                    else {
                        return;
                    };
                    let bytes = sample.payload().to_bytes().into_owned();
                    let _ = tx.send(Inbound::Data { port, bytes, notify, sent_ns });
                })
                .wait()
                .map_err(|e| BridgeError::zenoh(&format!("subscribing to {}", s.key(&self.cfg.key_domain)), e))?;
            self.subs.push(sub);
        }
        Ok(())
    }

    /// Waits up to `wait` for the run's start or stop; every [`HELLO_EVERY`] also queries the
    /// peers (clock, contract, live services) and checks the threads. Returns the run events
    /// that arrived, start times converted to the local clock.
    pub fn tick(&mut self, wait: Duration) -> Result<Vec<RunEvent>, BridgeError> {
        if Instant::now() >= self.next_hello {
            let selector = hello_selector(&self.cfg.key_domain);
            let answers = query_peers(&self.session, &selector, &self.zid, Duration::from_millis(300))?;
            self.take(&answers)?;
            self.next_hello = Instant::now() + HELLO_EVERY;
        }
        self.check_threads()?;
        let wait = wait.min(self.next_hello.saturating_duration_since(Instant::now()));
        let mut events: Vec<RunEvent> = self.run_rx.recv_timeout(wait).into_iter().collect();
        events.extend(self.run_rx.try_iter());
        Ok(events
            .into_iter()
            .map(|ev| match ev {
                RunEvent::Start { t0_ns, from } => {
                    let t0 = self.clocks.get(&from).map_or(t0_ns, |c| c.to_local(t0_ns));
                    RunEvent::Start { t0_ns: t0, from }
                }
                e => e,
            })
            .collect())
    }

    /// Seconds since a peer last answered (`None` before the first answer).
    pub fn peer_silent_for(&self) -> Option<Duration> {
        self.last_answer.map(|t| t.elapsed())
    }

    /// Refuses to go on once the peers have been silent for [`PEER_LOST`] (a split run whose
    /// other host is gone). Nothing before the first answer.
    pub fn check_peer(&self) -> Result<(), BridgeError> {
        match (self.last_answer, self.clocks.keys().last()) {
            (Some(t), Some(peer)) if t.elapsed() > PEER_LOST => Err(BridgeError::PeerLost {
                peer: peer.clone(),
                domain: self.cfg.key_domain.clone(),
                silent: t.elapsed(),
            }),
            _ => Ok(()),
        }
    }

    /// How many peer bridges answer now (within `timeout`).
    pub fn peers_now(&self, timeout: Duration) -> Result<usize, BridgeError> {
        let selector = hello_selector(&self.cfg.key_domain);
        Ok(query_peers(&self.session, &selector, &self.zid, timeout)?.len())
    }

    /// Tells the other bridges of the domain.
    pub fn announce(&self, ev: &RunEvent) -> Result<(), BridgeError> {
        let payload = serde_json::to_vec(ev).expect("event serialises");
        self.session
            .put(run_key(&self.cfg.key_domain), payload)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| BridgeError::zenoh("announcing the run", e))
    }

    /// The clock estimates so far.
    pub fn clocks(&self) -> &Clocks {
        &self.clocks
    }

    /// The peers' clocks as the latency report takes them (`clocks.json`): each peer that
    /// exports robots' commands to this bridge, with those robots.
    pub fn host_clocks(&self) -> Vec<HostClock> {
        self.peer_robots
            .iter()
            .filter_map(|(zid, robots)| {
                let c = self.clocks.get(zid)?;
                Some(HostClock {
                    host: zid.clone(),
                    robots: robots.iter().copied().collect(),
                    offset_ns: c.offset_ns,
                    uncertainty_ns: c.uncertainty_ns,
                    samples: c.samples,
                })
            })
            .collect()
    }

    /// Stops the threads, closes the session; what the bridge did.
    pub fn close(mut self) -> Result<BridgeReport, BridgeError> {
        self.shared.stop.store(true, Ordering::SeqCst);
        let mut result = Ok(());
        for t in self.threads.drain(..) {
            let r = t.join().unwrap_or_else(|_| Err(BridgeError::Zenoh("a forwarding thread panicked".into())));
            if result.is_ok() {
                result = r;
            }
        }
        let report = self.report();
        self.subs.clear();
        let _ = self.session.close().wait();
        result.map(|()| report)
    }

    fn report(&self) -> BridgeReport {
        let d = &self.cfg.key_domain;
        let out = self.shared.out.lock().expect("counters").clone();
        let inn = self.shared.inn.lock().expect("counters").clone();
        let link = self.shared.link.lock().expect("counters").clone();
        let hop = self.shared.hop.lock().expect("hop");
        let us = |q: f64| hop.quantile_ns(q) as f64 * 1e-3;
        BridgeReport {
            zid: self.zid.clone(),
            contract: contract_hash(),
            sent: self.cfg.export.iter().map(|s| s.key(d)).zip(out.iter().map(|c| c.0)).collect(),
            messages: self.cfg.export.iter().map(|s| s.key(d)).zip(out.iter().map(|c| c.1)).collect(),
            received: self.cfg.import.iter().map(|s| s.key(d)).zip(inn).collect(),
            lost: link.iter().map(|c| c.0).sum(),
            link: self
                .cfg
                .export
                .iter()
                .zip(link.iter())
                .filter(|(s, _)| match **s {
                    Service::Robot(t, i) => self.cfg.link.entry_for(t, i).is_some(),
                    Service::Truth => false,
                })
                .map(|(s, c)| crate::link::LinkCount { service: s.key(d), lost: c.0, delivered: c.1 })
                .collect(),
            hop_us: [us(0.5), us(0.99), us(1.0)],
            hop_count: hop.count(),
            clocks: self.clocks.clone(),
        }
    }

    /// Answers into clock estimates (refusing another contract) and live services into the in
    /// loop.
    fn take(&mut self, answers: &[Answer]) -> Result<(), BridgeError> {
        for a in answers {
            a.hello.check(self.cfg.run.as_deref())?;
            self.last_answer = Some(Instant::now());
            let c = self.clocks.entry(a.hello.zid.clone()).or_default();
            c.add(a);
            self.shared.offset_ns.store(c.offset_ns, Ordering::Relaxed);
            for (port, s) in self.cfg.import.iter().enumerate() {
                if !a.hello.live.contains(&s.name()) {
                    continue;
                }
                if self.live_sent.insert(port) {
                    let _ = self.import_tx.send(Inbound::Live(port));
                }
                if let Service::Robot(RobotTopic::Command, i) = *s {
                    self.peer_robots.entry(a.hello.zid.clone()).or_default().insert(i);
                }
            }
        }
        Ok(())
    }

    /// A forwarding thread that ended (with an error, or one that should not end) stops the
    /// bridge with its error.
    fn check_threads(&mut self) -> Result<(), BridgeError> {
        if let Some(k) = self.threads.iter().position(|t| t.is_finished()) {
            let t = self.threads.remove(k);
            t.join().unwrap_or_else(|_| Err(BridgeError::Zenoh("a forwarding thread panicked".into())))?;
            return Err(BridgeError::Zenoh("a forwarding thread ended".into()));
        }
        Ok(())
    }
}

fn spawn(
    name: &str,
    f: impl FnOnce() -> Result<(), BridgeError> + Send + 'static,
) -> JoinHandle<Result<(), BridgeError>> {
    std::thread::Builder::new().name(name.into()).spawn(f).expect("spawning a bridge thread")
}

/// The exclusive-publisher rule at the bridge's door: no imported service may have a local
/// publisher.
/// How long a bridge that refused its peer's run keeps answering before it exits.
const REFUSAL_LINGER: Duration = Duration::from_millis(1500);

fn check_local_owners(cfg: &BridgeConfig) -> Result<(), BridgeError> {
    if cfg.import.is_empty() {
        return Ok(());
    }
    let node = ipc::create_node(&ipc::domain_config(&cfg.domain)?, "swarm-bridge-check")?;
    for &s in &cfg.import {
        if local_publishers(&node, s)? > 0 {
            return Err(BridgeError::LocalOwner { service: s.name(), domain: cfg.domain.clone() });
        }
    }
    Ok(())
}

fn declare_hello(
    session: &zenoh::Session,
    domain: &str,
    zid: &str,
    run: Option<String>,
    shared: &Arc<Shared>,
) -> Result<zenoh::query::Queryable<()>, BridgeError> {
    let key = hello_key(domain, zid);
    let (zid, shared, reply_key) = (zid.to_string(), shared.clone(), key.clone());
    session
        .declare_queryable(key.clone())
        .callback(move |q| {
            let hello = Hello {
                contract: contract_hash(),
                version: env!("CARGO_PKG_VERSION").to_string(),
                zid: zid.clone(),
                live: shared.live.lock().map(|l| l.clone()).unwrap_or_default(),
                now_ns: ipc::monotonic_ns(),
                run: run.clone(),
            };
            let _ = q.reply(reply_key.clone(), serde_json::to_vec(&hello).expect("hello serialises")).wait();
        })
        .wait()
        .map_err(|e| BridgeError::zenoh(&format!("declaring the hello queryable {key}"), e))
}
