//! The bridge process (`swarm bridge`): open, wait for the peer, forward, report. Its loop is
//! that of its [`RunRole`]:
//!
//! * stand-alone: forwards until stopped;
//! * the world host's child (`swarm run --remote-agents`): `Ready` to its launcher once the peer
//!   answered, the launcher's start time announced to the peers, then the agents host's news
//!   (an agent died, the agents host left) handed to the launcher as [`PeerNews`] frames, and
//!   the launcher's stop announced (repeated until the peers left);
//! * the agents host's child (`swarm agents`): `Ready` once the peer answered, the world host's
//!   start (converted to this host's clock) and end handed to the launcher as [`PeerNews`]
//!   frames, the launcher's [`ToChild::AgentDied`] announced to the world host, and — ending
//!   before the world host's run ended (its launcher stopped or died: `PR_SET_PDEATHSIG`) —
//!   [`RunEvent::Left`] announced, so the world host puts those robots on the fallback at once.
//!
//! Every child's frames are the launcher's typed control channel (`swarm_runtime::protocol`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use swarm_runtime::protocol;
use swarm_runtime::protocol::control::{announce_peer, PeerNews};
use swarm_runtime::protocol::{ControlInbox, ToChild};
use swarm_runtime::report::latency::{self, HostClock};

use crate::{Bridge, BridgeConfig, BridgeError, RunEvent, RunRole};

/// Where a bridge process writes its report and the peers' clocks.
#[derive(Debug, Clone, Default)]
pub struct NodeFiles {
    /// `bridge.json`: what the bridge did, written at exit (also after an error).
    pub report: Option<PathBuf>,
    /// The run directory of the world host's child: `clocks.json` goes there.
    pub run_dir: Option<PathBuf>,
}

/// The whole bridge process: open, wait for a peer (unless the peer timeout is 0), forward in
/// the loop of `cfg.role` until it ends, write the report. `stop`: the process's stop flag.
pub fn run(cfg: BridgeConfig, stop: &AtomicBool, files: &NodeFiles) -> Result<(), BridgeError> {
    let mut bridge = Bridge::open(cfg, stop)?;
    let c = bridge.config();
    eprintln!(
        "swarm bridge: domain `{}`, Zenoh {} ({}), {} service(s) out, {} in; waiting for a peer",
        c.domain,
        bridge.zid(),
        c.zenoh.describe(),
        c.export.len(),
        c.import.len()
    );
    if !c.peer_timeout.is_zero() {
        let peer = bridge.wait_peer(stop)?;
        eprintln!("swarm bridge: peer {} (swarm {}, same contract {})", peer.zid, peer.version, peer.contract);
    }
    bridge.start()?;
    let result = match bridge.config().role {
        RunRole::Standalone => standalone(&mut bridge, stop),
        RunRole::WorldHost => world_host(&mut bridge, stop, files.run_dir.as_deref()),
        RunRole::AgentsHost => agents_host(&mut bridge, stop),
    };
    let report = bridge.close();
    // what it did is written also when it ends with an error (e.g. its peer was lost)
    if let (Some(path), Ok(report)) = (&files.report, &report) {
        let json = serde_json::to_string_pretty(report).expect("report serialises");
        std::fs::write(path, json)
            .map_err(|e| BridgeError::Process(format!("cannot write {}: {e}", path.display())))?;
    }
    result?;
    let report = report?;
    eprintln!(
        "swarm bridge: sent {}, received {}, lost {}; hop p50 {:.0} µs p99 {:.0} µs",
        report.sent.iter().map(|s| s.1).sum::<u64>(),
        report.received.iter().map(|s| s.1).sum::<u64>(),
        report.lost,
        report.hop_us[0],
        report.hop_us[1]
    );
    for (zid, c) in &report.clocks {
        eprintln!(
            "swarm bridge: clock of {zid}: offset {:+.3} ms ± {:.3} ms ({} samples)",
            c.offset_ns as f64 * 1e-6,
            c.uncertainty_ns as f64 * 1e-6,
            c.samples
        );
    }
    Ok(())
}

/// Stand-alone: forward until stopped.
fn standalone(bridge: &mut Bridge, stop: &AtomicBool) -> Result<(), BridgeError> {
    while !stop.load(Ordering::SeqCst) {
        bridge.tick(Duration::from_millis(50))?;
    }
    Ok(())
}

/// A frame to the launcher; a launcher that is gone stops this bridge (its inbox sees that).
fn tell_launcher(news: PeerNews) -> Result<(), BridgeError> {
    announce_peer(news).map_err(|e| BridgeError::Process(format!("cannot tell the launcher: {e}")))
}

fn ready() -> Result<ControlInbox, BridgeError> {
    protocol::announce_ready()
        .map_err(|e| BridgeError::Process(format!("cannot tell the launcher we are ready: {e}")))?;
    // the launcher's frames from now on (its start, agents' deaths, the stop; the end of stdin
    // without a stop: it is gone): all through the inbox, which turns a stop into a stop request
    Ok(ControlInbox::spawn())
}

/// The world host's child: the launcher's start announced, the agents host's news handed on,
/// the launcher's stop announced. The peers' clocks go to `<run_dir>/clocks.json`.
fn world_host(bridge: &mut Bridge, stop: &AtomicBool, run_dir: Option<&Path>) -> Result<(), BridgeError> {
    let mut clocks = ClockFile { run_dir, written: Vec::new() };
    let inbox = ready()?;
    let from = bridge.zid().to_string();
    let mut started = false;
    while !stop.load(Ordering::SeqCst) {
        // the launcher's start is 50 ms ahead: it goes on within 5 ms of its frame
        let wait = Duration::from_millis(if started { 20 } else { 5 });
        for ev in bridge.tick(wait)? {
            match ev {
                RunEvent::AgentDied { robot, how, .. } => tell_launcher(PeerNews::AgentDied { robot, how })?,
                RunEvent::Left { how, .. } => tell_launcher(PeerNews::AgentsLeft { how })?,
                RunEvent::Start { .. } | RunEvent::Stop { .. } => {}
            }
        }
        bridge.check_peer()?;
        clocks.update(bridge)?;
        while let Some(c) = inbox.try_recv() {
            if let ToChild::Start { t0_ns } = c {
                bridge.announce(&RunEvent::Start { t0_ns, from: from.clone() })?;
                started = true;
            }
        }
    }
    announce_stop(bridge, &from)
}

/// The agents host's child: the world host's start and end handed to the launcher, its agents'
/// deaths announced; [`RunEvent::Left`] announced if it ends before the world host's run did.
fn agents_host(bridge: &mut Bridge, stop: &AtomicBool) -> Result<(), BridgeError> {
    let inbox = ready()?;
    let from = bridge.zid().to_string();
    let mut ended = false;
    let result = (|| {
        while !stop.load(Ordering::SeqCst) {
            for ev in bridge.tick(Duration::from_millis(20))? {
                match ev {
                    RunEvent::Start { t0_ns, .. } => tell_launcher(PeerNews::Started { t0_ns })?,
                    RunEvent::Stop { .. } if !ended => {
                        ended = true;
                        tell_launcher(PeerNews::Ended)?;
                    }
                    _ => {}
                }
            }
            if !ended {
                bridge.check_peer()?;
            }
            while let Some(c) = inbox.try_recv() {
                if let ToChild::AgentDied { robot, how } = c {
                    bridge.announce(&RunEvent::AgentDied { robot, how, from: from.clone() })?;
                }
            }
        }
        Ok(())
    })();
    if !ended {
        let how = if inbox.launcher_gone(Duration::from_millis(200)) {
            "its launcher (`swarm agents`) is gone"
        } else {
            "its launcher (`swarm agents`) stopped its agents"
        };
        let _ = bridge.announce(&RunEvent::Left { how: how.into(), from });
    }
    result
}

/// The peers' clocks into `<run>/clocks.json` for the latency report, when they changed.
struct ClockFile<'a> {
    run_dir: Option<&'a Path>,
    written: Vec<HostClock>,
}

impl ClockFile<'_> {
    fn update(&mut self, bridge: &Bridge) -> Result<(), BridgeError> {
        let Some(dir) = self.run_dir else { return Ok(()) };
        let now = bridge.host_clocks();
        if now != self.written {
            latency::write_clocks(dir, &now).map_err(|e| BridgeError::Process(e.to_string()))?;
            self.written = now;
        }
        Ok(())
    }
}

/// How long the world host's bridge repeats the run's stop until its peers have left (well
/// within the launcher's stop grace, so its report is still written).
const STOP_LINGER: Duration = Duration::from_millis(500);

/// The run's stop, repeated until no peer answers any more (a peer leaves when it hears it) or
/// [`STOP_LINGER`]: one message could be lost as the session closes.
fn announce_stop(bridge: &Bridge, from: &str) -> Result<(), BridgeError> {
    let until = Instant::now() + STOP_LINGER;
    loop {
        bridge.announce(&RunEvent::Stop { from: from.to_string() })?;
        if bridge.peers_now(Duration::from_millis(100))? == 0 || Instant::now() >= until {
            return Ok(());
        }
    }
}
