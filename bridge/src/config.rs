//! What a bridge is told: its domain, its Zenoh session (mode, endpoints or a JSON5 file) and
//! the services it forwards each way; and the Zenoh configuration built from it.

use std::path::PathBuf;
use std::time::Duration;

use crate::keys::Service;
use crate::link::{self, LinkSpec};
use crate::trust::{self, AclKeys, PeerSubject, TlsFiles};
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
    /// Certificate, key and CA for mutual TLS (`tls/` endpoints).
    pub tls: TlsFiles,
    /// The peer's certificate common name: with mutual TLS, only that peer may connect to the
    /// bridge's keys (Zenoh access control).
    pub peer_name: Option<String>,
    /// Accept plain `tcp/` endpoints off this host (not authenticated, not encrypted).
    pub insecure: bool,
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

    /// Checks each endpoint's form and the trust policy ([`crate::trust`]): the Zenoh
    /// configuration is built (the file read) and thrown away.
    pub fn validate(&self) -> Result<(), BridgeError> {
        self.to_config().map(drop)
    }

    /// The Zenoh configuration: the file (if any), then mode, endpoints (none to listen on
    /// unless asked), no scouting (multicast or gossip), the TLS files with mutual TLS; every
    /// endpoint checked against the trust policy.
    pub fn to_config(&self) -> Result<zenoh::Config, BridgeError> {
        for ep in self.listen.iter().chain(&self.connect) {
            check_endpoint(ep)?;
        }
        if self.listen.is_empty() && self.connect.is_empty() && self.config_file.is_none() {
            return Err(BridgeError::Invalid(
                "a bridge needs --listen or --connect endpoints (e.g. tcp/127.0.0.1:7447 or quic/HOST:7447) or --zenoh-config FILE"
                    .into(),
            ));
        }
        self.tls.check()?;
        if let Some(n) = &self.peer_name {
            if n.is_empty() || !self.tls.any() {
                return Err(BridgeError::Invalid(
                    "--peer-name NAME names the peer's certificate: give a non-empty name and --tls-cert/--tls-key/--tls-ca"
                        .into(),
                ));
            }
        }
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
        }
        set(&mut cfg, "scouting/multicast/enabled", "false".into())?;
        set(&mut cfg, "scouting/gossip/enabled", "false".into())?;
        let default = zenoh::Config::default();
        if !self.listen.is_empty() {
            set(&mut cfg, "listen/endpoints", list(&self.listen))?;
        } else if trust::get(&cfg, "listen/endpoints") == trust::get(&default, "listen/endpoints") {
            // a peer told nothing would listen on tcp/[::]:0, every interface
            set(&mut cfg, "listen/endpoints", "[]".into())?;
        }
        if !self.connect.is_empty() {
            set(&mut cfg, "connect/endpoints", list(&self.connect))?;
        }
        let path = |p: &Option<PathBuf>| {
            serde_json::to_string(&p.as_ref().expect("checked").display().to_string()).expect("a string")
        };
        if self.tls.any() {
            let tls = "transport/link/tls";
            set(&mut cfg, &format!("{tls}/root_ca_certificate"), path(&self.tls.ca))?;
            for side in ["listen", "connect"] {
                set(&mut cfg, &format!("{tls}/{side}_certificate"), path(&self.tls.cert))?;
                set(&mut cfg, &format!("{tls}/{side}_private_key"), path(&self.tls.key))?;
            }
            // the peer's name is checked by its certificate's common name (access control),
            // not by the address it is reached at
            set(&mut cfg, &format!("{tls}/verify_name_on_connect"), "false".into())?;
        }
        let (mut listen, mut connect) = (Vec::new(), Vec::new());
        trust::strings(&trust::get(&cfg, "listen/endpoints"), &mut listen);
        trust::strings(&trust::get(&cfg, "connect/endpoints"), &mut connect);
        if listen.iter().chain(&connect).any(|e| trust::is_tls(e)) {
            set(&mut cfg, "transport/link/tls/enable_mtls", "true".into())?;
        }
        let lt = listen.iter().any(|e| trust::is_tls(e));
        let ct = connect.iter().any(|e| trust::is_tls(e));
        let have_tls = trust::has_tls(&cfg, lt, ct);
        for ep in listen.iter().chain(&connect) {
            trust::check_endpoint_policy(ep, have_tls, self.insecure)?;
        }
        Ok(cfg)
    }

    /// The protocols of the configuration's endpoints (`tcp`, `tls`).
    pub(crate) fn protocols(cfg: &zenoh::Config) -> Vec<String> {
        let mut eps = Vec::new();
        trust::strings(&trust::get(cfg, "listen/endpoints"), &mut eps);
        trust::strings(&trust::get(cfg, "connect/endpoints"), &mut eps);
        let mut p: Vec<String> = eps.iter().filter_map(|e| e.split_once('/').map(|p| p.0.to_string())).collect();
        p.sort();
        p.dedup();
        p
    }
}

fn check_endpoint(ep: &str) -> Result<(), BridgeError> {
    let bad = |why: &str| {
        BridgeError::Invalid(format!("endpoint `{ep}`: {why} (write e.g. tcp/127.0.0.1:7447 or quic/10.0.0.1:7447)"))
    };
    let (proto, addr) = ep.split_once('/').ok_or_else(|| bad("no protocol"))?;
    if !["tcp", "tls", "quic"].contains(&proto) {
        return Err(bad(&format!("protocol `{proto}` is not built in (this bridge speaks tcp, quic and tls)")));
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
    /// The Zenoh configuration ([`ZenohOptions::to_config`]) with access control: default
    /// deny, the peer may put only what this bridge imports, receive only what it exports
    /// (and both the run's `@run` and the hellos) — unless the configuration file has its own
    /// `access_control` enabled.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, BridgeError> {
        let mut cfg = self.zenoh.to_config()?;
        if trust::get(&cfg, "access_control/enabled") == serde_json::Value::Bool(true) {
            return Ok(cfg);
        }
        let d = &self.key_domain;
        let run = crate::keys::run_key(d);
        let hello = crate::keys::hello_selector(d);
        let keys = |s: &[Service]| s.iter().map(|s| s.key(d)).chain([run.clone()]).collect::<Vec<_>>();
        let acl = AclKeys {
            ingress_put: keys(&self.import),
            egress_put: keys(&self.export),
            declare: self.import.iter().chain(&self.export).map(|s| s.key(d)).chain([run.clone(), hello]).collect(),
        };
        let subject = match &self.zenoh.peer_name {
            Some(cn) => PeerSubject::CommonName(cn.clone()),
            None => PeerSubject::Links(ZenohOptions::protocols(&cfg)),
        };
        if matches!(&subject, PeerSubject::Links(l) if l.is_empty()) {
            return Ok(cfg);
        }
        let json = trust::acl_json(&acl, &subject).to_string();
        cfg.insert_json5("access_control", &json).map_err(|e| BridgeError::Config(format!("access_control: {e}")))?;
        Ok(cfg)
    }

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
            ("tcp/10.1.2.3:7447", "plain tcp off this host"),
            ("tls/10.1.2.3:7447", "tls needs a certificate"),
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
