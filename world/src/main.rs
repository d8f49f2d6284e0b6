//! The `world` process: argument parsing, then [`swarm_world::node::run`].

use std::io::Write;
use std::process::ExitCode;

use swarm_runtime::protocol;
use swarm_runtime::protocol::{ChildArgs, RobotArg};

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if protocol::wants_help(&argv) {
        println!("{}", ChildArgs::usage("world", RobotArg::Optional));
        return ExitCode::SUCCESS;
    }
    let args = match ChildArgs::parse(argv, RobotArg::Optional) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("world: {e}\n{}", ChildArgs::usage("world", RobotArg::Optional));
            return ExitCode::from(2);
        }
    };
    match swarm_world::node::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // (stderr may be a log on a full disk: a failed write must not panic)
            let _ = writeln!(std::io::stderr(), "world: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
