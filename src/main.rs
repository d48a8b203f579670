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
    /// Draw a flight CSV as PNG: 16 panels, injected faults shaded.
    Plot(uavdiag::plot::PlotArgs),
}

fn main() -> anyhow::Result<()> {
    uavdiag::logging::init();
    let cli = Cli::parse();
    match cli.command {
        Command::Plot(args) => uavdiag::plot::run_cli(args),
    }
}
