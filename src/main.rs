//! The `uavdiag` command line.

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
    /// Show what a log contains and what the import makes of it.
    Inspect(uavdiag::telemetry::inspect::InspectArgs),
}

fn main() -> anyhow::Result<()> {
    uavdiag::logging::init();
    let cli = Cli::parse();
    match cli.command {
        Command::Inspect(args) => uavdiag::telemetry::inspect::run_cli(args),
    }
}
