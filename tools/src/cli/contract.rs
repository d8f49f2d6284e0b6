//! `swarm contract`: the message contract generated from the Rust types.

use anyhow::bail;
use clap::Args;
use swarm_runtime::wire::contract;

#[derive(Args)]
pub struct ContractArgs {
    /// The C/C++ header (contract/swarm_msgs.h).
    #[arg(long = "c", group = "format")]
    pub c: bool,
    /// The Python ctypes module (python/swarm_client/msgs.py).
    #[arg(long, group = "format")]
    pub python: bool,
    /// The tables of docs/CONTRACT.md.
    #[arg(long, group = "format")]
    pub markdown: bool,
}

pub fn run(a: ContractArgs) -> anyhow::Result<()> {
    let text = match (a.c, a.python, a.markdown) {
        (true, _, _) => contract::c_header(),
        (_, true, _) => contract::python_module(),
        (_, _, true) => contract::markdown(),
        _ => bail!("say which: swarm contract --c | --python | --markdown"),
    };
    print!("{text}");
    Ok(())
}
