//! `swarm view [RUN_DIR | --live [DOMAIN]]`: draw a run in the browser ([`swarm_live::view`]).

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use swarm_live::view::{self, Source};

#[derive(Args)]
pub struct ViewArgs {
    /// Run directory to replay (its record.mcap and scenario.toml).
    pub run_dir: Option<PathBuf>,
    /// Follow the run going on in this domain instead (default: the default domain).
    #[arg(long, value_name = "DOMAIN", num_args = 0..=1, default_missing_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN", conflicts_with = "run_dir")]
    pub live: Option<String>,
    /// With --live: the run's scenario (default: that of the newest run directory under runs/
    /// going on in the domain).
    #[arg(long, value_name = "NAME|FILE")]
    pub scenario: Option<String>,
    /// Address of the page (port 0: any free port).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
}

pub fn run(a: ViewArgs) -> anyhow::Result<()> {
    let source = match (a.run_dir, a.live) {
        (Some(dir), _) => Source::Replay(dir),
        (None, Some(domain)) => Source::Live { domain, scenario: a.scenario },
        (None, None) => bail!("say what to show: a run directory (`swarm view runs/…`) or `--live [DOMAIN]`"),
    };
    view::run(&source, a.addr, super::stop_flag()?)
}
