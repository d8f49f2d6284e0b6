//! `swarm report`: a run directory's metrics, latency table and per-process statistics.

use std::path::PathBuf;

use clap::Args;

use swarm_analysis::report;

#[derive(Args)]
pub struct ReportArgs {
    /// A run directory written by `swarm run`.
    pub run_dir: PathBuf,
    /// Print the run as one JSON object (summary, latency, processes, wall_s).
    #[arg(long)]
    pub json: bool,
    /// Check the finished run against expectations, as `swarm run --expect` does (the same
    /// fields): prints each one (with --json: `{"expectations": [...]}`), exit 1 unless all hold.
    #[arg(long, value_name = "EXPR")]
    pub expect: Option<swarm_launch::verdict::Expectations>,
}

pub fn run(a: ReportArgs) -> anyhow::Result<()> {
    let run = report::load(&a.run_dir)?;
    if let Some(e) = &a.expect {
        return expect(&run, e, a.json);
    }
    if a.json {
        let v = serde_json::json!({
            "dir": run.dir, "summary": run.summary, "latency": run.latency,
            "processes": run.processes, "wall_s": run.wall_s,
        });
        println!("{v}");
        return Ok(());
    }
    super::print_summary(&run.summary);
    print!("{}", report::render(&run));
    Ok(())
}

/// `--expect` over a run directory: the figures `swarm run` checks (summary, latency report,
/// the fault counters of `stats.json`).
fn expect(run: &report::Run, e: &swarm_launch::verdict::Expectations, json: bool) -> anyhow::Result<()> {
    let stats = run.dir.join("stats.json");
    let faults = match std::fs::read_to_string(&stats) {
        Ok(text) => {
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|err| anyhow::anyhow!("{} is not JSON ({err})", stats.display()))?;
            serde_json::from_value(v["faults"].clone()).unwrap_or_default()
        }
        Err(_) => Default::default(),
    };
    let figures = swarm_launch::verdict::run_figures(&run.summary, &faults, Some(&run.dir));
    let checked = e.check(&figures)?;
    if json {
        let list: Vec<_> = checked
            .iter()
            .map(|c| {
                serde_json::json!({
                    "field": c.expectation.field, "value": c.expectation.value, "actual": c.actual,
                    "holds": c.holds, "text": c.to_string(),
                })
            })
            .collect();
        println!("{}", serde_json::json!({ "expectations": list }));
    } else {
        for c in &checked {
            println!("{c}");
        }
    }
    super::live::expectations_hold(&checked)
}
