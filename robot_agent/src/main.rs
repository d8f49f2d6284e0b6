//! The `robot_agent --robot i` process: robot i's controller at the control period (20 ms).
//! Reads its newest odometry and neighbour set, publishes a command that names the inputs it
//! used (sequence numbers, sample and publish times) and its compute time; idles once its robot
//! has passed the finishing line. The per-tick behaviour is [`swarm_robot_agent::task`], the
//! process side [`swarm_robot_agent::node`].

use std::io::Write;
use std::process::ExitCode;

use swarm_runtime::protocol;
use swarm_runtime::protocol::{ChildArgs, RobotArg};

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if protocol::wants_help(&argv) {
        println!("{}", ChildArgs::usage("robot_agent", RobotArg::Required));
        return ExitCode::SUCCESS;
    }
    let args = match ChildArgs::parse(argv, RobotArg::Required) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("robot_agent: {e}\n{}", ChildArgs::usage("robot_agent", RobotArg::Required));
            return ExitCode::from(2);
        }
    };
    match swarm_robot_agent::node::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // (stderr may be a log on a full disk: a failed write must not panic)
            let _ = writeln!(std::io::stderr(), "robot_agent {}: error: {e:#}", args.robot.unwrap_or(0));
            ExitCode::FAILURE
        }
    }
}
