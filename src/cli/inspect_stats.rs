//! `uavdiag inspect FILE --stats`: each variable's level, spread and
//! tick-to-tick noise on the log's valid (armed) ticks, beside their range
//! over simulated flights, and which figures fall outside it.

use std::fmt::Write as _;

use anyhow::Result;
use serde::Serialize;

use crate::series::FlightSeries;
use crate::sim::{Profile, SimDomain};
use crate::training::flight_stats::{
    flight_stats, outside, stats_range, FlightStats, StatsRange, FIGURES,
};
use crate::training::flights::{mark_disarmed_invalid, simulate_batch, SimBatch};
use crate::variables::Var;

/// The simulated flights the log is set beside.
#[derive(Debug, Clone, clap::Args)]
pub struct SimRangeArgs {
    /// With --stats: simulated flights for the range (profiles manual,
    /// mission and mixed in turn; each seed a new airframe).
    #[arg(long, default_value_t = 12)]
    pub sim_flights: u64,
    /// With --stats: the first seed of those flights.
    #[arg(long, default_value_t = 10_000)]
    pub sim_seed: u64,
    /// With --stats: their duration in seconds.
    #[arg(long, default_value_t = 120.0)]
    pub sim_duration: f64,
    /// With --stats: their sensor range (`nominal`, `fitted` or `mixed`).
    #[arg(long, default_value_t = SimDomain::Nominal)]
    pub sim_domain: SimDomain,
}

/// A log's figures and the simulator's range.
#[derive(Debug, Clone, Serialize)]
pub struct LogStats {
    pub log: FlightStats,
    pub sim: StatsRange,
    pub sim_seeds: [u64; 2],
    pub sim_duration_s: f64,
    pub sim_domain: SimDomain,
    /// "variable: figure above|below (…), …", one per variable with a
    /// figure outside the range.
    pub outside: Vec<String>,
}

/// The figures of `series` (disarmed ticks left out, as training and
/// evaluation leave them out) and of the simulated flights of `args`.
pub fn log_stats(
    mut series: FlightSeries,
    armed: Option<&[Option<bool>]>,
    args: &SimRangeArgs,
) -> Result<LogStats> {
    anyhow::ensure!(args.sim_flights > 0, "--sim-flights must be at least 1");
    mark_disarmed_invalid(&mut series, armed);
    let log = flight_stats(&series);
    let batch = SimBatch {
        seeds: args.sim_seed..args.sim_seed + args.sim_flights,
        duration_s: args.sim_duration,
        profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
        rate_hz: series.rate_hz,
        domain: args.sim_domain,
    };
    let sim_flights: Vec<FlightStats> = simulate_batch(&batch, false)?
        .iter()
        .map(flight_stats)
        .collect();
    let sim = stats_range(&sim_flights);
    let mut out = Vec::new();
    for v in Var::ALL {
        let (Some(s), Some(r)) = (log.vars[v as usize], sim.vars[v as usize]) else {
            continue;
        };
        let mut figures = Vec::new();
        for (f, (x, range)) in s.figures().into_iter().zip(r).enumerate() {
            // A heading's level says where the vehicle pointed, nothing of
            // the sensor: only yaw's spread and step compare.
            if v == Var::Yaw && f < 3 {
                continue;
            }
            if let Some(o) = outside(x, range) {
                figures.push(format!("{} {o}", FIGURES[f]));
            }
        }
        if !figures.is_empty() {
            out.push(format!("{v}: {}", figures.join(", ")));
        }
    }
    Ok(LogStats {
        log,
        sim,
        sim_seeds: [batch.seeds.start, batch.seeds.end - 1],
        sim_duration_s: args.sim_duration,
        sim_domain: args.sim_domain,
        outside: out,
    })
}

/// The figures as a table for a person.
pub fn render(s: &LogStats) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "stats:    {} of {} ticks valid (armed, no gap) at {} Hz; [range] over {} simulated flights (seeds {}..={}; manual, mission, mixed; {} s; {} sensors)",
        s.log.valid_ticks, s.log.ticks, s.log.rate_hz, s.sim.flights, s.sim_seeds[0], s.sim_seeds[1], s.sim_duration_s, s.sim_domain
    );
    let _ = writeln!(
        o,
        "  {:<10} {:<7} {:<31} {:<31} {:<31} stuck share [sim]",
        "variable", "unit", "median [sim]", "spread [sim]", "step/tick [sim]"
    );
    for v in Var::ALL {
        let k = v as usize;
        let cell = |f: usize| match (s.log.vars[k], s.sim.vars[k]) {
            (Some(x), Some(r)) => format!(
                "{} [{}, {}]",
                sig(x.figures()[f]),
                sig(r[f][0]),
                sig(r[f][1])
            ),
            (Some(x), None) => sig(x.figures()[f]),
            (None, _) => "-".into(),
        };
        let _ = writeln!(
            o,
            "  {:<10} {:<7} {:<31} {:<31} {:<31} {}",
            v.name(),
            v.info().unit,
            cell(1),
            cell(3),
            cell(4),
            cell(5)
        );
    }
    if s.outside.is_empty() {
        let _ = writeln!(o, "  every figure inside the simulator's range");
    } else {
        let _ = writeln!(
            o,
            "  outside the simulator's range ({} variables; p01/p99 are the 1st/99th percentiles):",
            s.outside.len()
        );
        for line in &s.outside {
            let _ = writeln!(o, "    {line}");
        }
    }
    o
}

/// Four significant digits; what is below 0.001 in magnitude, as 4.1e-6.
fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    if x.abs() < 1e-3 {
        return format!("{x:.1e}");
    }
    let decimals = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_significant_digits() {
        assert_eq!(sig(1523.14), "1523");
        assert_eq!(sig(0.0123456), "0.01235");
        assert_eq!(sig(-2.5), "-2.500");
        assert_eq!(sig(0.0), "0");
        assert_eq!(sig(0.00000409), "4.1e-6");
    }

    #[test]
    fn a_simulated_flight_sits_inside_a_range_that_contains_it() {
        let args = SimRangeArgs {
            sim_flights: 3,
            sim_seed: 40,
            sim_duration: 40.0,
            sim_domain: SimDomain::Nominal,
        };
        let batch = SimBatch {
            seeds: 41..42,
            duration_s: 40.0,
            profiles: vec![Profile::Mission],
            rate_hz: 10.0,
            domain: SimDomain::Nominal,
        };
        // Seed 41 is the second flight of the range (Mission): its figures
        // lie within it by construction.
        let series = simulate_batch(&batch, false).unwrap().remove(0);
        let s = log_stats(series, None, &args).unwrap();
        assert!(s.outside.is_empty(), "{:?}", s.outside);
        let text = render(&s);
        assert!(text.contains("every figure inside"), "{text}");
        assert!(text.contains("roll_rate"), "{text}");

        // Doubled gyro noise is flagged on the gyro's step.
        let mut series = simulate_batch(&batch, false).unwrap().remove(0);
        let k = Var::RollRate as usize;
        for (i, s) in series.samples.iter_mut().enumerate() {
            s[k] += if i % 2 == 0 { 0.2 } else { -0.2 };
        }
        let s = log_stats(series, None, &args).unwrap();
        assert!(
            s.outside
                .iter()
                .any(|l| l.starts_with("roll_rate:") && l.contains("step above")),
            "{:?}",
            s.outside
        );
    }
}
