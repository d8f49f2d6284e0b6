//! `swarm certs DIR --host NAME …`: a lab CA and one certificate and key per host for the
//! bridges' mutual TLS (`swarm_bridge::certs`; docs/SECURITY.md).

use std::path::PathBuf;

use clap::Args;

#[derive(Args)]
pub struct CertsArgs {
    /// Directory to write into (created mode 0700): ca.pem, ca.key, NAME.pem, NAME.key.
    pub dir: PathBuf,
    /// A host to make a certificate for (its common name; the bridges' --peer-name), repeatable.
    #[arg(long = "host", value_name = "NAME", required = true)]
    pub hosts: Vec<String>,
    /// Validity of new certificates, days.
    #[arg(long, default_value_t = 365)]
    pub days: u32,
    /// Make a new CA even if DIR has one (every host then needs a new certificate).
    #[arg(long)]
    pub new_ca: bool,
}

pub fn run(a: CertsArgs) -> anyhow::Result<()> {
    let w = swarm_bridge::certs::make(&a.dir, &a.hosts, a.days, a.new_ca)?;
    let (ca, ca_key, made) = &w.ca;
    println!("{} CA {} (its key {}, mode 0600)", if *made { "made" } else { "reused" }, ca.display(), ca_key.display());
    for (h, c, k) in &w.hosts {
        println!("host {h}: --tls-cert {} --tls-key {} --tls-ca {}", c.display(), k.display(), ca.display());
    }
    println!(
        "Keys are secrets (mode 0600): copy each host's NAME.pem, NAME.key and ca.pem to that host only; keep ca.key off the hosts \
         (it signs new certificates). Renew a host: run again with --host NAME (the CA is reused). Rotate the CA: --new-ca, then \
         give every host its new files. Valid {} days.",
        a.days
    );
    Ok(())
}
