//! The `uavdiag` command line.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "uavdiag",
    version,
    about = "Onboard sensor-fault diagnosis for multicopters (STDGCN over MAVLink)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    // Each subcommand's arguments and body live in its own module; add one
    // line here per subcommand.
    /// Draw a flight CSV as PNG: 16 panels, injected faults shaded.
    Plot(uavdiag::plot::PlotArgs),
    /// Ask a running uavdiag for its status over MAVLink and print it.
    Status(uavdiag::diagnosis::client::StatusArgs),
    /// Show what a log contains and what the import makes of it.
    Inspect(uavdiag::telemetry::inspect::InspectArgs),
    /// Fly a simulated quadrotor and report (or record) its telemetry.
    Sim(uavdiag::sim::cli::SimArgs),
    /// Print the association graph (--model: the network's shapes and costs).
    Graph(uavdiag::graph::GraphArgs),
    /// Re-send a recorded .tlog with its original timing, optionally faulted.
    Replay(uavdiag::vehicle::replay::ReplayArgs),
}

fn main() -> ExitCode {
    uavdiag::logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Plot(args) => uavdiag::plot::run_cli(args),
        Command::Status(args) => uavdiag::diagnosis::client::run_cli(args),
        Command::Inspect(args) => uavdiag::telemetry::inspect::run_cli(args),
        Command::Sim(args) => uavdiag::sim::cli::run_cli(args),
        Command::Graph(args) => uavdiag::graph::run_cli(args),
        Command::Replay(args) => uavdiag::vehicle::replay::run_cli(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The whole context chain on one line, without a backtrace:
            // this is for an operator, not a debugger.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
