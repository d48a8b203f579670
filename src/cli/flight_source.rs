//! The options every training and evaluation command shares: where the
//! healthy flights come from, and how windows are cut from them.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::cli::inspect::ImportArgs;
use crate::series::FlightSeries;
use crate::sim::{Profile, SimDomain};
use crate::training::dataset::{DatasetConfig, Protocol};
use crate::training::flights::{self, SimBatch};

/// Where healthy flights come from.
#[derive(Args, Debug, Clone)]
pub struct FlightSource {
    /// Simulated flights to fly (one random airframe each).
    #[arg(long, default_value_t = 40)]
    pub flights: u64,
    /// First simulator seed; flights use seeds seed..seed+flights.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Length of each simulated flight (s).
    #[arg(long, default_value_t = 240.0)]
    pub duration: f64,
    /// Profiles flown in turn.
    #[arg(long, value_delimiter = ',', default_value = "manual,mission,mixed")]
    pub profiles: Vec<String>,
    /// Sensor range of the simulated flights: `nominal` (the simulator's
    /// own) or `fitted` (noise and vibration widened to cover the real logs
    /// measured by `inspect --stats`) or `mixed` (each flight one or the
    /// other); src/sim/domain.rs.
    #[arg(long, default_value_t = SimDomain::Nominal)]
    pub sim_domain: SimDomain,
    /// Real logs (.tlog, .bin, .log) to use as more healthy flights.
    #[arg(long = "log")]
    pub logs: Vec<PathBuf>,
    /// Flights saved by `uavdiag dataset` (a folder of CSV files).
    #[arg(long)]
    pub data: Option<PathBuf>,
    #[command(flatten)]
    pub import: ImportArgs,
}

impl FlightSource {
    /// Tick rate (Hz) of the series (`--rate`, shared with log import).
    pub fn rate(&self) -> f64 {
        self.import.config().resample.rate_hz
    }

    /// The profiles flown, parsed.
    pub fn profiles(&self) -> Result<Vec<Profile>> {
        self.profiles.iter().map(|p| parse_profile(p)).collect()
    }

    pub fn load(&self, progress: bool) -> Result<Vec<FlightSeries>> {
        let mut out = Vec::new();
        if let Some(dir) = &self.data {
            let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
                .with_context(|| format!("reading {}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "csv"))
                .collect();
            paths.sort();
            for p in paths {
                out.push(crate::logs::series_csv::read_csv(&p)?);
            }
        } else if self.flights > 0 {
            let profiles = self.profiles()?;
            let batch = SimBatch {
                seeds: self.seed..self.seed + self.flights,
                duration_s: self.duration,
                profiles,
                rate_hz: self.rate(),
                domain: self.sim_domain,
            };
            out.extend(flights::simulate_batch(&batch, progress)?);
        }
        let import_cfg = self.import.config();
        for log in &self.logs {
            out.push(flights::from_log(log, &import_cfg)?);
        }
        if out.is_empty() {
            bail!("no flights: give --flights N, --data DIR or --log FILE");
        }
        Ok(out)
    }

    pub(crate) fn describe(&self) -> String {
        let mut d = Vec::new();
        if let Some(dir) = &self.data {
            d.push(format!("flights from {}", dir.display()));
        } else if self.flights > 0 {
            d.push(format!(
                "{} simulated flights (seeds {}..{}, {} s, profiles {}, random airframes)",
                self.flights,
                self.seed,
                self.seed + self.flights,
                self.duration,
                self.profiles.join("/")
            ));
        }
        for l in &self.logs {
            d.push(l.display().to_string());
        }
        d.join("; ")
    }
}

fn parse_profile(s: &str) -> Result<Profile> {
    Ok(match s.trim() {
        "manual" => Profile::Manual,
        "mission" => Profile::Mission,
        "mixed" => Profile::Mixed,
        "hover" => Profile::Hover,
        other => bail!("unknown profile '{other}' (expected manual, mission, mixed or hover)"),
    })
}

/// Dataset options shared by train and eval.
#[derive(Args, Debug, Clone)]
pub struct DatasetArgs {
    #[arg(long, value_enum, default_value_t = Protocol::Onboard)]
    pub protocol: Protocol,
    /// Stride between faulty windows (default: the protocol's).
    #[arg(long)]
    pub stride: Option<usize>,
    /// Stride between healthy windows (default: the protocol's).
    #[arg(long)]
    pub healthy_stride: Option<usize>,
    /// Faulty copies of each flight (onboard protocol).
    #[arg(long)]
    pub faults_per_flight: Option<usize>,
    /// Seed of fault placement.
    #[arg(long, default_value_t = 1)]
    pub fault_seed: u64,
    /// Fault magnitude, 1 being the paper's (bias k·std, drift slope
    /// k·0.01, lock at k·std, scale ×(1+0.2k)): K, or LO..HI drawn per fault
    /// (onboard protocol). SITL's SIM_ faults of the tests are 5-15× std.
    #[arg(long, value_name = "K|LO..HI", default_value = "1", value_parser = parse_magnitude)]
    pub magnitude: (f64, f64),
}

/// `K` or `LO..HI`, 0 < LO <= HI <= 100.
fn parse_magnitude(s: &str) -> Result<(f64, f64), String> {
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .map_err(|_| format!("'{t}' is not a number (expected K or LO..HI, e.g. 1..4)"))
    };
    let (lo, hi) = match s.split_once("..") {
        Some((a, b)) => (num(a)?, num(b)?),
        None => {
            let k = num(s)?;
            (k, k)
        }
    };
    if !(lo > 0.0 && lo <= hi && hi <= 100.0) {
        return Err(format!("'{s}': need 0 < LO <= HI <= 100"));
    }
    Ok((lo, hi))
}

impl DatasetArgs {
    pub(crate) fn config(&self) -> DatasetConfig {
        let mut c = DatasetConfig::for_protocol(self.protocol);
        if let Some(s) = self.stride {
            c.stride = s;
        }
        if let Some(s) = self.healthy_stride {
            c.healthy_stride = s;
        }
        if let Some(f) = self.faults_per_flight {
            c.faults_per_flight = f;
        }
        c.seed = self.fault_seed;
        c.magnitude = self.magnitude;
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_magnitude_is_one_number_or_a_range() {
        assert_eq!(parse_magnitude("1"), Ok((1.0, 1.0)));
        assert_eq!(parse_magnitude("1..4"), Ok((1.0, 4.0)));
        for bad in ["0", "4..1", "x", "1..", "-1..2", "1..200"] {
            assert!(parse_magnitude(bad).is_err(), "{bad}");
        }
    }
}
