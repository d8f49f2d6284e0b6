//! `swarm scenario show | validate | list`.

use clap::Subcommand;
use swarm_runtime::model::scenario::{Scenario, BUILTIN_NAMES};

use super::ScenarioArgs;

#[derive(Subcommand)]
pub enum ScenarioCmd {
    /// Print the resolved scenario as TOML.
    Show {
        #[command(flatten)]
        sc: ScenarioArgs,
    },
    /// Check a scenario file (or built-in) and report the first problem.
    Validate {
        #[command(flatten)]
        sc: ScenarioArgs,
    },
    /// List the built-in scenarios.
    List,
}

pub fn run(cmd: ScenarioCmd) -> anyhow::Result<()> {
    match cmd {
        ScenarioCmd::Show { sc } => show(&sc),
        ScenarioCmd::Validate { sc } => validate(&sc),
        ScenarioCmd::List => {
            list();
            Ok(())
        }
    }
}

fn show(sc: &ScenarioArgs) -> anyhow::Result<()> {
    let s = sc.load()?;
    s.prepare()?;
    print!("{}", s.to_toml());
    Ok(())
}

fn validate(sc: &ScenarioArgs) -> anyhow::Result<()> {
    let s = sc.load()?;
    let p = s.prepare()?;
    println!(
        "{}: ok ({} robots, {} tube of {:.2} m, {} controller, {} s)",
        sc.scenario,
        s.robots,
        if s.tube.closed { "closed" } else { "open" },
        p.tube.length(),
        s.controller.kind.as_str(),
        s.duration_s
    );
    Ok(())
}

fn list() {
    for n in BUILTIN_NAMES {
        let s = Scenario::builtin(n).expect("built-in");
        println!(
            "{n}\t{} robots, {} tube, {} s",
            s.robots,
            if s.tube.closed { "closed" } else { "open" },
            s.duration_s
        );
    }
}
