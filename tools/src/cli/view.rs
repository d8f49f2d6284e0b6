//! `swarm view [RUN_DIR | --live [DOMAIN]]`: draw a run in the browser ([`swarm_live::view`]).

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Args;
use swarm_live::view::{self, Source};

use super::exit::ExitWith;

#[derive(Args)]
pub struct ViewArgs {
    /// Run directory to replay (its record.mcap and scenario.toml).
    pub run_dir: Option<PathBuf>,
    /// Follow the run going on in this domain instead (without a value: $SWARM_DOMAIN, else the
    /// default domain).
    #[arg(long, value_name = "DOMAIN", num_args = 0..=1, default_missing_value = "", conflicts_with = "run_dir")]
    pub live: Option<String>,
    /// With --live: the run's scenario (default: that of the newest run directory under runs/
    /// going on in the domain).
    #[arg(long, value_name = "NAME|FILE")]
    pub scenario: Option<String>,
    /// Address of the page (port 0: any free port).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
}

/// The domain `--live` names: its value, else `SWARM_DOMAIN`, else the default domain.
fn live_domain(value: String) -> String {
    if !value.is_empty() {
        return value;
    }
    std::env::var("SWARM_DOMAIN")
        .ok()
        .filter(|d| !d.is_empty())
        .unwrap_or_else(|| swarm_runtime::ipc::DEFAULT_DOMAIN.into())
}

pub fn run(a: ViewArgs) -> anyhow::Result<()> {
    let source = match (a.run_dir, a.live) {
        (Some(dir), _) => Source::Replay(dir),
        (None, Some(d)) => Source::Live { domain: live_domain(d), scenario: a.scenario },
        (None, None) => {
            return Err(ExitWith::new(
                2,
                "error: swarm view needs what to show: a run directory (`swarm view runs/NAME`) to replay, or \
                 `--live [DOMAIN]` to follow the run going on (without DOMAIN: $SWARM_DOMAIN, else the default domain)",
            )
            .into())
        }
    };
    view::run(&source, a.addr, super::stop_flag()?)
}
