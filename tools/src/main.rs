//! `swarm`: run, compare and inspect swarm scenarios. Parses the command line and calls the
//! sub-command in [`swarm_tools::cli`].

use std::io::Write;
use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};
use swarm_tools::cli::{self, *};

#[derive(Parser)]
#[command(name = "swarm", version, about = "Zero-copy shared-memory runtime for robot swarms in a curve virtual tube")]
struct Cli {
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
    /// Record a run's topics to <run-dir>/record.mcap (started by `swarm run`; takes the
    /// process arguments --scenario --domain --mode --run-dir [--standalone]).
    #[command(hide = true)]
    Record(record::RecordArgs),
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
    /// The agents host of a split run: the chosen robots' agents and a bridge to the world
    /// host (`swarm run --remote-agents` there).
    Agents(agents::AgentsArgs),
    /// The second process of `swarm bench`'s iceoryx2 hop floor (answers pings in --domain).
    #[command(hide = true)]
    FloorEcho(bench::FloorEchoArgs),
    /// The rate a service's samples are published at (like `ros2 topic hz`).
    Hz(hz::HzArgs),
    /// The bytes per second a service carries (like `ros2 topic bw`).
    Bw(bw::BwArgs),
    /// Draw a run in the browser: replay a run directory, or follow a live run (--live).
    View(view::ViewArgs),
    /// Print the shell completion script (e.g. `swarm completions bash > /etc/bash_completion.d/swarm`).
    Completions(completions::CompletionsArgs),
    /// Print the man page (roff; `swarm man | man -l -`).
    Man,
    /// Print or check a scenario.
    Scenario {
        #[command(subcommand)]
        cmd: scenario::ScenarioCmd,
    },
}

fn main() -> ExitCode {
    swarm_tools::live::init_tracing();
    let cmd = Cli::parse().cmd;
    let launches = matches!(&cmd, Cmd::Sweep(a) if a.processes);
    if !launches
        && !matches!(cmd, Cmd::Run(_) | Cmd::Agents(_) | Cmd::Soak(_) | Cmd::Bench(_) | Cmd::Record(_) | Cmd::View(_))
    {
        // no child process: a closed stdout may end us (the launchers do this once reaped)
        cli::exit::quiet_on_closed_stdout();
    }
    let result = match cmd {
        Cmd::Sim(a) => cli::sim::run(a),
        Cmd::Run(a) => cli::run::run(a),
        Cmd::Soak(a) => cli::soak::run(a),
        Cmd::Compare(a) => cli::compare::run(a),
        Cmd::Sweep(a) => cli::sweep::run(a),
        Cmd::Plot(a) => cli::plot::run(a),
        Cmd::Export(a) => cli::export::run(a),
        Cmd::Record(a) => cli::record::run(a),
        Cmd::List(a) => cli::list::run(a),
        Cmd::Echo(a) => cli::echo::run(a),
        Cmd::Contract(a) => cli::contract::run(a),
        Cmd::Report(a) => cli::report::run(a),
        Cmd::Bench(a) => cli::bench::run(a),
        Cmd::Bridge(a) => cli::bridge::run(a),
        Cmd::Agents(a) => cli::agents::run(a),
        Cmd::FloorEcho(a) => cli::bench::floor_echo(a),
        Cmd::Hz(a) => cli::hz::run(a),
        Cmd::Bw(a) => cli::bw::run(a),
        Cmd::View(a) => cli::view::run(a),
        Cmd::Completions(a) => cli::completions::completions(a, Cli::command()),
        Cmd::Man => cli::completions::man(Cli::command()),
        Cmd::Scenario { cmd } => cli::scenario::run(cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = cli::exit::code_of(&e);
            match e.downcast_ref::<cli::exit::ExitWith>() {
                Some(x) if x.message.is_empty() => {}
                // (a child's stderr is a log that may be on a full disk: never panic on it)
                Some(x) => drop(writeln!(std::io::stderr(), "swarm: {}", x.message)),
                None => drop(writeln!(std::io::stderr(), "swarm: error: {e}")),
            }
            ExitCode::from(code)
        }
    }
}
