//! `swarm`: run, compare and inspect swarm scenarios. A thin binary: [`cli`] parses each
//! sub-command and calls the library crate that does the work (`swarm-sim`, `swarm-launch`,
//! `swarm-record`, `swarm-live`, `swarm-analysis`, `swarm-hil`, `swarm-bridge`).

mod cli;

fn main() -> std::process::ExitCode {
    cli::command::main()
}
