//! The options every swarm-running sub-command shares for watching a run (`--verbose`,
//! `--foxglove`) and judging it (`--expect`), and the verdict printed under the summary.

use std::net::SocketAddr;

use anyhow::bail;
use clap::Args;
use swarm_runtime::model::scenario::Prepared;

use swarm_launch::verdict::{self, Checked, Expectations, Unpassed};
use swarm_launch::{RunOptions, RunOutcome};
use swarm_live::{LiveOptions, Session};
use swarm_record::view::frame::{Frame, RobotState};

#[derive(Args, Clone, Default)]
pub struct LiveArgs {
    /// Print the children's log lines (their stderr) as they come, prefixed by process name.
    #[arg(long, short = 'v')]
    pub verbose: bool,
    /// Serve the run live over the Foxglove WebSocket protocol (default address
    /// 127.0.0.1:8765; port 0 picks a free one): the scene (tube, robots, p̂, v_c) and each
    /// robot's d_t, drift and latencies.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = swarm_live::foxglove::DEFAULT_ADDR)]
    pub foxglove: Option<SocketAddr>,
    /// Exit 1 unless every expectation holds: comma-separated FIELD OP NUMBER (OP one of == !=
    /// < <= > >=) over the summary, latency and fault fields, e.g.
    /// `passed==6,collisions==0,end_to_end.p99_us<1500`. An unusable gate (empty, malformed, an
    /// unknown field, a value that is not a finite number) is refused before anything starts,
    /// exit 2.
    #[arg(long, value_name = "EXPR")]
    pub expect: Option<Expectations>,
}

impl LiveArgs {
    /// Starts the live session of a launch with `opts` (status line on a terminal unless `json`).
    pub fn start(&self, prep: &Prepared, opts: &RunOptions, json: bool) -> anyhow::Result<Session> {
        let lo = LiveOptions::for_terminal(json, self.verbose, self.foxglove);
        Session::start(prep, opts.out.clone(), &opts.domain, lo)
    }

    /// Checks `--expect` against the outcome. A field the run's figures lack (checked against
    /// [`verdict::figures_template`] when parsed, so only if the run wrote no latency report)
    /// makes the gate unusable: exit 2, like a gate refused when parsed.
    pub fn check(&self, o: &RunOutcome) -> anyhow::Result<Vec<Checked>> {
        let Some(e) = &self.expect else { return Ok(Vec::new()) };
        let figures = verdict::run_figures(&o.summary, &o.faults, Some(&o.run_dir));
        e.check(&figures)
            .map_err(|err| super::exit::ExitWith::new(super::exit::EXIT_UNUSABLE, format!("error: {err}")).into())
    }
}

/// The robots of `last` that did not pass, with the fraction of the tube they reached.
pub fn unpassed(prep: &Prepared, last: Option<&Frame>) -> Unpassed {
    let Some(f) = last else { return Vec::new() };
    let len = prep.tube.length();
    f.robots
        .iter()
        .enumerate()
        .filter(|(_, r)| r.state != RobotState::Passed)
        .map(|(i, r)| (i, (prep.tube.project(&r.p.into()).s / len).clamp(0.0, 1.0)))
        .collect()
}

/// The verdict sentences and the expectations' results, under the summary.
pub fn print_verdict(prep: &Prepared, o: &RunOutcome, last: Option<&Frame>, checked: &[Checked]) {
    print_verdict_lines(prep, o, last);
    print_checked(checked);
}

/// The expectations' results, one line each, under `expectations:`.
pub fn print_checked(checked: &[Checked]) {
    if !checked.is_empty() {
        println!("expectations:");
        for c in checked {
            println!("  {c}");
        }
    }
}

fn print_verdict_lines(prep: &Prepared, o: &RunOutcome, last: Option<&Frame>) {
    let mut un = unpassed(prep, last);
    if un.len() > 8 {
        un.clear();
    }
    let ending = if o.interrupted { verdict::Ending::Stopped } else { verdict::Ending::Finished };
    for s in verdict::verdict(&o.summary, &prep.scenario, &un, ending) {
        println!("{s}");
    }
}

/// `Ok` when every expectation held; an error naming the ones that failed.
pub fn expectations_hold(checked: &[Checked]) -> anyhow::Result<()> {
    let failed: Vec<String> = checked.iter().filter(|c| !c.holds).map(|c| c.to_string()).collect();
    if failed.is_empty() {
        return Ok(());
    }
    bail!("{} expectation(s) failed: {}", failed.len(), failed.join("; "))
}
