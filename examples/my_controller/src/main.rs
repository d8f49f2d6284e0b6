//! `my_controller --robot i`: robot i's agent around [`my_controller::MyController`], started by
//! `swarm run --agent-bin PATH` with the same arguments as the built-in `robot_agent`.

use std::process::ExitCode;

fn main() -> ExitCode {
    swarm_robot_agent::node::main("my_controller", my_controller::MyController::boxed)
}
