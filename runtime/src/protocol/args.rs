//! The command line of a process binary, parsed with clap.

use std::path::PathBuf;

use clap::error::{ContextKind, ContextValue, ErrorKind};
use clap::{ArgAction, Parser};

use super::realtime::{self, CpuList};
use crate::model::Stepping;
use crate::wire::topics::DEFAULT_DOMAIN;

/// Command line of a process binary (world, relative_sensor, robot_agent), as the launcher
/// passes it: `--scenario FILE --domain NAME --mode realtime|lockstep --run-dir DIR [--robot I]`.
#[derive(Debug, Clone, PartialEq, Parser)]
#[command(no_binary_name = true, disable_help_flag = true, disable_version_flag = true, args_override_self = true)]
pub struct ChildArgs {
    /// Resolved scenario TOML (a built-in name works too).
    #[arg(long, value_name = "FILE|NAME", default_value = "")]
    pub scenario: String,
    /// iceoryx2 domain.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_DOMAIN)]
    pub domain: String,
    /// How the run is clocked (`--mode realtime|lockstep`).
    #[arg(
        long = "mode",
        value_name = "realtime|lockstep",
        default_value = "realtime",
        value_parser = parse_mode,
        action = ArgAction::Set
    )]
    pub stepping: Stepping,
    /// Run directory (statistics go to `<run-dir>/stats/`).
    #[arg(long = "run-dir", value_name = "DIR", default_value = ".")]
    pub run_dir: PathBuf,
    /// Robot index (robot_agent only).
    #[arg(long, value_name = "I", value_parser = parse_robot, allow_negative_numbers = true)]
    pub robot: Option<usize>,
    /// Start at once instead of waiting for the launcher's start message.
    #[arg(long)]
    pub standalone: bool,
    /// SCHED_FIFO at this priority and every page locked (`swarm run --rt-priority`;
    /// [`super::realtime`]).
    #[arg(long = "rt-priority", hide = true, value_name = "N", value_parser = realtime::parse_priority)]
    pub rt_priority: Option<u8>,
    /// Run only on these CPUs (`swarm run --cpus`; [`super::realtime`]).
    #[arg(long, hide = true, value_name = "LIST", value_parser = parse_cpus)]
    pub cpus: Option<CpuList>,
}

fn parse_cpus(v: &str) -> Result<CpuList, ArgsError> {
    v.parse().map_err(|e: realtime::RtError| ArgsError::Invalid(e.to_string()))
}

/// A command line the process binaries do not take: one line naming the flag, in the words the
/// binaries have always used (they print it with [`ChildArgs::usage`] and exit 2).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArgsError {
    /// `--mode` is neither `realtime` nor `lockstep`.
    #[error("--mode must be realtime or lockstep, got `{0}`")]
    BadMode(String),
    /// `--robot` is not a robot index.
    #[error("--robot needs a robot index, got `{0}`")]
    BadRobot(String),
    /// A required flag (`--scenario`, `--robot`) is missing.
    #[error("{0} is required")]
    Missing(String),
    /// Anything else clap rejected (unknown argument, a flag without its value, …).
    #[error("{0}")]
    Invalid(String),
}

fn parse_mode(v: &str) -> Result<Stepping, ArgsError> {
    match v {
        "lockstep" => Ok(Stepping::Lockstep),
        "realtime" => Ok(Stepping::Realtime),
        other => Err(ArgsError::BadMode(other.to_string())),
    }
}

fn parse_robot(v: &str) -> Result<usize, ArgsError> {
    v.parse().map_err(|_| ArgsError::BadRobot(v.to_string()))
}

/// The flag a clap error is about (`--scenario` of `--scenario <FILE|NAME>`).
fn flag_of(e: &clap::Error) -> String {
    match e.get(ContextKind::InvalidArg) {
        Some(ContextValue::String(s)) => s.split_whitespace().next().unwrap_or("").to_string(),
        Some(ContextValue::Strings(v)) => v.first().and_then(|s| s.split_whitespace().next()).unwrap_or("").to_string(),
        _ => String::new(),
    }
}

/// A clap error in the words the binaries have always used.
fn message(e: &clap::Error) -> ArgsError {
    use std::error::Error as _;
    let value = match e.get(ContextKind::InvalidValue) {
        Some(ContextValue::String(s)) => Some(s.as_str()),
        _ => None,
    };
    match e.kind() {
        ErrorKind::UnknownArgument => ArgsError::Invalid(format!("unknown argument `{}`", flag_of(e))),
        ErrorKind::MissingRequiredArgument => ArgsError::Missing(flag_of(e)),
        ErrorKind::InvalidValue if value.is_none_or(str::is_empty) => {
            ArgsError::Invalid(format!("{} needs a value", flag_of(e)))
        }
        ErrorKind::ValueValidation if e.source().is_some() => {
            match e.source().and_then(|s| s.downcast_ref::<ArgsError>()) {
                Some(a) => a.clone(),
                None => ArgsError::Invalid(e.source().map(|s| s.to_string()).unwrap_or_default()),
            }
        }
        _ => {
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            ArgsError::Invalid(first.trim_start_matches("error: ").to_string())
        }
    }
}

/// Whether a process binary's command line needs `--robot I` (robot_agent) or not (world,
/// relative_sensor, the recorder).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotArg {
    Required,
    Optional,
}

impl ChildArgs {
    /// Usage text for `program` .
    pub fn usage(program: &str, robot: RobotArg) -> String {
        format!(
            "usage: {program}{} --scenario FILE|NAME [--domain NAME] [--mode realtime|lockstep] [--run-dir DIR] [--standalone]",
            if robot == RobotArg::Required { " --robot I" } else { "" }
        )
    }

    /// Parses `args` (without the program name), e.g. `ChildArgs::parse(argv,
    /// RobotArg::Required)` for an agent (a `bool` is still taken: `true` = required). The
    /// error is one line naming the flag (the binaries print it with [`ChildArgs::usage`] and
    /// exit 2).
    pub fn parse(args: impl IntoIterator<Item = String>, robot: RobotArg) -> Result<Self, ArgsError> {
        let out = <Self as Parser>::try_parse_from(args).map_err(|e| message(&e))?;
        if out.scenario.is_empty() {
            return Err(ArgsError::Missing("--scenario".into()));
        }
        if robot == RobotArg::Required && out.robot.is_none() {
            return Err(ArgsError::Missing("--robot".into()));
        }
        Ok(out)
    }

    /// Applies `--rt-priority` and `--cpus` to this process and says so on stderr (its log).
    /// First thing in a node, before any thread exists, so that every thread inherits them.
    #[cfg(feature = "ipc")]
    pub fn apply_realtime(&self, who: &str) -> Result<(), realtime::RtError> {
        if self.rt_priority.is_none() && self.cpus.is_none() {
            return Ok(());
        }
        let done = realtime::apply(self.rt_priority, self.cpus.as_ref())?;
        eprintln!("{who}: real-time settings: {done}");
        Ok(())
    }

    /// The iceoryx2 configuration of this process's node: launched, the launcher removes dead
    /// nodes ([`crate::ipc::launched_config`]); standalone, iceoryx2 does as usual.
    #[cfg(feature = "ipc")]
    pub fn ipc_config(&self) -> Result<iceoryx2::config::Config, crate::ipc::IpcError> {
        match self.standalone {
            true => crate::ipc::domain_config(&self.domain),
            false => crate::ipc::launched_config(&self.domain),
        }
    }

    /// Where this process writes its statistics.
    pub fn stats_path(&self, name: &str) -> PathBuf {
        self.run_dir.join("stats").join(format!("{name}.json"))
    }
}

/// True if the arguments ask for help (`-h`, `--help`).
pub fn wants_help(args: &[String]) -> bool {
    args.iter().any(|a| a == "-h" || a == "--help")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    fn err(s: &str, robot: RobotArg) -> String {
        ChildArgs::parse(v(s), robot).unwrap_err().to_string()
    }

    #[test]
    fn the_robot_flag_is_typed() {
        let a = ChildArgs::parse(v("--scenario s --robot 2"), RobotArg::Required).unwrap();
        assert_eq!(a.robot, Some(2));
        assert!(ChildArgs::parse(v("--scenario s"), RobotArg::Optional).is_ok());
        assert_eq!(
            ChildArgs::parse(v("--scenario s"), RobotArg::Required).unwrap_err().to_string(),
            "--robot is required"
        );
        assert!(ChildArgs::usage("robot_agent", RobotArg::Required).contains("--robot I"));
    }

    #[test]
    fn parses_and_rejects() {
        let a =
            ChildArgs::parse(v("--scenario x.toml --domain d1 --mode lockstep --robot 3"), RobotArg::Required).unwrap();
        assert_eq!((a.domain.as_str(), a.stepping, a.robot), ("d1", Stepping::Lockstep, Some(3)));
        let a = ChildArgs::parse(v("--scenario s --standalone --run-dir /tmp/r"), RobotArg::Optional).unwrap();
        assert_eq!((a.domain.as_str(), a.stepping, a.standalone), (DEFAULT_DOMAIN, Stepping::Realtime, true));
        assert_eq!(a.stats_path("world"), PathBuf::from("/tmp/r/stats/world.json"));
        let a = ChildArgs::parse(v("--scenario a --scenario b --mode lockstep --mode realtime"), RobotArg::Optional)
            .unwrap();
        assert_eq!((a.scenario.as_str(), a.stepping), ("b", Stepping::Realtime), "the last one wins");
        assert_eq!(err("--scenario x --robot", RobotArg::Required), "--robot needs a value");
        assert_eq!(err("--scenario", RobotArg::Required), "--scenario needs a value");
        assert_eq!(err("--scenario --mode lockstep", RobotArg::Optional), "--scenario needs a value");
        assert_eq!(err("--scenario x", RobotArg::Required), "--robot is required");
        assert_eq!(err("", RobotArg::Optional), "--scenario is required");
        assert_eq!(err("--mode lockstep", RobotArg::Optional), "--scenario is required");
        assert_eq!(
            err("--scenario x --mode fast", RobotArg::Optional),
            "--mode must be realtime or lockstep, got `fast`"
        );
        assert_eq!(err("--bogus", RobotArg::Optional), "unknown argument `--bogus`");
        assert_eq!(err("--scenario x stray", RobotArg::Optional), "unknown argument `stray`");
        assert_eq!(err("--scenario x --help", RobotArg::Optional), "unknown argument `--help`");
        for r in ["x", "-1", "1e3", "99999999999999999999999"] {
            assert_eq!(
                err(&format!("--robot {r} --scenario s"), RobotArg::Required),
                format!("--robot needs a robot index, got `{r}`")
            );
        }
        assert!(wants_help(&v("--scenario x -h")) && !wants_help(&v("--scenario x")));
    }

    #[test]
    fn real_time_flags_parse_and_bad_values_are_refused() {
        let a = ChildArgs::parse(v("--scenario s --rt-priority 5 --cpus 1,0"), RobotArg::Optional).unwrap();
        assert_eq!((a.rt_priority, a.cpus), (Some(5), Some(CpuList(vec![1, 0]))));
        let a = ChildArgs::parse(v("--scenario s"), RobotArg::Optional).unwrap();
        assert_eq!((a.rt_priority, a.cpus), (None, None));
        assert_eq!(
            err("--scenario s --rt-priority 0", RobotArg::Optional),
            "--rt-priority `0`: must be a number in 1..=99 (SCHED_FIFO priorities)"
        );
        assert_eq!(
            err("--scenario s --cpus 3-1", RobotArg::Optional),
            "--cpus `3-1`: range 3-1 runs backwards (a list such as 0, 0,1 or 0-3)"
        );
        assert!(
            !ChildArgs::usage("world", RobotArg::Optional).contains("rt-priority"),
            "launcher-only flags stay out of the usage"
        );
    }
}
