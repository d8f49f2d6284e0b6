//! `swarm list`: the services of a domain with the processes (node name, pid) that publish and
//! subscribe on each (like `ros2 topic info -v` for every topic). Creates no service.

use clap::Args;
use swarm_live::monitor::list::{format_list, list_services};

#[derive(Args)]
pub struct ListArgs {
    /// The run's domain.
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN")]
    pub domain: String,
    /// Print the list as JSON.
    #[arg(long)]
    pub json: bool,
    /// Show the event service of each topic too (its notifiers and listeners).
    #[arg(long)]
    pub events: bool,
}

pub fn run(a: ListArgs) -> anyhow::Result<()> {
    let rows = list_services(&a.domain);
    swarm_launch::external::tidy_after_monitor(&a.domain);
    let rows = rows?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows).expect("serialises"));
    } else if rows.is_empty() {
        println!("no services in domain `{}` (no run there?)", a.domain);
    } else {
        print!("{}", format_list(&rows, a.events));
    }
    Ok(())
}
