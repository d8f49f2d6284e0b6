//! What a bridge is told: its domain, its Zenoh session (mode, endpoints or a JSON5 file) and
//! the services it forwards each way; and the Zenoh configuration built from it.

use std::path::PathBuf;
use std::time::Duration;

use crate::keys::Service;
use crate::link::{self, LinkSpec};
use crate::BridgeError;

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ZenohMode {
    /// Talks to other peers directly (no router needed).
    #[default]
    Peer,
    /// Talks through a router (or a peer listening for clients).
    Client,
}

impl ZenohMode {
    /// As Zenoh spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
        }
    }
}

/// The Zenoh side of a bridge.
#[derive(Debug, Clone, Default)]
pub struct ZenohOptions {
    pub mode: ZenohMode,
    /// Endpoints to listen on (`tcp/127.0.0.1:7447`).
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file (the options above then override its keys).
    pub config_file: Option<PathBuf>,
}

impl ZenohOptions {
    /// The endpoints, for messages.
    pub fn describe(&self) -> String {
        let mut v = Vec::new();
        if !self.listen.is_empty() {
            v.push(format!("listen {}", self.listen.join(", ")));
        }
        if !self.connect.is_empty() {
            v.push(format!("connect {}", self.connect.join(", ")));
        }
        if let Some(f) = &self.config_file {
            v.push(format!("config {}", f.display()));
        }
        if v.is_empty() {
            "no endpoints".into()
        } else {
            v.join("; ")
        }
    }

    /// Checks each endpoint's form (`proto/address:port`, tcp only in this build).
    pub fn validate(&self) -> Result<(), BridgeError> {
        for ep in self.listen.iter().chain(&self.connect) {
            check_endpoint(ep)?;
        }
        if self.listen.is_empty() && self.connect.is_empty() && self.config_file.is_none() {
            return Err(BridgeError::Invalid(
                "a bridge needs --listen or --connect endpoints (e.g. tcp/127.0.0.1:7447) or --zenoh-config FILE"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The Zenoh configuration: the file (if any), then mode, endpoints, no multicast scouting.
    pub fn to_config(&self) -> Result<zenoh::Config, BridgeError> {
        self.validate()?;
        let mut cfg = match &self.config_file {
            Some(f) => zenoh::Config::from_file(f).map_err(|e| BridgeError::Config(format!("{}: {e}", f.display())))?,
            None => zenoh::Config::default(),
        };
        let set = |cfg: &mut zenoh::Config, key: &str, v: String| {
            cfg.insert_json5(key, &v).map_err(|e| BridgeError::Config(format!("{key} = {v}: {e}")))
        };
        let list = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
        if self.config_file.is_none() || !self.listen.is_empty() || !self.connect.is_empty() {
            set(&mut cfg, "mode", format!("\"{}\"", self.mode.as_str()))?;
            set(&mut cfg, "scouting/multicast/enabled", "false".into())?;
        }
        if !self.listen.is_empty() {
            set(&mut cfg, "listen/endpoints", list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut cfg, "connect/endpoints", list(&self.connect))?;
        }
        Ok(cfg)
    }
}

fn check_endpoint(ep: &str) -> Result<(), BridgeError> {
    let bad = |why: &str| {
        BridgeError::Invalid(format!("endpoint `{ep}`: {why} (write e.g. tcp/127.0.0.1:7447 or tcp/[::1]:7447)"))
    };
    let (proto, addr) = ep.split_once('/').ok_or_else(|| bad("no protocol"))?;
    if proto != "tcp" {
        return Err(bad(&format!("protocol `{proto}` is not built in (this bridge speaks tcp)")));
    }
    let addr = addr.split('#').next().unwrap_or(addr);
    let (host, port) = addr.rsplit_once(':').ok_or_else(|| bad("no port"))?;
    port.parse::<u16>().map_err(|_| bad(&format!("port `{port}` is not a number 0-65535")))?;
    if host.is_empty() {
        return Err(bad("no host"));
    }
    Ok(())
}

/// What a bridge is in a run: its process loop ([`crate::node`]) and what it refuses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum RunRole {
    /// `swarm bridge` on its own: forwards until stopped.
    #[default]
    Standalone,
    /// The child of `swarm run --remote-agents`: hands the launcher's start, stop and agents'
    /// deaths to the peers and the agents host's news to the launcher.
    WorldHost,
    /// The child of `swarm agents`: hands the world host's start and end to its launcher and
    /// its agents' deaths to the world host; refuses a world host whose run already started.
    AgentsHost,
}

/// Everything a bridge needs.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// iceoryx2 domain of this host.
    pub domain: String,
    /// The second element of every key expression (the split run's name; the iceoryx2 domain
    /// unless told otherwise, so two hosts with different local domains can still meet).
    pub key_domain: String,
    pub zenoh: ZenohOptions,
    /// Local services forwarded to Zenoh.
    pub export: Vec<Service>,
    /// Services taken from Zenoh and published locally.
    pub import: Vec<Service>,
    /// How long to wait for a peer bridge at connect.
    pub peer_timeout: Duration,
    /// Injected link faults on the exported services (the scenario's `[link]`).
    pub link: LinkSpec,
    /// Lock-step: the receivers model the link's loss (a lost sample is forwarded, counted as
    /// lost); realtime: a lost sample is not delivered.
    pub modelled_loss: bool,
    /// A bridge of a split run: the run's scenario fingerprint, compared with the peer's at
    /// connect (`swarm_runtime::model::scenario::Scenario::fingerprint`).
    pub run: Option<String>,
    /// What the bridge is in a run.
    pub role: RunRole,
}

impl BridgeConfig {
    /// Refuses a service forwarded both ways, and an empty bridge.
    pub fn validate(&self) -> Result<(), BridgeError> {
        swarm_runtime::ipc::validate_domain(&self.domain).map_err(|e| BridgeError::Invalid(e.to_string()))?;
        swarm_runtime::ipc::validate_domain(&self.key_domain)
            .map_err(|e| BridgeError::Invalid(format!("Zenoh domain: {e}")))?;
        self.zenoh.validate()?;
        link::validate(&self.link)?;
        if let Some(s) = self.export.iter().find(|s| self.import.contains(s)) {
            return Err(BridgeError::Invalid(format!(
                "`{}` is both exported and imported: a service flows one way (its publisher is on one host)",
                s.name()
            )));
        }
        if self.export.is_empty() && self.import.is_empty() {
            return Err(BridgeError::Invalid("the bridge forwards nothing: give --export and/or --import".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_by_name() {
        for (ep, why) in [
            ("127.0.0.1:7447", "no protocol"),
            ("udp/127.0.0.1:7447", "protocol `udp`"),
            ("tcp/127.0.0.1", "no port"),
            ("tcp/127.0.0.1:99999", "port `99999`"),
            ("tcp/:7447", "no host"),
        ] {
            let o = ZenohOptions { connect: vec![ep.into()], ..Default::default() };
            let e = o.validate().unwrap_err().to_string();
            assert!(e.contains(&format!("endpoint `{ep}`")) && e.contains(why), "{e}");
        }
        let o = ZenohOptions { listen: vec!["tcp/127.0.0.1:7447".into()], ..Default::default() };
        assert!(o.to_config().is_ok());
        assert!(ZenohOptions::default().validate().unwrap_err().to_string().contains("--listen or --connect"));
    }
}
