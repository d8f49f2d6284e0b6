//! Waiting for a service to appear (like `ros2 topic echo` before anything publishes): the
//! monitors start before the run and join it when it comes. The wait creates no node (a node in
//! a domain nobody runs in would be left there, and it looks like a run to nothing but itself):
//! it only looks at the domain's service files.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};
use iceoryx2::prelude::ServiceName;
use iceoryx2::service::ipc::Service as IpcService;
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2::service::Service as _;
use swarm_runtime::ipc;

/// How often the wait looks.
const POLL: Duration = Duration::from_millis(100);

/// Do the publish-subscribe service `service` and its event service exist in `domain` now?
pub fn service_exists(domain: &str, service: &str) -> anyhow::Result<bool> {
    let cfg = ipc::domain_config(domain)?;
    if !ipc::domain_root(domain).exists() {
        return Ok(false);
    }
    let name = ServiceName::new(service).map_err(|e| anyhow!("`{service}` is not a valid service name: {e:?}"))?;
    let exists = |p| {
        IpcService::does_exist(&name, &cfg, p).map_err(|e| anyhow!("looking for {service} in domain `{domain}`: {e:?}"))
    };
    // the creator makes the topic first, then its event service
    Ok(exists(MessagingPattern::PublishSubscribe)? && exists(MessagingPattern::Event)?)
}

/// Waits until `service` exists in `domain`: at most `timeout` (`None`: until the stop flag).
/// `Ok(true)` once it is there, `Ok(false)` if the stop flag ended the wait; an error naming the
/// service, the domain and what to do when the timeout passed. Says once on stderr (as `who`)
/// that it waits, if the service is not there at the first look.
pub fn wait_for_service(
    who: &str,
    domain: &str,
    service: &str,
    timeout: Option<Duration>,
    stop: &AtomicBool,
) -> anyhow::Result<bool> {
    let start = Instant::now();
    let mut said = false;
    loop {
        if service_exists(domain, service)? {
            return Ok(true);
        }
        if stop.load(Ordering::SeqCst) {
            return Ok(false);
        }
        if let Some(t) = timeout.filter(|t| start.elapsed() >= *t) {
            bail!(
                "no {service} in domain `{domain}` after {} s: start a run there (`swarm run --domain {domain}`), \
                 check the name with `swarm list --domain {domain}`, or wait longer with --timeout SECONDS",
                t.as_secs_f64()
            );
        }
        if !said {
            eprintln!("{who}: waiting for {service} in domain `{domain}` (no run there yet)");
            said = true;
        }
        std::thread::sleep(POLL);
    }
}

/// `--timeout SECONDS` as a duration: a finite number ≥ 0.
pub fn parse_timeout(s: &str) -> Result<Duration, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number of seconds (e.g. 10 or 0.5)"))?;
    Duration::try_from_secs_f64(v).map_err(|_| format!("`{s}`: the timeout must be a finite number of seconds ≥ 0"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeouts_are_seconds() {
        assert_eq!(parse_timeout("0.5").unwrap(), Duration::from_millis(500));
        assert_eq!(parse_timeout("3").unwrap(), Duration::from_secs(3));
        assert!(parse_timeout("-1").unwrap_err().contains("finite number of seconds"));
        assert!(parse_timeout("inf").is_err() && parse_timeout("soon").unwrap_err().contains("not a number"));
    }
}
