//! The `robot_agent --robot i` process: robot i's controller at the control period (20 ms).
//! Reads its newest odometry and neighbour set, publishes a command that names the inputs it
//! used (sequence numbers, sample and publish times) and its compute time; idles once its robot
//! has passed the finishing line. The per-tick behaviour is [`swarm_robot_agent::task`], the
//! process side [`swarm_robot_agent::node`], the control law the scenario's built-in one
//! ([`swarm_robot_agent::law::builtin`]).

use std::process::ExitCode;

fn main() -> ExitCode {
    swarm_robot_agent::node::main("robot_agent", swarm_robot_agent::law::builtin)
}
