//! Where each per-robot stream comes from (`[[streams]]`, `--external STREAM:ROBOTS`).

use super::*;

/// Where one per-robot stream comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// The simulation publishes it (world: odometry, relative_sensor: neighbours, robot_agent:
    /// command).
    #[default]
    Sim,
    /// An outside program publishes it (a real sensor driver, a HIL test, a controller of your
    /// own); the simulated publisher stands aside for that robot and the launcher waits for the
    /// outside one at start.
    External,
}

impl Source {
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Sim => "sim",
            Source::External => "external",
        }
    }
}

/// One `[[streams]]` entry: the sources of robot `robot`'s streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamSpec {
    /// Robot index (0-based, < robots).
    pub robot: usize,
    /// `swarm/robot/{i}/odometry`: the world (`sim`) or an outside odometry.
    #[serde(default)]
    pub odometry: Source,
    /// `swarm/robot/{i}/neighbors`: the relative_sensor (`sim`) or an outside sensor.
    #[serde(default)]
    pub neighbors: Source,
    /// `swarm/robot/{i}/command`: robot_agent i (`sim`) or an outside controller (the launcher
    /// then starts no robot_agent for robot i).
    #[serde(default)]
    pub command: Source,
}

impl StreamSpec {
    pub(super) fn get(&self, topic: RobotTopic) -> Source {
        match topic {
            RobotTopic::Odometry => self.odometry,
            RobotTopic::Neighbors => self.neighbors,
            RobotTopic::Command => self.command,
        }
    }

    pub(super) fn set(&mut self, topic: RobotTopic, source: Source) {
        match topic {
            RobotTopic::Odometry => self.odometry = source,
            RobotTopic::Neighbors => self.neighbors = source,
            RobotTopic::Command => self.command = source,
        }
    }
}

/// Which robots an `--external STREAM:ROBOTS` override names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RobotSet {
    /// Every robot of the scenario.
    All,
    /// These robot indices.
    List(Vec<usize>),
}

/// One `--external STREAM:ROBOTS` override: make `stream` of those robots external.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExternalOverride {
    pub stream: RobotTopic,
    pub robots: RobotSet,
}

/// What `--external STREAM:ROBOTS` expects (part of every [`ExternalOverrideError`]).
const EXTERNAL_USAGE: &str = "expected STREAM:ROBOTS with STREAM = odometry, neighbors or command and ROBOTS = all, an index, a list (0,2) or a range (1-3), e.g. neighbors:0";

/// An `--external` value that does not parse; `spec` is the whole value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExternalOverrideError {
    /// No `:` between stream and robots.
    #[error("`{spec}`: {}", EXTERNAL_USAGE)]
    Malformed { spec: String },
    /// The stream is not odometry, neighbors or command.
    #[error("`{spec}`: unknown stream `{stream}` ({})", EXTERNAL_USAGE)]
    UnknownStream { spec: String, stream: String },
    /// One part of the robot list is neither an index nor a range `a-b` with a ≤ b.
    #[error("`{spec}`: `{part}` is not a robot index or range ({})", EXTERNAL_USAGE)]
    BadRobots { spec: String, part: String },
    /// A robot index no run can have (≥ `MAX_ROBOTS`).
    #[error("`{spec}`: robot {robot} does not exist: a run has at most {} robots (0..{})", crate::wire::msg::MAX_ROBOTS, crate::wire::msg::MAX_ROBOTS - 1)]
    RobotOutOfRange { spec: String, robot: usize },
}

/// `robot` if a run can have it (so a range never allocates more than `MAX_ROBOTS` entries).
fn in_range(spec: &str, robot: usize) -> Result<usize, ExternalOverrideError> {
    if robot >= crate::wire::msg::MAX_ROBOTS {
        return Err(ExternalOverrideError::RobotOutOfRange { spec: spec.to_string(), robot });
    }
    Ok(robot)
}

impl std::str::FromStr for ExternalOverride {
    type Err = ExternalOverrideError;
    /// `odometry:0`, `neighbors:0,2,5`, `neighbors:1-3`, `command:all`.
    fn from_str(s: &str) -> Result<Self, ExternalOverrideError> {
        let (stream, robots) =
            s.split_once(':').ok_or_else(|| ExternalOverrideError::Malformed { spec: s.to_string() })?;
        let stream = match stream {
            "odometry" => RobotTopic::Odometry,
            "neighbors" => RobotTopic::Neighbors,
            "command" => RobotTopic::Command,
            other => {
                return Err(ExternalOverrideError::UnknownStream { spec: s.to_string(), stream: other.to_string() })
            }
        };
        if robots == "all" {
            return Ok(Self { stream, robots: RobotSet::All });
        }
        let mut list = Vec::new();
        for part in robots.split(',') {
            let bad = || ExternalOverrideError::BadRobots { spec: s.to_string(), part: part.to_string() };
            if let Some((a, b)) = part.split_once('-') {
                let (a, b): (usize, usize) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
                if a > b {
                    return Err(bad());
                }
                in_range(s, b)?;
                list.extend(a..=b);
            } else {
                list.push(in_range(s, part.parse().map_err(|_| bad())?)?);
            }
        }
        Ok(Self { stream, robots: RobotSet::List(list) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_parse_from_toml_and_round_trip() {
        let mut sc = Scenario::paper_sim();
        let text = format!(
            "{}\n[[streams]]\nrobot = 0\nneighbors = \"external\"\n\n[[streams]]\nrobot = 2\nodometry = \"external\"\ncommand = \"external\"\n",
            sc.to_toml()
        );
        let parsed = Scenario::from_toml_str(&text, "x.toml").unwrap();
        assert!(parsed.is_external(RobotTopic::Neighbors, 0));
        assert!(!parsed.is_external(RobotTopic::Odometry, 0));
        assert!(parsed.is_external(RobotTopic::Odometry, 2));
        assert!(parsed.is_external(RobotTopic::Command, 2));
        assert!(!parsed.is_external(RobotTopic::Neighbors, 1));
        assert_eq!(
            parsed.external_streams(),
            vec![(RobotTopic::Neighbors, 0), (RobotTopic::Odometry, 2), (RobotTopic::Command, 2)]
        );
        parsed.prepare().unwrap();
        // the resolved TOML carries the streams
        assert_eq!(Scenario::from_toml_str(&parsed.to_toml(), "y").unwrap(), parsed);
        // no streams: nothing is written
        sc.streams.clear();
        assert!(!sc.to_toml().contains("streams"));
    }

    #[test]
    fn bad_streams_name_the_field() {
        let base = Scenario::paper_sim().to_toml();
        let e = Scenario::from_toml_str(&format!("{base}\n[[streams]]\nrobot = 0\nneighbors = \"real\"\n"), "f")
            .unwrap_err();
        assert!(e.message.contains("real"), "{e}");
        let e = Scenario::from_toml_str(&format!("{base}\n[[streams]]\nrobot = 0\nlidar = \"external\"\n"), "f")
            .unwrap_err();
        assert!(e.message.contains("lidar"), "{e}");
        let sc = Scenario::from_toml_str(&format!("{base}\n[[streams]]\nrobot = 6\nneighbors = \"external\"\n"), "f")
            .unwrap();
        let e = sc.prepare().unwrap_err();
        assert_eq!(e.field, "streams[0].robot", "{e}");
        let sc = Scenario::from_toml_str(
            &format!("{base}\n[[streams]]\nrobot = 1\n\n[[streams]]\nrobot = 1\nodometry = \"external\"\n"),
            "f",
        )
        .unwrap();
        let e = sc.prepare().unwrap_err();
        assert_eq!(e.field, "streams[1].robot", "{e}");
        assert!(e.message.contains("streams[0]"), "{e}");
    }

    #[test]
    fn external_overrides_parse_and_apply() {
        let o: ExternalOverride = "neighbors:0".parse().unwrap();
        assert_eq!(o, ExternalOverride { stream: RobotTopic::Neighbors, robots: RobotSet::List(vec![0]) });
        let o: ExternalOverride = "odometry:1-3,5".parse().unwrap();
        assert_eq!(o.robots, RobotSet::List(vec![1, 2, 3, 5]));
        assert_eq!("command:all".parse::<ExternalOverride>().unwrap().robots, RobotSet::All);
        for bad in ["neighbors", "lidar:0", "neighbors:x", "neighbors:3-1", "neighbors:"] {
            let e = bad.parse::<ExternalOverride>().unwrap_err().to_string();
            assert!(e.contains("STREAM:ROBOTS"), "{bad}: {e}");
        }
        let mut sc = Scenario::paper_sim();
        sc.apply(&Overrides {
            external: vec!["neighbors:0".parse().unwrap(), "odometry:all".parse().unwrap()],
            ..Default::default()
        });
        assert!(sc.is_external(RobotTopic::Neighbors, 0));
        assert!((0..6).all(|i| sc.is_external(RobotTopic::Odometry, i)));
        assert!(!sc.is_external(RobotTopic::Neighbors, 1));
        assert_eq!(sc.streams.len(), 6);
        sc.prepare().unwrap();
        let mut sc = Scenario::paper_sim();
        sc.apply(&Overrides { external: vec!["neighbors:9".parse().unwrap()], ..Default::default() });
        assert_eq!(sc.prepare().unwrap_err().field, "streams[0].robot");
    }
}
