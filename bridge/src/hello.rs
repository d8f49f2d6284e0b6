//! The bridges' handshake and clock estimate. Every bridge answers queries on
//! `swarm/<domain>/@bridge/<zid>` with a [`Hello`]: its contract hash, swarm version, the
//! services it exports that have a local publisher right now, and its CLOCK_MONOTONIC at the
//! moment of the answer. A bridge queries its peers at connect (refusing one of another
//! contract) and then every [`HELLO_EVERY`]: each answer is one NTP-style sample of the peer's
//! clock offset ([`ClockEstimate`]).

use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use zenoh::Wait;

use crate::BridgeError;

/// How often a bridge queries its peers (clock samples, live services, contract).
pub const HELLO_EVERY: Duration = Duration::from_millis(500);

/// A peer of a split run that has not answered for this long is gone (ten hellos missed: a
/// loaded host answers late, a dead one never).
pub const PEER_LOST: Duration = Duration::from_secs(5);

/// SHA-256 (hex, first 16 bytes) of the message contract: every payload's size, alignment and
/// field offsets and the contract's constants, as the Rust types lay them out, and the version
/// of the bridges' message format ([`crate::forward::WIRE_VERSION`]).
pub fn contract_hash() -> String {
    let mut h = Sha256::new();
    for line in swarm_runtime::wire::contract::expected_layout_lines() {
        h.update(line.as_bytes());
        h.update(b"\n");
    }
    for (name, value, _) in swarm_runtime::wire::contract::constants() {
        h.update(format!("{name}={value}\n").as_bytes());
    }
    h.update(format!("bridge_wire={}\n", crate::forward::WIRE_VERSION).as_bytes());
    h.finalize()[..16].iter().map(|b| format!("{b:02x}")).collect()
}

/// What a bridge answers.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Hello {
    /// [`contract_hash`] of the answering bridge.
    pub contract: String,
    /// Its swarm version.
    pub version: String,
    /// Its Zenoh id.
    pub zid: String,
    /// Service names it exports whose local publisher is there.
    pub live: Vec<String>,
    /// Its CLOCK_MONOTONIC when it answered, ns.
    pub now_ns: u64,
    /// The split run's [`swarm_runtime::model::scenario::Scenario::fingerprint`], for a bridge of a run
    /// (`--scenario`); none for a stand-alone bridge.
    #[serde(default)]
    pub run: Option<String>,
    /// Its run has started (it announced or heard the start): an agents host's bridge that
    /// meets such a peer first came too late and refuses to join.
    #[serde(default)]
    pub started: bool,
}

impl Hello {
    /// Refuses a peer of another contract, and a peer of another run when both bridges belong
    /// to runs (`run`: ours).
    pub fn check(&self, run: Option<&str>) -> Result<(), BridgeError> {
        let ours = contract_hash();
        if self.contract != ours {
            return Err(BridgeError::ContractMismatch {
                peer: self.zid.clone(),
                peer_version: self.version.clone(),
                theirs: self.contract.clone(),
                ours,
                ours_version: env!("CARGO_PKG_VERSION").to_string(),
            });
        }
        if let (Some(theirs), Some(ours)) = (self.run.as_deref(), run) {
            if theirs != ours {
                return Err(BridgeError::RunMismatch {
                    peer: self.zid.clone(),
                    theirs: theirs.into(),
                    ours: ours.into(),
                });
            }
        }
        Ok(())
    }
}

/// Largest hello accepted, bytes.
pub const MAX_HELLO_BYTES: usize = 64 * 1024;

/// One answer with the local send and receive times around it.
#[derive(Debug, Clone)]
pub struct Answer {
    pub hello: Hello,
    pub sent_ns: u64,
    pub received_ns: u64,
}

/// Queries every other bridge of `domain` once (answers within `timeout`). An answer that is
/// not a hello is skipped and handed to `bad` (its key), never fatal.
pub fn query_peers(
    session: &zenoh::Session,
    selector: &str,
    own_zid: &str,
    timeout: Duration,
    bad: &dyn Fn(&str),
) -> Result<Vec<Answer>, BridgeError> {
    let sent_ns = swarm_runtime::ipc::monotonic_ns();
    let replies =
        session.get(selector).timeout(timeout).wait().map_err(|e| BridgeError::zenoh("querying the peers", e))?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        let received_ns = swarm_runtime::ipc::monotonic_ns();
        let Ok(sample) = reply.result() else { continue };
        // a hello is a few hundred bytes: a larger answer is not one
        if sample.payload().len() > MAX_HELLO_BYTES {
            bad(sample.key_expr().as_str());
            continue;
        }
        let bytes = sample.payload().to_bytes();
        let Ok(hello) = serde_json::from_slice::<Hello>(&bytes) else {
            bad(sample.key_expr().as_str());
            continue;
        };
        if hello.zid != own_zid {
            out.push(Answer { hello, sent_ns, received_ns });
        }
    }
    Ok(out)
}

/// A peer's clock offset (peer − local CLOCK_MONOTONIC), NTP style: each sample is
/// `θ = t_peer − (t_send + t_receive)/2` with uncertainty `δ/2` (`δ` the round trip); the
/// estimate is the sample of the smallest round trip among the last [`ClockEstimate::WINDOW`].
#[derive(Debug, Clone, Default, Serialize)]
pub struct ClockEstimate {
    /// Offset, ns (peer − local).
    pub offset_ns: i64,
    /// Half the round trip of the sample used, ns.
    pub uncertainty_ns: u64,
    /// Samples taken.
    pub samples: u64,
    #[serde(skip)]
    window: Vec<(u64, i64)>,
}

impl ClockEstimate {
    /// Samples the estimate keeps.
    pub const WINDOW: usize = 16;

    /// Adds the sample of one answer.
    pub fn add(&mut self, a: &Answer) {
        let rtt = a.received_ns.saturating_sub(a.sent_ns);
        let mid = (a.sent_ns as i128 + a.received_ns as i128) / 2;
        let theta = (a.hello.now_ns as i128 - mid) as i64;
        self.window.push((rtt, theta));
        if self.window.len() > Self::WINDOW {
            self.window.remove(0);
        }
        self.samples += 1;
        let &(rtt, theta) = self.window.iter().min_by_key(|(r, _)| *r).expect("one sample at least");
        self.offset_ns = theta;
        self.uncertainty_ns = rtt / 2;
    }

    /// A peer's CLOCK_MONOTONIC stamp converted to the local clock.
    pub fn to_local(&self, peer_ns: u64) -> u64 {
        (peer_ns as i128 - self.offset_ns as i128).max(0) as u64
    }
}

/// The clock estimates of every peer seen, by Zenoh id.
pub type Clocks = BTreeMap<String, ClockEstimate>;

#[cfg(test)]
mod tests {
    use super::*;

    fn answer(sent: u64, peer: u64, received: u64) -> Answer {
        let hello = Hello {
            contract: contract_hash(),
            version: "x".into(),
            zid: "p".into(),
            live: vec![],
            now_ns: peer,
            run: None,
            started: false,
        };
        Answer { hello, sent_ns: sent, received_ns: received }
    }

    #[test]
    fn offset_is_taken_from_the_shortest_round_trip() {
        let mut c = ClockEstimate::default();
        c.add(&answer(1_000, 6_000, 3_000)); // rtt 2000, theta 4000
        c.add(&answer(10_000, 15_100, 10_200)); // rtt 200, theta 5000
        c.add(&answer(20_000, 30_000, 26_000)); // rtt 6000
        assert_eq!((c.offset_ns, c.uncertainty_ns, c.samples), (5_000, 100, 3));
        assert_eq!(c.to_local(25_000), 20_000);
    }

    #[test]
    fn another_contract_is_refused_by_name() {
        let mut a = answer(0, 0, 0).hello;
        assert!(a.check(None).is_ok());
        a.contract = "0000".into();
        let e = a.check(None).unwrap_err().to_string();
        assert!(e.contains("refusing peer bridge p") && e.contains("contract hash is 0000"), "{e}");
    }

    #[test]
    fn a_hello_without_started_is_not_started() {
        let mut v = serde_json::to_value(answer(0, 0, 0).hello).unwrap();
        v.as_object_mut().unwrap().remove("started");
        let h: Hello = serde_json::from_value(v).unwrap();
        assert!(!h.started, "an older bridge's hello");
    }

    #[test]
    fn another_run_is_refused_only_between_bridges_of_runs() {
        let mut a = answer(0, 0, 0).hello;
        assert!(a.check(Some("ours")).is_ok(), "a stand-alone peer (no run) is taken by a run's bridge");
        a.run = Some("theirs".into());
        assert!(a.check(None).is_ok(), "a stand-alone bridge takes any run's peer");
        assert!(a.check(Some("theirs")).is_ok());
        let e = a.check(Some("ours")).unwrap_err().to_string();
        assert!(e.contains("refusing peer bridge p") && e.contains("fingerprint theirs, ours ours"), "{e}");
    }

    #[test]
    fn contract_hash_is_stable_and_hex() {
        let h = contract_hash();
        assert_eq!(h.len(), 32);
        assert_eq!(h, contract_hash());
    }
}
