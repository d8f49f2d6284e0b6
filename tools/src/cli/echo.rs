//! `swarm echo SERVICE`: the decoded samples of a service as they arrive (like
//! `ros2 topic echo`), as YAML-like text or JSON lines. Creates no service; waits for it.

use clap::Args;
use swarm_live::monitor::echo::{echo, EchoOptions};
use swarm_live::monitor::wait::parse_timeout;

#[derive(Args)]
pub struct EchoArgs {
    /// swarm/world/truth, swarm/run/info, swarm/recorder/progress or
    /// swarm/robot/I/odometry|neighbors|command.
    pub service: String,
    /// The run's domain.
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN")]
    pub domain: String,
    /// Stop after N samples.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// One JSON object per line.
    #[arg(long)]
    pub json: bool,
    /// Print only this field of each sample: a dotted path, list entries by index, e.g.
    /// `v_c`, `header.seq`, `robots.0.p`.
    #[arg(long, value_name = "PATH")]
    pub field: Option<String>,
    /// Wait at most this long for the service to appear (default: until Ctrl-C); exit 1 after.
    #[arg(long, value_name = "SECONDS", value_parser = parse_timeout)]
    pub timeout: Option<std::time::Duration>,
}

pub fn run(a: EchoArgs) -> anyhow::Result<()> {
    let stop = super::stop_flag()?;
    let o = EchoOptions { domain: a.domain, count: a.count, json: a.json, field: a.field, timeout: a.timeout };
    let r = echo(&a.service, &o, stop, &mut std::io::stdout().lock());
    swarm_launch::external::tidy_after_monitor(&o.domain);
    r.map(|_| ())
}
