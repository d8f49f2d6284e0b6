//! `swarm hz SERVICE` (like `ros2 topic hz`): the rate a service's samples are published at,
//! from their publish stamps, once a second over a sliding window. [`MeterArgs`] are shared
//! with `swarm bw`.

use clap::Args;
use swarm_live::monitor::hz::{measure, Meter, MeterOptions};
use swarm_live::monitor::wait::parse_timeout;

/// The arguments of `swarm hz` and `swarm bw`.
#[derive(Args)]
pub struct MeterArgs {
    /// swarm/world/truth, swarm/run/info, swarm/recorder/progress or
    /// swarm/robot/I/odometry|neighbors|command.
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
    /// Exit (status 0) when the service's publisher leaves, instead of reporting that no new
    /// messages come.
    #[arg(long)]
    pub until_gone: bool,
    /// Wait at most this long for the service to appear (default: until Ctrl-C); exit 1 after.
    #[arg(long, value_name = "SECONDS", value_parser = parse_timeout)]
    pub timeout: Option<std::time::Duration>,
}

impl MeterArgs {
    /// Measures and reports on stdout.
    pub fn run(self, meter: Meter) -> anyhow::Result<()> {
        let o = MeterOptions {
            domain: self.domain,
            meter,
            window: self.window,
            count: self.count,
            until_gone: self.until_gone,
            timeout: self.timeout,
        };
        let r = measure(&self.service, &o, super::stop_flag()?, &mut std::io::stdout().lock());
        swarm_launch::external::tidy_after_monitor(&o.domain);
        r.map(|_| ())
    }
}

#[derive(Args)]
pub struct HzArgs {
    #[command(flatten)]
    pub m: MeterArgs,
}

pub fn run(a: HzArgs) -> anyhow::Result<()> {
    a.m.run(Meter::Rate)
}
