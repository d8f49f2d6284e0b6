//! A lab's certificates for mutual TLS between bridges (`swarm certs DIR --host NAME …`): one
//! CA (`ca.pem`, `ca.key`) and per host `NAME.pem` + `NAME.key`, each host certificate's common
//! name (and DNS name) `NAME`, for server and client use. Keys are written mode 0600, the
//! directory 0700. An existing CA in the directory is reused (so a host's certificate can be
//! renewed or a host added without touching the others) unless `new_ca`.

use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, CertifiedIssuer, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};

use crate::BridgeError;

/// What [`make`] wrote.
#[derive(Debug, Clone)]
pub struct Written {
    /// The CA's certificate and key; whether the CA was made now (else reused).
    pub ca: (PathBuf, PathBuf, bool),
    /// Per host: name, certificate, key.
    pub hosts: Vec<(String, PathBuf, PathBuf)>,
}

/// Longest validity, days.
pub const MAX_DAYS: u32 = 3650;

/// Checks a host name: 1..=64 of `[A-Za-z0-9._-]`, not starting with `-` or `.`; not `ca`.
pub fn check_name(name: &str) -> Result<(), BridgeError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with(['-', '.'])
        && name != "ca"
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(BridgeError::Invalid(format!(
            "host name `{name}`: write 1-64 letters, digits, `.`, `_` or `-` (not starting with `-` or `.`, not `ca`), e.g. --host world"
        )))
    }
}

fn err(what: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Invalid(format!("{what}: {e}"))
}

fn validity(p: &mut CertificateParams, days: u32) {
    let now = time::OffsetDateTime::now_utc();
    p.not_before = now - time::Duration::hours(1);
    p.not_after = now + time::Duration::days(days.into());
}

/// Writes `text` to `path` atomically (a new temporary file in the same directory, then
/// renamed over it); `secret`: mode 0600 from its creation, else 0644.
fn write(path: &Path, text: &str, secret: bool) -> Result<(), BridgeError> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mode = std::fs::Permissions::from_mode(if secret { 0o600 } else { 0o644 });
    let mut f = tempfile::Builder::new()
        .permissions(mode)
        .tempfile_in(dir)
        .map_err(|e| err(&format!("cannot write a temporary file in {}", dir.display()), e))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.as_file().sync_all())
        .map_err(|e| err(&format!("writing {}", f.path().display()), e))?;
    f.persist(path).map(drop).map_err(|e| err(&format!("cannot write {}", path.display()), e.error))
}

/// Makes (or reuses) the CA in `dir` and one certificate per host, valid `days`.
pub fn make(dir: &Path, hosts: &[String], days: u32, new_ca: bool) -> Result<Written, BridgeError> {
    if hosts.is_empty() {
        return Err(BridgeError::Invalid(
            "name the hosts: --host NAME (repeatable), e.g. --host world --host agents".into(),
        ));
    }
    if days == 0 || days > MAX_DAYS {
        return Err(BridgeError::Invalid(format!("--days must be 1-{MAX_DAYS}, got {days}")));
    }
    for h in hosts {
        check_name(h)?;
    }
    std::fs::create_dir_all(dir).map_err(|e| err(&format!("cannot create {}", dir.display()), e))?;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
        .map_err(|e| err(&format!("cannot restrict {}", dir.display()), e))?;
    let (ca_pem, ca_key) = (dir.join("ca.pem"), dir.join("ca.key"));
    let reuse = !new_ca && ca_pem.exists() && ca_key.exists();
    let read = |p: &Path| std::fs::read_to_string(p).map_err(|e| err(&format!("cannot read {}", p.display()), e));
    let issuer: Issuer<'static, KeyPair> = if reuse {
        let key = KeyPair::from_pem(&read(&ca_key)?).map_err(|e| err(&format!("{}", ca_key.display()), e))?;
        Issuer::from_ca_cert_pem(&read(&ca_pem)?, key).map_err(|e| err(&format!("{}", ca_pem.display()), e))?
    } else {
        let mut p = CertificateParams::default();
        p.distinguished_name.push(DnType::CommonName, "swarm lab CA");
        p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
        validity(&mut p, days);
        let key = KeyPair::generate().map_err(|e| err("generating the CA key", e))?;
        let key_pem = key.serialize_pem();
        let ca = CertifiedIssuer::self_signed(p, key).map_err(|e| err("signing the CA", e))?;
        write(&ca_key, &key_pem, true)?;
        write(&ca_pem, &ca.pem(), false)?;
        let key = KeyPair::from_pem(&key_pem).map_err(|e| err("the CA key", e))?;
        Issuer::from_ca_cert_pem(&ca.pem(), key).map_err(|e| err("the CA", e))?
    };
    let mut out = Written { ca: (ca_pem, ca_key, !reuse), hosts: Vec::new() };
    for h in hosts {
        let mut p = CertificateParams::new(vec![h.clone()]).map_err(|e| err(&format!("host {h}"), e))?;
        p.distinguished_name.push(DnType::CommonName, h.as_str());
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        p.use_authority_key_identifier_extension = true;
        validity(&mut p, days);
        let key = KeyPair::generate().map_err(|e| err(&format!("generating the key of {h}"), e))?;
        let cert = p.signed_by(&key, &issuer).map_err(|e| err(&format!("signing the certificate of {h}"), e))?;
        let (c, k) = (dir.join(format!("{h}.pem")), dir.join(format!("{h}.key")));
        write(&k, &key.serialize_pem(), true)?;
        write(&c, &cert.pem(), false)?;
        out.hosts.push((h.clone(), c, k));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ca_and_host_certificates_with_private_keys() {
        let dir = std::env::temp_dir().join(format!("swarm-certs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let w = make(&dir, &["world".into(), "agents".into()], 30, false).unwrap();
        assert!(w.ca.2, "a new CA");
        for (_, c, k) in &w.hosts {
            assert!(std::fs::read_to_string(c).unwrap().contains("BEGIN CERTIFICATE"));
            assert_eq!(std::fs::metadata(k).unwrap().permissions().mode() & 0o777, 0o600);
        }
        assert_eq!(std::fs::metadata(&w.ca.1).unwrap().permissions().mode() & 0o777, 0o600);
        let ca = std::fs::read(&w.ca.0).unwrap();
        // a second call reuses the CA: a renewed host certificate still chains to it
        let w2 = make(&dir, &["world".into()], 30, false).unwrap();
        assert!(!w2.ca.2);
        assert_eq!(std::fs::read(&w2.ca.0).unwrap(), ca);
        assert!(make(&dir, &["-x".into()], 30, false).unwrap_err().to_string().contains("host name `-x`"));
        assert!(make(&dir, &[], 30, false).unwrap_err().to_string().contains("--host NAME"));
        assert!(make(&dir, &["a".into()], 0, false).unwrap_err().to_string().contains("--days"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
