//! `swarm bw SERVICE` (like `ros2 topic bw`): the bytes per second a service carries.

use clap::Args;
use swarm_live::monitor::hz::Meter;

use super::hz::MeterArgs;

#[derive(Args)]
pub struct BwArgs {
    #[command(flatten)]
    pub m: MeterArgs,
}

pub fn run(a: BwArgs) -> anyhow::Result<()> {
    a.m.run(Meter::Bandwidth)
}
