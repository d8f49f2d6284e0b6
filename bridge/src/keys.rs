//! Which services a bridge forwards and their Zenoh key expressions: `swarm/<domain>/<service>`
//! with the service name less its leading `swarm/` (`swarm/<domain>/robot/3/command`,
//! `swarm/<domain>/world/truth`), beside the bridge's own keys under `swarm/<domain>/@bridge/`
//! (hello, clock) and `swarm/<domain>/@run/` (start and stop of a split run).

use swarm_runtime::ipc::{self, RobotTopic};
use swarm_runtime::wire::msg::MAX_ROBOTS;

use crate::BridgeError;

/// One forwarded service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Service {
    /// `swarm/world/truth`.
    Truth,
    /// `swarm/robot/{i}/{topic}`.
    Robot(RobotTopic, usize),
}

impl Service {
    /// The iceoryx2 service name.
    pub fn name(self) -> String {
        match self {
            Service::Truth => ipc::TRUTH_SERVICE.to_string(),
            Service::Robot(t, i) => ipc::services::robot_service_str(t, i),
        }
    }

    /// The Zenoh key expression in `domain`.
    pub fn key(self, domain: &str) -> String {
        let name = self.name();
        format!("swarm/{domain}/{}", name.strip_prefix("swarm/").unwrap_or(&name))
    }
}

/// Key of the hello queryable of the bridge `zid` in `domain`.
pub fn hello_key(domain: &str, zid: &str) -> String {
    format!("swarm/{domain}/@bridge/{zid}")
}

/// Selector that reaches every bridge's hello queryable in `domain`.
pub fn hello_selector(domain: &str) -> String {
    format!("swarm/{domain}/@bridge/*")
}

/// Key of the run's start and stop messages in `domain`.
pub fn run_key(domain: &str) -> String {
    format!("swarm/{domain}/@run")
}

/// Robot indices: `3`, `0-4`, `0,2,5-7`, each below `robots` (the scenario's count, or
/// [`MAX_ROBOTS`]).
pub fn parse_robots(s: &str, robots: usize) -> Result<Vec<usize>, BridgeError> {
    let bad = |why: String| BridgeError::Invalid(format!("robots `{s}`: {why} (write e.g. `3`, `0-4` or `0,2,5-7`)"));
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim) {
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (a, b),
            None => (part, part),
        };
        let num = |x: &str| x.trim().parse::<usize>().map_err(|_| bad(format!("`{part}` is not an index or range")));
        let (a, b) = (num(a)?, num(b)?);
        if a > b {
            return Err(bad(format!("`{part}` runs backwards")));
        }
        if b >= robots.min(MAX_ROBOTS) {
            return Err(bad(format!("robot {b} is out of range (0..{})", robots.min(MAX_ROBOTS))));
        }
        out.extend(a..=b);
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// Services from a list like `truth`, `command:0-4`, `odometry:2`, `neighbors:0,3`.
pub fn parse_services(specs: &[String], robots: usize) -> Result<Vec<Service>, BridgeError> {
    let mut out = Vec::new();
    for spec in specs.iter().flat_map(|s| s.split(';')).map(str::trim).filter(|s| !s.is_empty()) {
        if spec == "truth" {
            out.push(Service::Truth);
            continue;
        }
        let (topic, set) = spec.split_once(':').ok_or_else(|| {
            BridgeError::Invalid(format!("service `{spec}`: write `truth` or STREAM:ROBOTS, e.g. `command:0-4`"))
        })?;
        let topic = match topic.trim() {
            "odometry" => RobotTopic::Odometry,
            "neighbors" => RobotTopic::Neighbors,
            "command" => RobotTopic::Command,
            t => {
                return Err(BridgeError::Invalid(format!(
                    "service `{spec}`: unknown stream `{t}` (odometry, neighbors, command or truth)"
                )))
            }
        };
        out.extend(parse_robots(set, robots)?.into_iter().map(|i| Service::Robot(topic, i)));
    }
    let mut seen = std::collections::HashSet::new();
    out.retain(|s| seen.insert(*s));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_carry_domain_and_service() {
        assert_eq!(Service::Robot(RobotTopic::Command, 3).key("d1"), "swarm/d1/robot/3/command");
        assert_eq!(Service::Truth.key("swarm"), "swarm/swarm/world/truth");
        assert_eq!(hello_key("d", "abc"), "swarm/d/@bridge/abc");
    }

    #[test]
    fn robot_sets_parse_and_refuse_bad_ones() {
        assert_eq!(parse_robots("0-2,5", 10).unwrap(), vec![0, 1, 2, 5]);
        for bad in ["", "x", "3-1", "10", "0-10"] {
            let e = parse_robots(bad, 10).unwrap_err().to_string();
            assert!(e.contains(&format!("robots `{bad}`")), "{e}");
        }
    }

    #[test]
    fn service_lists_parse() {
        let v = parse_services(&["truth;command:0-1".into(), "odometry:1".into()], 4).unwrap();
        assert_eq!(
            v,
            vec![
                Service::Truth,
                Service::Robot(RobotTopic::Command, 0),
                Service::Robot(RobotTopic::Command, 1),
                Service::Robot(RobotTopic::Odometry, 1)
            ]
        );
        let e = parse_services(&["speed:0".into()], 4).unwrap_err().to_string();
        assert!(e.contains("unknown stream `speed`"), "{e}");
    }
}
