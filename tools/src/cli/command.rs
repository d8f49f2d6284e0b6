//! The `swarm` command line: every sub-command with its arguments, and what `main` does with it.

use std::io::Write;
use std::process::ExitCode;

use super::*;
use clap::{CommandFactory, Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "swarm",
    version,
    about = "Zero-copy shared-memory runtime for robot swarms in a curve virtual tube",
    after_long_help = super::exit::exit_status_help()
)]
pub struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario in one process (the reference simulation, canonical step order).
    Sim(sim::SimArgs),
    /// Run the swarm as separate processes over iceoryx2 (world, relative_sensor, one
    /// robot_agent per robot). With no arguments: the built-in default scenario in realtime.
    Run(run::RunArgs),
    /// A long realtime run (default: robotarium, 10 robots, 600 s) that reports every child's
    /// memory and the controllers' latency and schedule lag window by window, and whether
    /// memory grew or latency drifted (soak.json, soak.csv in the run directory).
    Soak(soak::SoakArgs),
    /// Original vs robust over several seeds (the paper's comparison).
    Compare(compare::CompareArgs),
    /// A parameter study: scenario fields over lists or ranges (`--set controller.k4=0.5,1,2
    /// --set robots=6,10`) times `--seeds`, run in-process on every core; table as JSON/CSV and
    /// a heat map of any summary field.
    Sweep(sweep::SweepArgs),
    /// Draw a run's figures (PNG and SVG) from its record.mcap and scenario.toml: snapshots of
    /// the tube with trajectories and safety circles, d_t,all, drift, latency.
    Plot(plot::PlotArgs),
    /// Export a run's recording.
    Export(export::ExportArgs),
    /// Compare two recordings stream by stream (run directories or record.mcap): the first
    /// difference per stream, counts, largest differences, results side by side. Exit 0 equal,
    /// 1 different, 2 an input unusable.
    Diff(diff::DiffArgs),
    /// Publish a recording's streams into a live domain as their original publishers did
    /// (realtime at --rate, or --lockstep tick by tick against live controllers; --agents starts
    /// today's robot_agent processes and records their commands for `swarm diff`).
    Play(play::PlayArgs),
    /// Record a run's topics to <run-dir>/record.mcap (started by `swarm run`; takes the
    /// process arguments --scenario --domain --mode --run-dir [--standalone]).
    #[command(hide = true)]
    Record(record::RecordArgs),
    /// Publish a run as ROS 2 topics on DDS (no ROS installation; started by `swarm run
    /// --ros2`; docs/ROS2.md).
    Ros2(ros2::Ros2Args),
    /// List the services of a domain with their publishers and subscribers (like
    /// `ros2 topic list -v`).
    List(list::ListArgs),
    /// Print the decoded samples of a service as they arrive (like `ros2 topic echo`), until
    /// --count samples, Ctrl-C, or its publisher leaves.
    Echo(echo::EchoArgs),
    /// Print the message contract generated from the Rust types: the C header, the Python ctypes
    /// module or the tables of docs/CONTRACT.md.
    Contract(contract::ContractArgs),
    /// Show a run directory: swarm metrics, latency table, per-process statistics.
    Report(report::ReportArgs),
    /// Realtime swarms of M robots (latency, deadline misses, CPU) and the lock-step speed.
    Bench(bench::BenchArgs),
    /// Forward chosen services between this host's iceoryx2 domain and a Zenoh session
    /// (key expressions swarm/<domain>/<service>), refusing a peer of another contract.
    Bridge(bridge::BridgeArgs),
    /// A lab CA and one certificate per host for the bridges' mutual TLS.
    Certs(certs::CertsArgs),
    /// The agents host of a split run: the chosen robots' agents and a bridge to the world
    /// host (`swarm run --remote-agents` there).
    Agents(agents::AgentsArgs),
    /// The second process of `swarm bench`'s iceoryx2 hop floor (answers pings in --domain).
    #[command(hide = true)]
    FloorEcho(bench::FloorEchoArgs),
    /// One CPU-bound process of `swarm bench --background-load N` (runs until killed).
    #[command(hide = true)]
    Busy,
    /// The rate a service's samples are published at (like `ros2 topic hz`).
    Hz(hz::HzArgs),
    /// The bytes per second a service carries (like `ros2 topic bw`).
    Bw(bw::BwArgs),
    /// Draw a run in the browser: replay a run directory, or follow a live run (--live).
    View(view::ViewArgs),
    /// Write the architecture pictures' Graphviz sources (docs/architecture-*.dot) from the
    /// code; --check fails if the committed ones are stale.
    #[command(hide = true)]
    Architecture(architecture::ArchitectureArgs),
    /// Print the shell completion script (e.g. `swarm completions bash > /etc/bash_completion.d/swarm`).
    Completions(completions::CompletionsArgs),
    /// Print a man page (roff; `swarm man | man -l -`, `swarm man run`), or write one per
    /// sub-command with --out DIR.
    Man(completions::ManArgs),
    /// Print or check a scenario.
    Scenario {
        #[command(subcommand)]
        cmd: scenario::ScenarioCmd,
    },
}

/// Parses the command line, runs the sub-command and turns its result into the exit code.
pub fn main() -> ExitCode {
    swarm_live::init_tracing();
    let cmd = Cli::parse().cmd;
    let launches = matches!(&cmd, Cmd::Sweep(a) if a.processes);
    if !launches
        && !matches!(
            cmd,
            Cmd::Run(_)
                | Cmd::Agents(_)
                | Cmd::Soak(_)
                | Cmd::Bench(_)
                | Cmd::Record(_)
                | Cmd::View(_)
                | Cmd::Play(_)
                | Cmd::Ros2(_)
        )
    {
        // no child process: a closed stdout may end us (the launchers do this once reaped)
        super::exit::quiet_on_closed_stdout();
    }
    let result = match cmd {
        Cmd::Sim(a) => super::sim::run(a),
        Cmd::Run(a) => super::run::run(a),
        Cmd::Soak(a) => super::soak::run(a),
        Cmd::Compare(a) => super::compare::run(a),
        Cmd::Sweep(a) => super::sweep::run(a),
        Cmd::Plot(a) => super::plot::run(a),
        Cmd::Export(a) => super::export::run(a),
        Cmd::Diff(a) => super::diff::run(a),
        Cmd::Play(a) => super::play::run(a),
        Cmd::Record(a) => super::record::run(a),
        Cmd::Ros2(a) => super::ros2::run(a),
        Cmd::List(a) => super::list::run(a),
        Cmd::Echo(a) => super::echo::run(a),
        Cmd::Contract(a) => super::contract::run(a),
        Cmd::Report(a) => super::report::run(a),
        Cmd::Bench(a) => super::bench::run(a),
        Cmd::Bridge(a) => super::bridge::run(a),
        Cmd::Certs(a) => super::certs::run(a),
        Cmd::Agents(a) => super::agents::run(a),
        Cmd::FloorEcho(a) => super::bench::floor_echo(a),
        Cmd::Busy => super::bench::busy(),
        Cmd::Hz(a) => super::hz::run(a),
        Cmd::Bw(a) => super::bw::run(a),
        Cmd::View(a) => super::view::run(a),
        Cmd::Architecture(a) => super::architecture::run(a),
        Cmd::Completions(a) => super::completions::completions(a, Cli::command()),
        Cmd::Man(a) => super::completions::man(a, Cli::command()),
        Cmd::Scenario { cmd } => super::scenario::run(cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = super::exit::code_of(&e);
            match e.downcast_ref::<super::exit::ExitWith>() {
                Some(x) if x.message.is_empty() => {}
                // (a child's stderr is a log that may be on a full disk: never panic on it)
                Some(x) => drop(writeln!(std::io::stderr(), "swarm: {}", x.message)),
                None => drop(writeln!(std::io::stderr(), "swarm: error: {e}")),
            }
            ExitCode::from(code)
        }
    }
}
