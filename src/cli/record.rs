//! `uavdiag record --autopilot PATH --out flight.tlog`: fly a real
//! autopilot (ArduPilot Copter SITL) through a seeded GUIDED flight and
//! record its telemetry as a `.tlog`, with `flight.json` beside it saying
//! what was flown (see `autopilot::record`). `--flights N --out DIR` records
//! seeds SEED..SEED+N as `DIR/sitl-SEED.tlog`. `--fault` sets SIM_ faults.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use crate::autopilot::record::{record, RecordPlan};
use crate::autopilot::sidecar;
use crate::autopilot::sim_fault::SimFault;

#[derive(Args, Debug, Clone)]
pub struct RecordArgs {
    /// An ArduCopter SITL binary (`copter.parm` beside it), e.g.
    /// ../shared/sitl/arducopter.
    #[arg(long)]
    pub autopilot: PathBuf,
    /// The .tlog to write; with --flights above 1, a directory.
    #[arg(long)]
    pub out: PathBuf,
    /// The flight plan's seed (legs, heights, wind).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How many flights, seeds SEED, SEED+1, …
    #[arg(long, default_value_t = 1)]
    pub flights: u64,
    /// Vehicle seconds flown after the take-off, before landing.
    #[arg(long, default_value_t = 120.0)]
    pub duration: f64,
    /// SITL's speed-up over the wall clock.
    #[arg(long, default_value_t = 5.0)]
    pub speedup: f64,
    /// A SIM_ fault, NAME=VALUE@AT[+FOR] (vehicle seconds after the take-off),
    /// e.g. SIM_GYR1_BIAS_X=0.2@60+30. Repeatable.
    #[arg(long = "fault")]
    pub faults: Vec<SimFault>,
}

pub fn run_cli(args: RecordArgs) -> Result<()> {
    anyhow::ensure!(
        args.duration.is_finite() && args.duration > 0.0,
        "--duration must be positive, got {}",
        args.duration
    );
    anyhow::ensure!(
        args.speedup.is_finite() && (0.1..=50.0).contains(&args.speedup),
        "--speedup must be in 0.1..=50, got {}",
        args.speedup
    );
    anyhow::ensure!(args.flights >= 1, "--flights must be at least 1");
    if args.flights > 1 {
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    for seed in args.seed..args.seed + args.flights {
        let out = if args.flights > 1 {
            args.out.join(format!("sitl-{seed}.tlog"))
        } else {
            args.out.clone()
        };
        let plan = RecordPlan {
            autopilot: args.autopilot.clone(),
            speedup: args.speedup,
            seed,
            airborne_s: args.duration,
            faults: args.faults.clone(),
            out: out.clone(),
        };
        let mut say = |s: &str| eprintln!("seed {seed}: {s}");
        let summary = rt.block_on(record(&plan, &mut say))?;
        println!(
            "{}: {} frames, armed {:.1}–{:.1} s vehicle time, {} fault(s); {}",
            out.display(),
            summary.frames,
            f64::from(summary.armed_ms) / 1000.0,
            f64::from(summary.landed_ms) / 1000.0,
            summary.faults.len(),
            sidecar::path_of(&out).display()
        );
    }
    Ok(())
}
