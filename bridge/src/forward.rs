//! The two forwarding loops, each on its own thread with its own iceoryx2 node (iceoryx2 ports
//! are `!Send`): out (local subscribers → Zenoh publishers) and in (Zenoh samples → local
//! publishers).
//!
//! A Zenoh message carries what one wake-up of the out loop drained from one service: 1..n whole
//! samples, their payload bytes unchanged and concatenated, oldest first (the receiver splits it
//! by the contract's payload size), and a 9-byte attachment: `flags: u8` (bit 0: wake the
//! listeners after publishing the last sample) and `sent_ns: u64` little-endian (the sending
//! bridge's CLOCK_MONOTONIC when it forwarded). A message with an empty payload is a wake-up
//! alone. The out loop sets the wake-up flag on a service's message when its listener fired, so
//! a receiver is woken exactly when a local one would be (a lock-step world wakes the agents only
//! at control ticks), once, after all the samples are there. Of the messages one wake-up sends,
//! only the last is `express`: Zenoh packs the others into the same batch, so a control tick's
//! odometry and neighbours of every robot usually cross as one TCP write.

use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use swarm_runtime::ipc;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use crate::gate::CommandGate;
use crate::keys::Service;
use crate::link::{LinkQueue, LinkSpec};
use crate::ports::{open_export, open_import, ExportPort, ImportPort};
use crate::shared::Shared;
use crate::BridgeError;

/// Bit 0 of the attachment's flags: wake the listeners.
pub const FLAG_NOTIFY: u8 = 1;
/// Length of the attachment.
pub const ATTACHMENT_LEN: usize = 9;
/// Version of the message format above, part of the contract hash a peer must match (1: one
/// sample per message; 2: 1..n samples).
pub const WIRE_VERSION: u32 = 2;

/// The attachment of a message.
pub fn attachment(notify: bool, sent_ns: u64) -> [u8; ATTACHMENT_LEN] {
    let mut a = [0u8; ATTACHMENT_LEN];
    a[0] = if notify { FLAG_NOTIFY } else { 0 };
    a[1..].copy_from_slice(&sent_ns.to_le_bytes());
    a
}

/// (notify, sent_ns) of an attachment; `None` if it is not one.
pub fn parse_attachment(a: &[u8]) -> Option<(bool, u64)> {
    (a.len() == ATTACHMENT_LEN)
        .then(|| (a[0] & FLAG_NOTIFY != 0, u64::from_le_bytes(a[1..].try_into().expect("8 bytes"))))
}

/// What the in loop is handed.
pub(crate) enum Inbound {
    /// A message for imported service `port`.
    Data { port: usize, bytes: Vec<u8>, notify: bool, sent_ns: u64 },
    /// The peer has a publisher on imported service `port`: take its place locally.
    Live(usize),
}

/// How long a loop sleeps at most before it looks at the stop flag.
const POLL: Duration = Duration::from_millis(100);

/// The out loop: until the bridge stops.
pub(crate) fn out_loop(
    (domain, key_domain): (String, String),
    services: Vec<Service>,
    session: zenoh::Session,
    (link, modelled): (LinkSpec, bool),
    shared: Arc<Shared>,
) -> Result<(), BridgeError> {
    let node = ipc::create_node(&ipc::domain_config(&domain)?, "swarm-bridge-out")?;
    let ports: Vec<Box<dyn ExportPort>> = services.iter().map(|&s| open_export(&node, s)).collect::<Result<_, _>>()?;
    // per service: the publisher of a wake-up's last message (express: sent at once) and of the
    // others (batched with what follows)
    let (mut last, mut batched) = (Vec::new(), Vec::new());
    for s in &services {
        for (express, pubs) in [(true, &mut last), (false, &mut batched)] {
            let p = session
                .declare_publisher(s.key(&key_domain))
                .congestion_control(CongestionControl::Block)
                .express(express)
                .wait()
                .map_err(|e| BridgeError::zenoh(&format!("declaring the publisher of {}", s.key(&key_domain)), e))?;
            pubs.push(p);
        }
    }
    // one WaitSet for the loop's life (building one per wait costs more than the hop)
    let waitset = ipc::AnyWaitSet::new()?;
    let listeners: Vec<_> = ports.iter().map(|p| p.listener()).collect();
    let any = waitset.attach(&listeners)?;
    let mut queue = LinkQueue::new(&link, &services, modelled);
    let mut due = Vec::new();
    let mut next_live = 0u64;
    // every message's send stamp advances (a receiver drops one that does not: a replay)
    let mut last_sent = 0u64;
    while !shared.stop.load(Ordering::SeqCst) {
        let now = ipc::monotonic_ns();
        let wait = queue.next_due().map_or(POLL, |d| Duration::from_nanos(d.saturating_sub(now)).min(POLL));
        // the listeners that fired (their pending wake-ups consumed; a wake-up that comes later
        // leaves its listener ready for the next wait); every port is drained (its samples go
        // with the next wake-up of any service)
        let fired = any.wait(wait)?;
        for (k, p) in ports.iter().enumerate() {
            collect(p.as_ref(), k, fired.contains(&k), &mut queue)?;
        }
        let now = ipc::monotonic_ns();
        due.extend(queue.take_due(now));
        let n = due.len();
        for (j, m) in due.drain(..).enumerate() {
            let publ = if j + 1 == n { &last[m.port] } else { &batched[m.port] };
            last_sent = ipc::monotonic_ns().max(last_sent + 1);
            let att = attachment(m.notify, last_sent);
            publ.put(m.bytes)
                .attachment(att.to_vec())
                .wait()
                .map_err(|e| BridgeError::zenoh("forwarding a sample", e))?;
            shared.count_out(m.port, m.samples);
        }
        shared.set_link_counts(&queue.counts);
        if now >= next_live {
            next_live = now + 100_000_000;
            let live = services.iter().zip(&ports).filter(|(_, p)| p.publishers() > 0).map(|(s, _)| s.name()).collect();
            *shared.live.lock().expect("live list") = live;
        }
    }
    Ok(())
}

/// Every new sample of port `k` onto the link as one message, with the wake-up if `woke` (a
/// wake-up alone if there was no new sample).
fn collect(p: &dyn ExportPort, k: usize, woke: bool, queue: &mut LinkQueue) -> Result<(), BridgeError> {
    let now = ipc::monotonic_ns();
    let mut bytes = Vec::new();
    p.drain(&mut |b| bytes.extend_from_slice(b))?;
    if !bytes.is_empty() || woke {
        queue.push(now, k, bytes, p.sample_len(), woke, &|b| p.link_time(b));
    }
    Ok(())
}

/// The in loop: until the bridge stops.
pub(crate) fn in_loop(
    domain: String,
    services: Vec<Service>,
    rx: mpsc::Receiver<Inbound>,
    shared: Arc<Shared>,
) -> Result<(), BridgeError> {
    let node = ipc::create_node(&ipc::domain_config(&domain)?, "swarm-bridge-in")?;
    let mut ports: Vec<Option<Box<dyn ImportPort>>> = services.iter().map(|_| None).collect();
    let mut gates: Vec<CommandGate> = services.iter().map(|_| CommandGate::default()).collect();
    while !shared.stop.load(Ordering::SeqCst) {
        let m = match rx.recv_timeout(POLL) {
            Ok(m) => m,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let port = match &m {
            Inbound::Data { port, .. } | Inbound::Live(port) => *port,
        };
        if ports[port].is_none() {
            ports[port] = Some(open_import(&node, services[port], &domain)?);
        }
        if let Inbound::Data { port, mut bytes, notify, sent_ns } = m {
            // at most one command per message and tick (the world's queue holds 16)
            for _ in 0..gates[port].admit(services[port], &mut bytes) {
                shared.drop_msg(&services[port].name(), "past tick");
            }
            // a command's publish stamp onto this host's clock (docs/MODEL.md §5.1)
            crate::stamps::to_local(services[port], &mut bytes, shared.offset_ns.load(Ordering::Relaxed));
            let n = ports[port].as_ref().expect("opened above").publish(&bytes, notify)?;
            if n < bytes.len() / crate::ports::sample_len(services[port]) {
                shared.drop_msg(&services[port].name(), "invalid sample");
            }
            shared.count_in(port, n, sent_ns);
        }
    }
    Ok(())
}
