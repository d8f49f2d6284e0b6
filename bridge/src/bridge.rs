//! One bridge: a Zenoh session and an iceoryx2 domain, the hello queryable, the peer check at
//! connect, the two forwarding threads, the continuous clock estimate and the run's start and
//! stop messages.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use swarm_runtime::ipc;
use swarm_runtime::ipc::RobotTopic;
use swarm_runtime::report::latency::HostClock;
use zenoh::Wait;

use crate::config::BridgeConfig;
use crate::config::{RunRole, ZenohMode};
use crate::forward::{in_loop, out_loop, parse_attachment, Inbound};
use crate::hello::{contract_hash, query_peers, Answer, Clocks, Hello, HELLO_EVERY, MAX_HELLO_BYTES, PEER_LOST};
use crate::keys::{hello_key, hello_selector, run_key, Service};
use crate::ports::{local_publishers, sample_len};
use crate::shared::Shared;
use crate::BridgeError;

/// A run's news, as one bridge tells the others on `swarm/<domain>/@run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RunEvent {
    /// The run starts at `t0_ns` (the sender's CLOCK_MONOTONIC; converted to the local clock by
    /// [`Bridge::tick`] when it hands it on).
    Start { t0_ns: u64, from: String },
    /// The run is over.
    Stop { from: String },
    /// Robot `robot`'s agent on the sender's host ended (`how`): the world host applies its
    /// fallback at once (a lock-step world stops waiting for it).
    AgentDied { robot: usize, how: String, from: String },
    /// The sender's launcher stopped its agents, or is gone, before the run's end (`how`).
    Left { how: String, from: String },
}

/// The longest [`Bridge::close`] waits for the Zenoh session to close (well within the
/// launcher's stop grace of 1 s, after the run's stop has lingered).
const CLOSE_WAIT: Duration = Duration::from_millis(300);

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
    /// The peer pinned at the first hello (a bridge of a split run).
    pub peer: Option<String>,
    /// Messages dropped, per key expression, per reason (malformed, replayed, flood, from a
    /// stranger, a second start, …).
    pub dropped: crate::shared::Dropped,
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
    /// Per peer of the run: when it last answered. After the start no peer joins (a bridge
    /// that comes late refuses itself, [`BridgeError::RunStarted`]), so a late one neither
    /// hides the loss of a peer nor counts as lost itself; a peer that announced
    /// [`RunEvent::Left`] is no longer watched.
    last_answer: BTreeMap<String, Instant>,
    next_hello: Instant,
    /// When [`Bridge::open`] began: the peer timeout counts from here.
    opened_at: Instant,
    /// The peer accepted at the first hello (a bridge of a split run): hellos and run events
    /// from any other are dropped and counted.
    peer: Option<String>,
    /// A start was handed on: another one is dropped.
    start_seen: bool,
}

impl Bridge {
    /// Checks the configuration and that no local process owns an imported service, opens the
    /// Zenoh session and answers hellos.
    /// A client retries until the peer timeout (see [`open_session`]); `stop` ends the retries.
    pub fn open(cfg: BridgeConfig, stop: &AtomicBool) -> Result<Self, BridgeError> {
        let opened_at = Instant::now();
        cfg.validate()?;
        check_local_owners(&cfg)?;
        let session = open_session(&cfg, opened_at + cfg.peer_timeout, stop)?;
        let zid = session.zid().to_string();
        let n = (cfg.export.len(), cfg.import.len());
        let shared = Arc::new(Shared::new(n));
        let hello = declare_hello(&session, &cfg.key_domain, &zid, cfg.run.clone(), &shared)?;
        let (run_tx, run_rx) = mpsc::channel();
        let (sh, rk) = (shared.clone(), run_key(&cfg.key_domain));
        let run_sub = session
            .declare_subscriber(run_key(&cfg.key_domain))
            .callback(move |s| {
                let ev = (s.payload().len() <= MAX_HELLO_BYTES)
                    .then(|| serde_json::from_slice::<RunEvent>(&s.payload().to_bytes()).ok())
                    .flatten();
                match ev {
                    Some(ev) => drop(run_tx.send(ev)),
                    None => sh.drop_msg(&rk, "not a run event"),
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
            last_answer: BTreeMap::new(),
            next_hello: Instant::now(),
            opened_at,
            peer: None,
            start_seen: false,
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
        let deadline = self.opened_at + self.cfg.peer_timeout;
        let selector = hello_selector(&self.cfg.key_domain);
        // a peer of another contract is skipped (a stranger's hello must not end the wait),
        // and named if no peer of ours came
        let mut other: Option<Hello> = None;
        loop {
            let answers = self.query(Duration::from_millis(300))?;
            let (answers, theirs): (Vec<Answer>, Vec<Answer>) =
                answers.into_iter().partition(|a| a.hello.contract == contract_hash());
            for a in theirs {
                self.shared.drop_msg(&hello_key(&self.cfg.key_domain, &a.hello.zid), "another contract");
                other = Some(a.hello);
            }
            if let Some(first) = answers.first() {
                let hello = first.hello.clone();
                if let (RunRole::AgentsHost, Some(a)) = (self.cfg.role, answers.iter().find(|a| a.hello.started)) {
                    // our agents would wait for a start that went out before we came
                    return Err(BridgeError::RunStarted {
                        peer: a.hello.zid.clone(),
                        domain: self.cfg.key_domain.clone(),
                    });
                }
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
                if let Some(Err(e)) = other.map(|h| h.check(None)) {
                    return Err(e);
                }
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
            let key = s.key(&self.cfg.key_domain);
            let (sh, len, k) = (self.shared.clone(), sample_len(*s), key.clone());
            let mut last_sent = 0u64;
            let sub = self
                .session
                .declare_subscriber(key.clone())
                .callback_mut(move |sample| {
                    let Some((notify, sent_ns)) = sample.attachment().and_then(|a| parse_attachment(&a.to_bytes()))
                    else {
                        return sh.drop_msg(&k, "bad attachment");
                    };
                    let n = sample.payload().len();
                    if !n.is_multiple_of(len) {
                        return sh.drop_msg(&k, "partial sample");
                    }
                    if n / len > MAX_SAMPLES_PER_MESSAGE {
                        return sh.drop_msg(&k, "flood");
                    }
                    if sent_ns <= last_sent {
                        return sh.drop_msg(&k, "replay");
                    }
                    last_sent = sent_ns;
                    let bytes = sample.payload().to_bytes().into_owned();
                    let _ = tx.send(Inbound::Data { port, bytes, notify, sent_ns });
                })
                .wait()
                .map_err(|e| BridgeError::zenoh(&format!("subscribing to {key}"), e))?;
            self.subs.push(sub);
        }
        Ok(())
    }

    /// Waits up to `wait` for the run's start or stop; every [`HELLO_EVERY`] also queries the
    /// peers (clock, contract, live services) and checks the threads. Returns the run events
    /// that arrived, start times converted to the local clock.
    pub fn tick(&mut self, wait: Duration) -> Result<Vec<RunEvent>, BridgeError> {
        if Instant::now() >= self.next_hello {
            let answers = self.query(Duration::from_millis(300))?;
            self.take(&answers)?;
            self.next_hello = Instant::now() + HELLO_EVERY;
        }
        self.check_threads()?;
        let wait = wait.min(self.next_hello.saturating_duration_since(Instant::now()));
        let mut events: Vec<RunEvent> = self.run_rx.recv_timeout(wait).into_iter().collect();
        events.extend(self.run_rx.try_iter());
        events.retain(|ev| self.accept(ev));
        Ok(events
            .into_iter()
            .map(|ev| match ev {
                RunEvent::Start { t0_ns, from } => {
                    self.shared.started.store(true, Ordering::SeqCst);
                    let t0 = self.clocks.get(&from).map_or(t0_ns, |c| c.to_local(t0_ns));
                    RunEvent::Start { t0_ns: t0, from }
                }
                e => {
                    if let RunEvent::Left { from, .. } = &e {
                        self.last_answer.remove(from);
                    }
                    e
                }
            })
            .collect())
    }

    /// How long the quietest watched peer has been silent (`None` before the first answer).
    pub fn peer_silent_for(&self) -> Option<Duration> {
        self.last_answer.values().map(|t| t.elapsed()).max()
    }

    /// Refuses to go on once a peer of the run has been silent for [`PEER_LOST`] (a split run
    /// whose other host is gone). Nothing before the first answer, nothing for a peer that
    /// announced that it left.
    pub fn check_peer(&self) -> Result<(), BridgeError> {
        match self.last_answer.iter().find(|(_, t)| t.elapsed() > PEER_LOST) {
            Some((peer, t)) => Err(BridgeError::PeerLost {
                peer: peer.clone(),
                domain: self.cfg.key_domain.clone(),
                silent: t.elapsed(),
            }),
            None => Ok(()),
        }
    }

    /// How many peer bridges answer now (within `timeout`).
    pub fn peers_now(&self, timeout: Duration) -> Result<usize, BridgeError> {
        Ok(self.query(timeout)?.iter().filter(|a| self.peer.as_ref().is_none_or(|p| *p == a.hello.zid)).count())
    }

    /// One round of hellos (answers that are not hellos counted and skipped).
    fn query(&self, timeout: Duration) -> Result<Vec<Answer>, BridgeError> {
        let selector = hello_selector(&self.cfg.key_domain);
        let sh = self.shared.clone();
        query_peers(&self.session, &selector, &self.zid, timeout, &|k: &str| sh.drop_msg(k, "not a hello"))
    }

    /// The peer this bridge accepted at its first hello (a bridge of a split run pins it).
    pub fn peer(&self) -> Option<&str> {
        self.peer.as_deref()
    }

    /// A run event from the pinned peer that can still apply (a second start, anything from
    /// another sender, dropped and counted).
    fn accept(&mut self, ev: &RunEvent) -> bool {
        let from = match ev {
            RunEvent::Start { from, .. }
            | RunEvent::Stop { from }
            | RunEvent::AgentDied { from, .. }
            | RunEvent::Left { from, .. } => from,
        };
        if *from == self.zid {
            return false; // our own announcement, as Zenoh delivers it locally too
        }
        let run = run_key(&self.cfg.key_domain);
        if self.cfg.role != RunRole::Standalone && self.peer.as_deref() != Some(from.as_str()) {
            self.shared.drop_msg(&run, "not from the pinned peer");
            return false;
        }
        if matches!(ev, RunEvent::Start { .. }) && self.start_seen {
            self.shared.drop_msg(&run, "start after the start");
            return false;
        }
        if matches!(ev, RunEvent::Start { .. }) {
            self.start_seen = true;
        }
        true
    }

    /// Tells the other bridges of the domain (after a [`RunEvent::Start`] this bridge's hello
    /// says the run has started).
    pub fn announce(&self, ev: &RunEvent) -> Result<(), BridgeError> {
        if matches!(ev, RunEvent::Start { .. }) {
            self.shared.started.store(true, Ordering::SeqCst);
        }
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
        // a QUIC session may take seconds to close (its peer already gone, the connection waits
        // out its close timer); what the bridge did is known, so it waits no longer than
        // CLOSE_WAIT and leaves the rest to the process's exit
        let (tx, rx) = mpsc::channel();
        let session = self.session.clone();
        std::thread::spawn(move || {
            let _ = session.close().wait();
            let _ = tx.send(());
        });
        let _ = rx.recv_timeout(CLOSE_WAIT);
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
            peer: self.peer.clone(),
            dropped: self.shared.dropped.lock().expect("counters").clone(),
        }
    }

    /// Answers into clock estimates (refusing another contract) and live services into the in
    /// loop.
    fn take(&mut self, answers: &[Answer]) -> Result<(), BridgeError> {
        let started = self.shared.started.load(Ordering::SeqCst);
        for a in answers {
            let zid = &a.hello.zid;
            // a newcomer after the start, or a peer that left, is not of this run now (and
            // whatever it is, it does not end this bridge)
            if started && !self.last_answer.contains_key(zid) {
                continue;
            }
            let key = hello_key(&self.cfg.key_domain, zid);
            if self.peer.as_ref().is_some_and(|p| p != zid) {
                self.shared.drop_msg(&key, "not the pinned peer");
                continue;
            }
            if a.hello.contract != contract_hash() {
                self.shared.drop_msg(&key, "another contract");
                continue;
            }
            a.hello.check(self.cfg.run.as_deref())?;
            if self.cfg.role != RunRole::Standalone && self.peer.is_none() {
                self.peer = Some(zid.clone());
            }
            self.last_answer.insert(zid.clone(), Instant::now());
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

/// Most samples one message may carry: more than any subscriber's buffer is a flood (the
/// legitimate out loop drains at most a buffer's worth per wake-up).
const MAX_SAMPLES_PER_MESSAGE: usize = 64;

/// How often a client retries to reach its router or peer.
const OPEN_RETRY: Duration = Duration::from_millis(500);

/// Opens the Zenoh session. A client cannot open one until its router or peer listens (Zenoh
/// gives up at once), so it retries every [`OPEN_RETRY`] until `deadline` (the peer timeout):
/// either host of a split run may start first. A peer listens or connects in the background.
fn open_session(cfg: &BridgeConfig, deadline: Instant, stop: &AtomicBool) -> Result<zenoh::Session, BridgeError> {
    let mut said = false;
    loop {
        let why = match zenoh::open(cfg.zenoh_config()?).wait() {
            Ok(session) => return Ok(session),
            Err(e) => e.to_string(),
        };
        let retry = cfg.zenoh.mode == ZenohMode::Client && !stop.load(Ordering::SeqCst);
        if !retry || Instant::now() + OPEN_RETRY >= deadline {
            return Err(BridgeError::Open { endpoints: cfg.zenoh.describe(), why });
        }
        if !said {
            eprintln!(
                "swarm bridge: cannot reach {} yet ({why}); retrying until the peer timeout ({:.1} s)",
                cfg.zenoh.describe(),
                cfg.peer_timeout.as_secs_f64()
            );
            said = true;
        }
        std::thread::sleep(OPEN_RETRY);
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
                started: shared.started.load(Ordering::SeqCst),
            };
            let _ = q.reply(reply_key.clone(), serde_json::to_vec(&hello).expect("hello serialises")).wait();
        })
        .wait()
        .map_err(|e| BridgeError::zenoh(&format!("declaring the hello queryable {key}"), e))
}
