//! `uavdiag eval --baseline`: fit the baseline on its own simulated flights,
//! cut into windows by the eval's own dataset options, so that it and the
//! models are scored on exactly the same windows.

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::cli::flight_source::FlightSource;
use crate::training::baseline::{Baseline, BaselineConfig};
use crate::training::dataset::{Dataset, DatasetConfig};

#[derive(Args, Debug, Clone)]
pub struct BaselineArgs {
    /// Also fit the feature baseline (gradient-boosted trees on window
    /// statistics and physics residuals) and score it on the same windows.
    #[arg(long)]
    pub baseline: bool,
    /// Simulated flights the baseline is fitted on (seeds
    /// baseline-seed..baseline-seed+N; keep them apart from the eval seeds).
    #[arg(long, default_value_t = 40)]
    pub baseline_flights: u64,
    #[arg(long, default_value_t = 0)]
    pub baseline_seed: u64,
    /// Length of each of the baseline's flights (s).
    #[arg(long, default_value_t = 120.0)]
    pub baseline_duration: f64,
    /// Seed of fault placement on the baseline's flights (not the eval's, so
    /// that flight i of each set does not get the same faults).
    #[arg(long, default_value_t = 0)]
    pub baseline_fault_seed: u64,
    /// Boosting rounds of each one-vs-rest booster.
    #[arg(long, default_value_t = 150)]
    pub baseline_rounds: usize,
}

impl BaselineArgs {
    /// The baseline's flights: the eval's source (profiles, rate, import)
    /// with the baseline's seeds and length, and no logs or saved data.
    fn source(&self, eval: &FlightSource) -> FlightSource {
        FlightSource {
            flights: self.baseline_flights,
            seed: self.baseline_seed,
            duration: self.baseline_duration,
            logs: Vec::new(),
            data: None,
            ..eval.clone()
        }
    }
}

/// Fit the baseline for an eval whose flights are `eval` and whose windows
/// are cut by `windows`.
pub fn fit_for_eval(
    args: &BaselineArgs,
    eval: &FlightSource,
    windows: &DatasetConfig,
) -> Result<Baseline> {
    if args.baseline_flights == 0 {
        bail!("--baseline-flights must be > 0");
    }
    if eval.data.is_none()
        && eval.flights > 0
        && args.baseline_seed < eval.seed + eval.flights
        && eval.seed < args.baseline_seed + args.baseline_flights
    {
        bail!(
            "the baseline's seeds {}..{} overlap the eval's {}..{}: it would be scored on flights it was fitted on",
            args.baseline_seed,
            args.baseline_seed + args.baseline_flights,
            eval.seed,
            eval.seed + eval.flights
        );
    }
    let source = args.source(eval);
    let flights = source
        .load(true)
        .context("the baseline's training flights")?;
    let cfg = DatasetConfig {
        seed: args.baseline_fault_seed,
        ..windows.clone()
    };
    let ds = Dataset::build(&flights, &cfg)?;
    let ex = &ds.examples;
    let fit_cfg = BaselineConfig {
        rounds: args.baseline_rounds,
        seed: args.baseline_seed,
        ..BaselineConfig::default()
    };
    let baseline = Baseline::fit(&ds, ex, source.rate(), &fit_cfg)?;
    println!(
        "baseline: fitted on {} windows of {} ({:.1} s fitting the boosters; classes {:?})",
        ex.len(),
        source.describe(),
        baseline.fit_seconds,
        ds.class_counts()
    );
    Ok(baseline)
}
