//! `swarm hz SERVICE` (like `ros2 topic hz`): the rate a service's samples are published at,
//! from their publish stamps, once a second over a sliding window.

use clap::Args;
use swarm_live::monitor::hz::{measure, Meter};

#[derive(Args)]
pub struct HzArgs {
    /// swarm/world/truth or swarm/robot/I/odometry|neighbors|command.
    pub service: String,
    /// The run's domain.
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN")]
    pub domain: String,
    /// Samples in the sliding window.
    #[arg(long, default_value_t = 1000, value_name = "N")]
    pub window: usize,
    /// Stop after this many reports (one a second).
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
}

pub fn run(a: HzArgs) -> anyhow::Result<()> {
    let r = measure(&a.service, &a.domain, Meter::Rate, a.window, a.count, super::stop_flag()?);
    swarm_launch::external::tidy_after_monitor(&a.domain);
    r
}
