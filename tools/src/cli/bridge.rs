//! `swarm bridge`: forwards chosen services between this host's iceoryx2 domain and a Zenoh
//! session (see the `swarm_bridge` crate). Also the world host's bridge child of
//! `swarm run --remote-agents` (`--child`) and the agents host's of `swarm agents`
//! (`--follow-run`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::Args;
use swarm_bridge::{keys, link, Bridge, BridgeConfig, LinkSpec, RunEvent, ZenohMode, ZenohOptions};
use swarm_runtime::latency::{self, HostClock};
use swarm_runtime::launch;
use swarm_runtime::msg::MAX_ROBOTS;

/// The Zenoh side, shared by `swarm bridge`, `swarm run --remote-agents` and `swarm agents`.
#[derive(Args, Clone, Debug, Default)]
pub struct ZenohArgs {
    /// Zenoh session mode: peer (no router needed) or client.
    #[arg(long, value_enum, default_value_t = ZMode::Peer)]
    pub zenoh_mode: ZMode,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Endpoint of the other host's bridge to connect to (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file (--listen/--connect override its endpoints).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Seconds to wait for the other host's bridge at connect (0: do not wait; forward to
    /// whatever Zenoh subscribers there are, e.g. an outside client).
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub peer_timeout: f64,
    /// The domain named in the key expressions (`swarm/<zenoh-domain>/…`; default: --domain), to
    /// join hosts whose local iceoryx2 domains differ.
    #[arg(long, value_name = "NAME")]
    pub zenoh_domain: Option<String>,
    /// A TOML file with a `[link]` table (the scenario's format; a scenario file works too):
    /// injected loss, delay, jitter, bandwidth. Replaces the scenario's table: of the whole run
    /// for `swarm run --remote-agents` and `swarm agents`, of what this bridge sends for
    /// `swarm bridge`.
    #[arg(long, value_name = "FILE")]
    pub link: Option<PathBuf>,
}

/// Zenoh session mode on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ZMode {
    #[default]
    Peer,
    Client,
}

impl ZenohArgs {
    /// The options as the bridge library takes them.
    pub fn options(&self) -> ZenohOptions {
        ZenohOptions {
            mode: match self.zenoh_mode {
                ZMode::Peer => ZenohMode::Peer,
                ZMode::Client => ZenohMode::Client,
            },
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            config_file: self.zenoh_config.clone(),
        }
    }

    /// The arguments that hand the same options to a `swarm bridge` child.
    pub fn to_args(&self) -> Vec<String> {
        let mut v =
            vec!["--zenoh-mode".to_string(), if self.zenoh_mode == ZMode::Peer { "peer" } else { "client" }.into()];
        for l in &self.listen {
            v.extend(["--listen".into(), l.clone()]);
        }
        for c in &self.connect {
            v.extend(["--connect".into(), c.clone()]);
        }
        if let Some(f) = &self.zenoh_config {
            v.extend(["--zenoh-config".into(), f.display().to_string()]);
        }
        // (no --link: a child reads the run's table from the scenario it is given)
        if let Some(d) = &self.zenoh_domain {
            v.extend(["--zenoh-domain".into(), d.clone()]);
        }
        v.extend(["--peer-timeout".into(), self.peer_timeout.to_string()]);
        v
    }

    /// Refuses bad values before any process starts.
    pub fn validate(&self) -> anyhow::Result<()> {
        if !(self.peer_timeout.is_finite() && self.peer_timeout >= 0.0) {
            bail!("--peer-timeout must be a number of seconds ≥ 0, got {}", self.peer_timeout);
        }
        self.options().validate()?;
        if let Some(f) = &self.link {
            link::load(f)?;
        }
        Ok(())
    }

    /// `--link FILE` replaces the scenario's `[link]` table (validated with the scenario).
    pub fn apply_link(&self, sc: &mut swarm_runtime::scenario::Scenario) -> anyhow::Result<()> {
        if let Some(f) = &self.link {
            sc.link = link::load(f)?;
        }
        Ok(())
    }
}

#[derive(Args)]
pub struct BridgeArgs {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// iceoryx2 domain (also the second element of every key expression).
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN)]
    pub domain: String,
    /// Local services to send to Zenoh: `truth` or STREAM:ROBOTS (`command:0-4`), `;`-separated
    /// or repeated.
    #[arg(long, value_name = "SERVICES")]
    pub export: Vec<String>,
    /// Services to take from Zenoh and publish locally (same form).
    #[arg(long, value_name = "SERVICES")]
    pub import: Vec<String>,
    /// Print `start <t0 ns>` (converted to this host's clock) and `stop` as the run starts and
    /// ends; exit at the stop.
    #[arg(long)]
    pub follow_run: bool,
    /// Write what the bridge did (counts, hop, clock offsets) to this JSON file at exit.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// A child of `swarm run`: `Ready` after the peer answered, the run's start and stop
    /// announced to the peers.
    #[arg(long, hide = true)]
    pub child: bool,
    /// The run's scenario: its `[link]` table applies unless --link is given.
    #[arg(long, hide = true)]
    pub scenario: Option<String>,
    /// The run's mode: in lockstep the receivers model the link's loss, so a lost sample is
    /// forwarded (and counted); otherwise it is not delivered.
    #[arg(long, hide = true)]
    pub mode: Option<String>,
    /// (launcher child argument, accepted and unused)
    #[arg(long, hide = true)]
    pub run_dir: Option<PathBuf>,
}

impl BridgeArgs {
    fn config(&self) -> anyhow::Result<BridgeConfig> {
        self.zenoh.validate()?;
        let scenario = self.scenario.as_deref().map(swarm_runtime::scenario::Scenario::load).transpose()?;
        let link = match (&self.zenoh.link, &scenario) {
            (Some(f), _) => link::load(f)?,
            (None, Some(sc)) => sc.link.clone(),
            (None, None) => LinkSpec::default(),
        };
        // a bridge of a run: what its peer's run must agree on (with the link table it applies)
        let run = scenario.map(|sc| {
            let sc = swarm_runtime::scenario::Scenario { link: link.clone(), ..sc };
            sc.fingerprint(self.mode.as_deref().unwrap_or("realtime"))
        });
        Ok(BridgeConfig {
            domain: self.domain.clone(),
            key_domain: self.zenoh.zenoh_domain.clone().unwrap_or_else(|| self.domain.clone()),
            zenoh: self.zenoh.options(),
            export: keys::parse_services(&self.export, MAX_ROBOTS)?,
            import: keys::parse_services(&self.import, MAX_ROBOTS)?,
            peer_timeout: Duration::from_secs_f64(self.zenoh.peer_timeout),
            link,
            modelled_loss: self.mode.as_deref() == Some("lockstep"),
            run,
        })
    }
}

pub fn run(a: BridgeArgs) -> anyhow::Result<()> {
    let stop = super::stop_flag()?;
    let cfg = a.config()?;
    let mut bridge = Bridge::open(cfg)?;
    let (n_out, n_in) = (bridge.config().export.len(), bridge.config().import.len());
    eprintln!(
        "swarm bridge: domain `{}`, Zenoh {} ({}), {n_out} service(s) out, {n_in} in; waiting for a peer",
        bridge.config().domain,
        bridge.zid(),
        bridge.config().zenoh.describe()
    );
    if a.zenoh.peer_timeout > 0.0 {
        let peer = bridge.wait_peer(stop)?;
        eprintln!("swarm bridge: peer {} (swarm {}, same contract {})", peer.zid, peer.version, peer.contract);
    } else if a.child || a.follow_run {
        bail!("a bridge of a split run must wait for its peer: --peer-timeout must be > 0");
    }
    bridge.start()?;
    let result = if a.child {
        child_loop(&mut bridge, stop, a.run_dir.as_deref())
    } else {
        follow_loop(&mut bridge, stop, a.follow_run)
    };
    let report = bridge.close();
    // what it did is written also when it ends with an error (e.g. its peer was lost)
    if let (Some(path), Ok(report)) = (&a.report, &report) {
        let json = serde_json::to_string_pretty(report).expect("report serialises");
        std::fs::write(path, json).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let report = match (result, report) {
        (Err(e), _) => return Err(e),
        (Ok(()), r) => r?,
    };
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

/// Stand-alone or following a split run: forward until stopped (or, following, until the run's
/// stop).
fn follow_loop(bridge: &mut Bridge, stop: &AtomicBool, follow: bool) -> anyhow::Result<()> {
    use std::io::Write;
    while !stop.load(Ordering::SeqCst) {
        let events = bridge.tick(Duration::from_millis(50))?;
        if follow {
            bridge.check_peer()?;
        }
        for ev in events {
            if !follow {
                continue;
            }
            let mut out = std::io::stdout().lock();
            match ev {
                RunEvent::Start { t0_ns, .. } => writeln!(out, "start {t0_ns}")?,
                RunEvent::Stop { .. } => {
                    writeln!(out, "stop")?;
                    out.flush()?;
                    return Ok(());
                }
            }
            out.flush()?;
        }
    }
    Ok(())
}

/// The peers' clocks into `<run>/clocks.json` for the latency report, when they changed.
struct ClockFile<'a> {
    run_dir: Option<&'a Path>,
    written: Vec<HostClock>,
}

impl ClockFile<'_> {
    fn update(&mut self, bridge: &Bridge) -> anyhow::Result<()> {
        let Some(dir) = self.run_dir else { return Ok(()) };
        let now = bridge.host_clocks();
        if now != self.written {
            latency::write_clocks(dir, &now)?;
            self.written = now;
        }
        Ok(())
    }
}

/// The launcher's child: `Ready`, then the start time from the launcher announced to the peers,
/// then forwarding until the launcher's stop, announced too. The peers' clocks go to
/// `<run_dir>/clocks.json` as they are estimated.
fn child_loop(bridge: &mut Bridge, stop: &AtomicBool, run_dir: Option<&Path>) -> anyhow::Result<()> {
    let mut clocks = ClockFile { run_dir, written: Vec::new() };
    launch::announce_ready().context("announcing readiness")?;
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(launch::wait_start());
    });
    let t0 = loop {
        if stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        bridge.tick(Duration::from_millis(5))?;
        bridge.check_peer()?;
        clocks.update(bridge)?;
        match rx.try_recv() {
            Ok(r) => break r.context("waiting for the start")?,
            Err(mpsc::TryRecvError::Empty) => continue,
            Err(mpsc::TryRecvError::Disconnected) => return Ok(()),
        }
    };
    let from = bridge.zid().to_string();
    bridge.announce(&RunEvent::Start { t0_ns: t0, from: from.clone() })?;
    let _inbox = launch::ControlInbox::spawn();
    while !stop.load(Ordering::SeqCst) {
        bridge.tick(Duration::from_millis(50))?;
        bridge.check_peer()?;
        clocks.update(bridge)?;
    }
    announce_stop(bridge, &from)
}

/// How long the world host's bridge repeats the run's stop until its peers have left (well
/// within the launcher's stop grace, so its report is still written).
const STOP_LINGER: Duration = Duration::from_millis(500);

/// The run's stop, repeated until no peer answers any more (a peer leaves when it hears it) or
/// [`STOP_LINGER`]: one message could be lost as the session closes.
fn announce_stop(bridge: &Bridge, from: &str) -> anyhow::Result<()> {
    let until = std::time::Instant::now() + STOP_LINGER;
    loop {
        bridge.announce(&RunEvent::Stop { from: from.to_string() })?;
        if bridge.peers_now(Duration::from_millis(100))? == 0 || std::time::Instant::now() >= until {
            return Ok(());
        }
    }
}

/// `swarm run --remote-agents ROBOTS` and the bridge's Zenoh options.
#[derive(Args, Clone, Debug, Default)]
pub struct RemoteArgs {
    /// Robots whose agents run on another host (`swarm agents --robots …` there), e.g. `0-4`:
    /// their commands come over a Zenoh bridge this run starts (off by default).
    #[arg(long, value_name = "ROBOTS")]
    pub remote_agents: Option<String>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

impl RemoteArgs {
    /// The split run's remote part for scenario `sc` (`None`: everything on this host).
    pub fn remote_agents(
        &self,
        sc: &swarm_runtime::scenario::Scenario,
    ) -> anyhow::Result<Option<swarm_launch::remote::RemoteAgents>> {
        let Some(set) = &self.remote_agents else {
            let z = &self.zenoh;
            if !z.listen.is_empty() || !z.connect.is_empty() || z.zenoh_config.is_some() || z.link.is_some() {
                bail!("--listen, --connect, --zenoh-config and --link belong to a split run: give --remote-agents ROBOTS too");
            }
            return Ok(None);
        };
        self.zenoh.validate()?;
        let robots = keys::parse_robots(set, sc.robots).map_err(|e| anyhow::anyhow!("--remote-agents: {e}"))?;
        Ok(Some(swarm_launch::remote::RemoteAgents { robots, bridge_args: self.zenoh.to_args() }))
    }
}
