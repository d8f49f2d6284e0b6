//! Who a bridge talks to and how (docs/SECURITY.md): which endpoints it accepts, the TLS files
//! it hands Zenoh, and the access-control rules that let its peer (and nobody else) put, read
//! and query exactly the bridge's keys.
//!
//! * `tls/` endpoints are mutual TLS: both sides present a certificate signed by the lab CA
//!   (`swarm certs`); refused without a certificate, key and CA (flags or `--zenoh-config`).
//! * A plain `tcp/` endpoint must be on a loopback address unless `--insecure` is given.
//! * Zenoh's access control is on whenever the bridge has an endpoint: default deny; the peer
//!   (by certificate common name with `--peer-name`, else any link of the bridge's protocols)
//!   may put only on the keys this bridge imports and `@run`, receive only the keys it exports
//!   and `@run`, and query or answer only the bridges' hellos.

use std::net::IpAddr;
use std::path::PathBuf;

use crate::BridgeError;

/// The TLS files of a bridge (PEM).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TlsFiles {
    /// This host's certificate (signed by the CA).
    pub cert: Option<PathBuf>,
    /// Its private key (mode 0600).
    pub key: Option<PathBuf>,
    /// The lab CA's certificate: the peer's certificate must be signed by it.
    pub ca: Option<PathBuf>,
}

impl TlsFiles {
    /// Any of the three given.
    pub fn any(&self) -> bool {
        self.cert.is_some() || self.key.is_some() || self.ca.is_some()
    }

    /// Refuses one or two of the three, and files that cannot be read.
    pub fn check(&self) -> Result<(), BridgeError> {
        if !self.any() {
            return Ok(());
        }
        let files = [("--tls-cert", &self.cert), ("--tls-key", &self.key), ("--tls-ca", &self.ca)];
        if let Some((flag, _)) = files.iter().find(|(_, f)| f.is_none()) {
            return Err(BridgeError::Invalid(format!(
                "TLS needs a certificate, a key and a CA: {flag} FILE is missing (make them with `swarm certs DIR --host NAME`)"
            )));
        }
        for (flag, f) in files {
            let f = f.as_ref().expect("checked above");
            std::fs::metadata(f).map_err(|e| {
                BridgeError::Invalid(format!(
                    "{flag} {}: {e} (make the files with `swarm certs DIR --host NAME`)",
                    f.display()
                ))
            })?;
        }
        Ok(())
    }
}

/// An endpoint's protocol and host (`tcp/10.0.0.1:7447#iface=x` → ("tcp", "10.0.0.1")).
pub(crate) fn split_endpoint(ep: &str) -> Option<(&str, &str)> {
    let (proto, addr) = ep.split_once('/')?;
    let addr = addr.split(['#', '?']).next().unwrap_or(addr);
    let (host, _) = addr.rsplit_once(':')?;
    Some((proto, host))
}

/// Is `host` (an endpoint's host part) a loopback address?
pub fn is_loopback(host: &str) -> bool {
    let h = host.trim_start_matches('[').trim_end_matches(']');
    h.eq_ignore_ascii_case("localhost") || h.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// The policy on one endpoint (its form already checked): `tls` needs the TLS files (given as
/// flags, or in the Zenoh configuration: `have_tls`), `tcp` a loopback host unless `insecure`.
pub(crate) fn check_endpoint_policy(ep: &str, have_tls: bool, insecure: bool) -> Result<(), BridgeError> {
    let Some((proto, host)) = split_endpoint(ep) else { return Ok(()) };
    match proto {
        "tls" | "quic" if !have_tls => Err(BridgeError::Invalid(format!(
            "endpoint `{ep}`: {proto} needs a certificate, a key and a CA: give --tls-cert FILE --tls-key FILE --tls-ca FILE (make them with `swarm certs DIR --host NAME`) or set transport/link/tls in --zenoh-config"
        ))),
        "tcp" if !is_loopback(host) && !insecure => Err(BridgeError::Invalid(format!(
            "endpoint `{ep}`: plain tcp off this host is neither authenticated nor encrypted (anyone on the network can read every stream and drive the robots): use quic/{} with --tls-cert/--tls-key/--tls-ca (`swarm certs`), or give --insecure on a network you trust",
            ep.split_once('/').map_or(ep, |p| p.1)
        ))),
        _ => Ok(()),
    }
}

/// Is `ep` an endpoint of a TLS-secured link (`quic/` or `tls/`: mutual TLS, the same files)?
pub(crate) fn is_tls(ep: &str) -> bool {
    ep.starts_with("tls/") || ep.starts_with("quic/")
}

/// Every string in a JSON value (endpoints may be a list or a mode-dependent object of lists).
pub(crate) fn strings(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| strings(x, out)),
        _ => {}
    }
}

/// A configuration value as JSON (`Null` if unset).
pub(crate) fn get(cfg: &zenoh::Config, key: &str) -> serde_json::Value {
    cfg.get_json(key).ok().and_then(|s| serde_json::from_str(&s).ok()).unwrap_or(serde_json::Value::Null)
}

/// Are the TLS files there (root CA and this side's certificate and key, file or base64)?
pub(crate) fn has_tls(cfg: &zenoh::Config, listen: bool, connect: bool) -> bool {
    let set = |k: &str| {
        !get(cfg, &format!("transport/link/tls/{k}")).is_null()
            || !get(cfg, &format!("transport/link/tls/{k}_base64")).is_null()
    };
    set("root_ca_certificate")
        && (!listen || (set("listen_private_key") && set("listen_certificate")))
        && (!connect || (set("connect_private_key") && set("connect_certificate")))
}

/// Who the peer is, for the access-control subject.
#[derive(Debug, Clone)]
pub(crate) enum PeerSubject {
    /// The peer's certificate common name (mutual TLS).
    CommonName(String),
    /// Any peer on a link of these protocols.
    Links(Vec<String>),
}

/// The keys the peer may touch and how.
pub(crate) struct AclKeys {
    /// Keys the peer may put to us (what we import, and `@run`).
    pub ingress_put: Vec<String>,
    /// Keys we may put to the peer (what we export, and `@run`).
    pub egress_put: Vec<String>,
    /// Keys either side may declare subscribers and queryables on, query and reply on.
    pub declare: Vec<String>,
}

/// The `access_control` section: default deny; the peer subject may do what `keys` says.
pub(crate) fn acl_json(keys: &AclKeys, subject: &PeerSubject) -> serde_json::Value {
    use serde_json::json;
    let subject = match subject {
        PeerSubject::CommonName(cn) => json!({ "id": "peer", "cert_common_names": [cn] }),
        PeerSubject::Links(l) => json!({ "id": "peer", "link_protocols": l }),
    };
    let rule = |id: &str, keys: &[String], messages: &[&str], flows: &[&str]| json!({ "id": id, "key_exprs": keys, "messages": messages, "flows": flows, "permission": "allow" });
    let mut rules = vec![rule(
        "declare",
        &keys.declare,
        &["declare_subscriber", "declare_queryable", "query", "reply"],
        &["ingress", "egress"],
    )];
    let mut ids = vec!["declare"];
    if !keys.ingress_put.is_empty() {
        rules.push(rule("in", &keys.ingress_put, &["put"], &["ingress"]));
        ids.push("in");
    }
    if !keys.egress_put.is_empty() {
        rules.push(rule("out", &keys.egress_put, &["put"], &["egress"]));
        ids.push("out");
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [subject],
        "policies": [{ "id": "peer", "rules": ids, "subjects": ["peer"] }],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_is_told_from_the_network() {
        for h in ["127.0.0.1", "127.1.2.3", "[::1]", "localhost", "::1"] {
            assert!(is_loopback(h), "{h}");
        }
        for h in ["0.0.0.0", "[::]", "10.0.0.1", "lab-host", "[fe80::1]"] {
            assert!(!is_loopback(h), "{h}");
        }
    }

    #[test]
    fn plain_tcp_off_the_host_and_tls_without_files_are_refused_with_the_fix() {
        assert!(check_endpoint_policy("tcp/127.0.0.1:7447", false, false).is_ok());
        let e = check_endpoint_policy("tcp/10.0.0.1:7447", false, false).unwrap_err().to_string();
        assert!(e.contains("use quic/10.0.0.1:7447") && e.contains("--insecure"), "{e}");
        assert!(check_endpoint_policy("tcp/10.0.0.1:7447", false, true).is_ok());
        let e = check_endpoint_policy("tls/10.0.0.1:7447", false, true).unwrap_err().to_string();
        assert!(e.contains("--tls-cert FILE --tls-key FILE --tls-ca FILE") && e.contains("swarm certs"), "{e}");
        assert!(check_endpoint_policy("tls/10.0.0.1:7447", true, false).is_ok());
        let e = check_endpoint_policy("quic/10.0.0.1:7447", false, true).unwrap_err().to_string();
        assert!(e.contains("quic needs a certificate") && e.contains("--tls-ca FILE"), "{e}");
        assert!(check_endpoint_policy("quic/10.0.0.1:7447", true, false).is_ok());
    }

    #[test]
    fn one_tls_file_alone_is_refused_by_flag() {
        let t = TlsFiles { cert: Some("c.pem".into()), ..Default::default() };
        let e = t.check().unwrap_err().to_string();
        assert!(e.contains("--tls-key FILE is missing"), "{e}");
        assert!(TlsFiles::default().check().is_ok());
    }

    #[test]
    fn the_acl_is_default_deny_and_zenoh_takes_it() {
        let keys = AclKeys {
            ingress_put: vec!["swarm/d/robot/0/command".into(), "swarm/d/@run".into()],
            egress_put: vec!["swarm/d/robot/0/odometry".into()],
            declare: vec!["swarm/d/**".into(), "swarm/d/@run".into(), "swarm/d/@bridge/*".into()],
        };
        let v = acl_json(&keys, &PeerSubject::CommonName("agents".into()));
        assert_eq!(v["default_permission"], "deny");
        let mut cfg = zenoh::Config::default();
        cfg.insert_json5("access_control", &v.to_string()).expect("zenoh takes the section");
        assert_eq!(get(&cfg, "access_control/subjects")[0]["cert_common_names"][0], "agents");
    }
}
