//! `swarm record` (hidden): the recorder child `swarm run` starts.

use anyhow::anyhow;
use clap::Args;
use swarm_runtime::protocol::{ChildArgs, RobotArg};

#[derive(Args)]
pub struct RecordArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

pub fn run(a: RecordArgs) -> anyhow::Result<()> {
    let args = ChildArgs::parse(a.args, RobotArg::Optional)
        .map_err(|e| anyhow!("{e}\n{}", ChildArgs::usage("swarm record", RobotArg::Optional)))?;
    swarm_record::run_recorder(&args)
}
