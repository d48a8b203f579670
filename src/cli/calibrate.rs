//! `uavdiag calibrate LOG… --out vehicle.toml`: a vehicle profile from the
//! vehicle's healthy logs (see `model::vehicle_profile`), printed as a
//! table and written as TOML for `run`, `diagnose` and `eval --vehicle`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::inspect::ImportArgs;
use crate::training::flights::from_log;
use crate::training::vehicle_calibration::{joined, measure, profile, reference};
use crate::variables::Var;

#[derive(Args, Debug, Clone)]
pub struct CalibrateArgs {
    /// Healthy logs of one vehicle (.tlog, .bin, .log); their armed,
    /// gap-free ticks are measured together.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// Where to write the profile (TOML).
    #[arg(long)]
    pub out: PathBuf,
    /// Use only the first fraction of each log (0..1]: calibrate on the
    /// start of a flight, evaluate on the rest.
    #[arg(long, default_value_t = 1.0)]
    pub first_fraction: f64,
    #[command(flatten)]
    pub import: ImportArgs,
}

pub fn run_cli(args: CalibrateArgs) -> Result<()> {
    anyhow::ensure!(
        args.first_fraction > 0.0 && args.first_fraction <= 1.0,
        "--first-fraction must be in (0, 1], got {}",
        args.first_fraction
    );
    let import_cfg = args.import.config();
    let flights = args
        .logs
        .iter()
        .map(|p| from_log(p, &import_cfg))
        .collect::<Result<Vec<_>>>()?;
    let names: Vec<String> = args.logs.iter().map(|p| p.display().to_string()).collect();
    let series = joined(&flights, args.first_fraction);
    let valid = series.valid.iter().filter(|v| **v).count();
    let vehicle = measure(&series, &names.join(", "))?;
    let rate = import_cfg.resample.rate_hz;
    let (reference, reference_source) = reference(rate)?;
    let source = format!(
        "{} ({valid} valid ticks at {rate} Hz{})",
        names.join(", "),
        if args.first_fraction < 1.0 {
            format!(", first {} of each", args.first_fraction)
        } else {
            String::new()
        }
    );
    let p = profile(&vehicle, &reference, source, reference_source);
    println!(
        "{:<11} {:>12} {:>12} {:>12} {:>12}  map",
        "variable", "level", "sim level", "spread", "sim spread"
    );
    for v in Var::ALL {
        let e = &p.variables[v.name()];
        println!(
            "{:<11} {:>12.4} {:>12.4} {:>12.4} {:>12.4}  {:?}",
            v.name(),
            e.vehicle.level,
            e.reference.level,
            e.vehicle.spread,
            e.reference.spread,
            e.map
        );
    }
    p.validate()
        .map_err(|e| anyhow::anyhow!("refused, nothing written: {e}"))?;
    std::fs::write(&args.out, p.to_toml())
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
