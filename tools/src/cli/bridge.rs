//! `swarm bridge`: forwards chosen services between this host's iceoryx2 domain and a Zenoh
//! session (see the `swarm_bridge` crate, whose `node` module holds the process loops). Also
//! the bridge child of a split run's launchers (`--child world-host` of
//! `swarm run --remote-agents`, `--child agents-host` of `swarm agents`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::bail;
use clap::Args;
use swarm_bridge::node::NodeFiles;
use swarm_bridge::{keys, link, BridgeConfig, LinkSpec, RunRole, ZenohMode, ZenohOptions};
use swarm_runtime::wire::msg::MAX_ROBOTS;

/// The Zenoh side, shared by `swarm bridge`, `swarm run --remote-agents` and `swarm agents`.
#[derive(Args, Clone, Debug, Default)]
pub struct ZenohArgs {
    /// Zenoh session mode: peer (no router needed) or client.
    #[arg(long, value_enum, default_value_t = ZMode::Peer)]
    pub zenoh_mode: ZMode,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 or quic/10.0.0.2:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Endpoint of the other host's bridge to connect to (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file (--listen/--connect override its endpoints).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// This host's certificate (PEM, signed by --tls-ca; `swarm certs` makes one): `quic/` and
    /// `tls/` endpoints are mutual TLS.
    #[arg(long, value_name = "FILE")]
    pub tls_cert: Option<PathBuf>,
    /// This host's private key (PEM; keep it mode 0600).
    #[arg(long, value_name = "FILE")]
    pub tls_key: Option<PathBuf>,
    /// The lab CA's certificate (PEM): the peer must present a certificate it signed.
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// The peer's certificate common name (its `--host` name in `swarm certs`): only that peer
    /// may read or write this bridge's keys (default: any certificate the CA signed).
    #[arg(long, value_name = "NAME")]
    pub peer_name: Option<String>,
    /// Allow plain tcp/ endpoints off this host: NOT authenticated, NOT encrypted — anyone on
    /// the network can read every stream and drive the robots. Only on a network you trust.
    #[arg(long)]
    pub insecure: bool,
    /// Seconds to wait for the other host's bridge at connect (0: do not wait; forward to
    /// whatever Zenoh subscribers there are, e.g. an outside client); a client retries
    /// reaching its router or peer until then too.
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
            tls: swarm_bridge::TlsFiles {
                cert: self.tls_cert.clone(),
                key: self.tls_key.clone(),
                ca: self.tls_ca.clone(),
            },
            peer_name: self.peer_name.clone(),
            insecure: self.insecure,
        }
    }

    /// Any of the network flags (they belong to a split run or a bridge).
    pub fn any_network(&self) -> bool {
        !self.listen.is_empty()
            || !self.connect.is_empty()
            || self.zenoh_config.is_some()
            || self.link.is_some()
            || self.tls_cert.is_some()
            || self.tls_key.is_some()
            || self.tls_ca.is_some()
            || self.peer_name.is_some()
            || self.insecure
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
        for (flag, f) in [("--tls-cert", &self.tls_cert), ("--tls-key", &self.tls_key), ("--tls-ca", &self.tls_ca)] {
            if let Some(f) = f {
                v.extend([flag.into(), f.display().to_string()]);
            }
        }
        if let Some(n) = &self.peer_name {
            v.extend(["--peer-name".into(), n.clone()]);
        }
        if self.insecure {
            v.push("--insecure".into());
        }
        // (no --link: a child reads the run's table from the scenario it is given)
        if let Some(d) = &self.zenoh_domain {
            v.extend(["--zenoh-domain".into(), d.clone()]);
        }
        v.extend(["--peer-timeout".into(), self.peer_timeout.to_string()]);
        v
    }

    /// Refuses bad values before any process starts; warns once (here, not in the bridge
    /// child it starts) that --insecure is neither authenticated nor encrypted, and that Zenoh's
    /// tls link is not sound under two-way traffic.
    pub fn validate(&self) -> anyhow::Result<()> {
        self.check()?;
        if self.insecure {
            eprintln!(
                "swarm: WARNING --insecure: plain tcp is neither authenticated nor encrypted; anyone who reaches the endpoint can read every stream and drive the robots (docs/SECURITY.md)"
            );
        }
        if self.listen.iter().chain(&self.connect).any(|e| e.starts_with("tls/")) {
            eprintln!(
                "swarm: WARNING tls/: Zenoh 1.10's tls link reads and writes one TLS stream from two tasks at once (eclipse-zenoh/zenoh#2557); under load a lock-step split run over it stalls now and then (waits, fallbacks): use quic/HOST:PORT, with the same certificates (docs/SECURITY.md)"
            );
        }
        Ok(())
    }

    /// [`ZenohArgs::validate`] without the warning.
    pub fn check(&self) -> anyhow::Result<()> {
        if !(self.peer_timeout.is_finite() && self.peer_timeout >= 0.0) {
            bail!("--peer-timeout must be a number of seconds ≥ 0, got {}", self.peer_timeout);
        }
        self.options().validate()?;
        if let Some(f) = &self.link {
            link::load(f)?;
        }
        Ok(())
    }

    /// A split run's other half, these robots' agents, with the bridge child's Zenoh options.
    pub fn split_part(&self, robots: Vec<usize>) -> swarm_launch::remote::RemoteAgents {
        swarm_launch::remote::RemoteAgents {
            robots,
            bridge_args: self.to_args(),
            peer_timeout: Duration::from_secs_f64(self.peer_timeout),
        }
    }

    /// `--link FILE` replaces the scenario's `[link]` table (validated with the scenario).
    pub fn apply_link(&self, sc: &mut swarm_runtime::model::scenario::Scenario) -> anyhow::Result<()> {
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
    /// Write what the bridge did (counts, hop, clock offsets) to this JSON file at exit.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// A child of a split run's launcher (`world-host`: of `swarm run --remote-agents`;
    /// `agents-host`: of `swarm agents`): typed control frames with its launcher on stdin and
    /// stdout (`swarm_bridge::node`).
    #[arg(long, hide = true, value_enum, value_name = "ROLE")]
    pub child: Option<ChildRole>,
    /// The run's scenario: its `[link]` table applies unless --link is given.
    #[arg(long, hide = true)]
    pub scenario: Option<String>,
    /// The run's mode: in lockstep the receivers model the link's loss, so a lost sample is
    /// forwarded (and counted); otherwise it is not delivered.
    #[arg(long, hide = true)]
    pub mode: Option<String>,
    /// The run directory (a launcher child argument): the world host's bridge writes the
    /// peers' clocks to `clocks.json` there.
    #[arg(long, hide = true)]
    pub run_dir: Option<PathBuf>,
}

/// What a bridge child is in its split run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ChildRole {
    WorldHost,
    AgentsHost,
}

impl BridgeArgs {
    fn config(&self) -> anyhow::Result<BridgeConfig> {
        if self.child.is_some() {
            self.zenoh.check()?; // its launcher warned
        } else {
            self.zenoh.validate()?;
        }
        if self.child.is_some() && self.zenoh.peer_timeout <= 0.0 {
            bail!("a bridge of a split run must wait for its peer: --peer-timeout must be > 0");
        }
        let scenario = self.scenario.as_deref().map(swarm_runtime::model::scenario::Scenario::load).transpose()?;
        let link = match (&self.zenoh.link, &scenario) {
            (Some(f), _) => link::load(f)?,
            (None, Some(sc)) => sc.link.clone(),
            (None, None) => LinkSpec::default(),
        };
        // a bridge of a run: what its peer's run must agree on (with the link table it applies)
        let run = scenario.map(|sc| {
            let sc = swarm_runtime::model::scenario::Scenario { link: link.clone(), ..sc };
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
            role: match self.child {
                None => RunRole::Standalone,
                Some(ChildRole::WorldHost) => RunRole::WorldHost,
                Some(ChildRole::AgentsHost) => RunRole::AgentsHost,
            },
        })
    }
}

/// The bridge process: its loops are `swarm_bridge::node`'s.
pub fn run(a: BridgeArgs) -> anyhow::Result<()> {
    let stop = super::stop_flag()?;
    let cfg = a.config()?;
    let files = NodeFiles { report: a.report.clone(), run_dir: a.run_dir.clone() };
    let result = swarm_bridge::node::run(cfg, stop, &files);
    if a.child.is_none() {
        remove_files_if_idle(&a.domain);
    }
    Ok(result?)
}

/// A stand-alone bridge's domain files go when it was the last process of the domain (a
/// split run's launchers remove theirs; files of a domain others still use stay).
fn remove_files_if_idle(domain: &str) {
    use swarm_runtime::ipc;
    let idle = ipc::domain_config(domain).and_then(|c| ipc::domain_is_busy(&c)).is_ok_and(|busy| !busy);
    if idle {
        if let Err(e) = ipc::remove_domain_files(domain) {
            eprintln!("swarm bridge: cannot remove the files of domain `{domain}`: {e}");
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
        sc: &swarm_runtime::model::scenario::Scenario,
    ) -> anyhow::Result<Option<swarm_launch::remote::RemoteAgents>> {
        let Some(set) = &self.remote_agents else {
            if self.zenoh.any_network() {
                bail!("--listen, --connect, --zenoh-config, --link, --tls-*, --peer-name and --insecure belong to a split run: give --remote-agents ROBOTS too");
            }
            return Ok(None);
        };
        self.zenoh.validate()?;
        let robots = keys::parse_robots(set, sc.robots).map_err(|e| anyhow::anyhow!("--remote-agents: {e}"))?;
        Ok(Some(self.zenoh.split_part(robots)))
    }
}
