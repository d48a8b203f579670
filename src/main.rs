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
    Plot(uavdiag::cli::plot::PlotArgs),
    /// Ask a running uavdiag for its status over MAVLink and print it.
    Status(uavdiag::cli::status::StatusArgs),
    /// Show what a log contains and what the import makes of it.
    Inspect(uavdiag::cli::inspect::InspectArgs),
    /// Fly a simulated quadrotor and report (or record) its telemetry.
    Sim(uavdiag::cli::sim::SimArgs),
    /// Print the association graph (--model: the network's shapes and costs).
    Graph(uavdiag::cli::graph::GraphArgs),
    /// Build a labelled dataset from simulated flights and/or logs.
    Dataset(uavdiag::cli::train::BuildDatasetArgs),
    /// Train an STDGCN (the paper's Table 4 by default).
    Train(uavdiag::cli::train::TrainArgs),
    /// Evaluate a model on flights it never saw.
    Eval(uavdiag::cli::train::EvalArgs),
    /// Run the diagnosis daemon on a MAVLink link until SIGTERM/SIGINT.
    Run(uavdiag::cli::run::RunArgs),
    /// Diagnose a log offline (.tlog, .bin, .log): a timeline of diagnoses.
    Diagnose(uavdiag::cli::diagnose::DiagnoseArgs),
    /// Re-send a recorded log (.tlog, DataFlash .bin/.log) with its original timing, optionally faulted.
    Replay(uavdiag::cli::replay::ReplayArgs),
    /// See it work: a simulated vehicle and the daemon on loopback, faults injected, scored.
    Demo(uavdiag::cli::demo::DemoArgs),
    /// Measure a vehicle from its healthy logs: a profile for run/diagnose/eval --vehicle.
    Calibrate(uavdiag::cli::calibrate::CalibrateArgs),
    /// Fly a real autopilot (ArduPilot SITL) through a seeded flight and record it as a .tlog.
    Record(uavdiag::cli::record::RecordArgs),
}

fn main() -> ExitCode {
    uavdiag::model::alloc_tuning::keep_large_allocations();
    let cli = Cli::parse();
    // The demo prints its own timeline: its parts log only warnings unless
    // RUST_LOG says otherwise (set before any thread exists).
    if matches!(cli.command, Command::Demo(_)) && std::env::var_os("RUST_LOG").is_none() {
        std::env::set_var("RUST_LOG", "warn");
    }
    uavdiag::cli::logging::init();
    let result = match cli.command {
        Command::Plot(args) => uavdiag::cli::plot::run_cli(args),
        Command::Status(args) => uavdiag::cli::status::run_cli(args),
        Command::Inspect(args) => uavdiag::cli::inspect::run_cli(args),
        Command::Sim(args) => uavdiag::cli::sim::run_cli(args),
        Command::Graph(args) => uavdiag::cli::graph::run_cli(args),
        Command::Dataset(args) => uavdiag::cli::train::run_dataset(args),
        Command::Train(args) => uavdiag::cli::train::run_train(args),
        Command::Eval(args) => uavdiag::cli::train::run_eval(args),
        Command::Run(args) => uavdiag::cli::run::run_cli(args),
        Command::Diagnose(args) => uavdiag::cli::diagnose::run_cli(args),
        Command::Replay(args) => uavdiag::cli::replay::run_cli(args),
        Command::Demo(args) => uavdiag::cli::demo::run_cli(args),
        Command::Calibrate(args) => uavdiag::cli::calibrate::run_cli(args),
        Command::Record(args) => uavdiag::cli::record::run_cli(args),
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
