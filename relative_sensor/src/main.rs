//! The `relative_sensor` process: woken by each truth sample, publishes every robot's
//! neighbour set (exact relative states within r_d, nearest first). See `node.rs` and `task.rs`.

use std::io::Write;
use std::process::ExitCode;

use swarm_runtime::protocol;
use swarm_runtime::protocol::{ChildArgs, RobotArg};

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if protocol::wants_help(&argv) {
        println!("{}", ChildArgs::usage("relative_sensor", RobotArg::Optional));
        return ExitCode::SUCCESS;
    }
    let args = match ChildArgs::parse(argv, RobotArg::Optional) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("relative_sensor: {e}\n{}", ChildArgs::usage("relative_sensor", RobotArg::Optional));
            return ExitCode::from(2);
        }
    };
    match swarm_relative_sensor::node::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // (stderr may be a log on a full disk: a failed write must not panic)
            let _ = writeln!(std::io::stderr(), "relative_sensor: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
