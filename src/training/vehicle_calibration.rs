//! `uavdiag calibrate`: a vehicle profile ([`crate::model::vehicle_profile`])
//! from the vehicle's own healthy logs, against the same figures over
//! healthy simulated flights (the simulator's range the model was trained
//! on: its three profiles, both sensor domains).
//!
//! The figures are [`flight_stats`]'s robust median and spread over every
//! valid (armed, gap-free) tick, so a short fault or spike in a calibration
//! log does not move them; a fault long enough to move them moves a level
//! past [`crate::model::vehicle_profile::level_limit`], and the profile is refused.

use anyhow::{bail, Result};

use super::flight_stats::{flight_stats, VarStats};
use super::flights::{simulate_batch, SimBatch};
use crate::model::vehicle_profile::{MapKind, Stats, VarProfile, VehicleProfile};
use crate::series::FlightSeries;
use crate::sim::{Profile, SimDomain};
use crate::variables::{Var, N_VARS};

/// Fewer valid ticks than this over all calibration logs (60 s at 10 Hz) is
/// too little flight to know a vehicle by.
pub const MIN_TICKS: usize = 600;

/// The simulated flights the reference is measured on.
pub const REFERENCE_FLIGHTS: u64 = 24;
const REFERENCE_SEED: u64 = 5_000_000;
const REFERENCE_DURATION_S: f64 = 120.0;

/// The flights as one series, an invalid tick between two (no step across
/// logs), each cut to its first `fraction` of ticks.
pub fn joined(flights: &[FlightSeries], fraction: f64) -> FlightSeries {
    let rate_hz = flights.first().map_or(10.0, |f| f.rate_hz);
    let mut out = FlightSeries {
        rate_hz,
        t0_s: 0.0,
        samples: Vec::new(),
        valid: Vec::new(),
        source: String::new(),
    };
    for f in flights {
        let n = ((f.len() as f64) * fraction.clamp(0.0, 1.0)).round() as usize;
        if let Some(s) = f.samples.first() {
            out.samples.push(*s);
            out.valid.push(false);
        }
        out.samples.extend_from_slice(&f.samples[..n]);
        out.valid.extend_from_slice(&f.valid[..n]);
    }
    out
}

/// Median and spread per variable over the valid ticks of `series`.
pub fn measure(series: &FlightSeries, what: &str) -> Result<[Stats; N_VARS]> {
    let stats = flight_stats(series);
    if stats.valid_ticks < MIN_TICKS {
        bail!(
            "{what}: {} valid (armed, gap-free) ticks, at least {MIN_TICKS} are needed \
             ({:.0} s at {} Hz)",
            stats.valid_ticks,
            MIN_TICKS as f64 / series.rate_hz,
            series.rate_hz
        );
    }
    let mut out = [Stats {
        level: 0.0,
        spread: 1.0,
    }; N_VARS];
    for (k, v) in stats.vars.iter().enumerate() {
        let Some(VarStats { median, spread, .. }) = v else {
            bail!("{what}: no figures for {}", Var::ALL[k].name());
        };
        out[k] = Stats {
            level: *median,
            spread: *spread,
        };
    }
    // One spread for the four motors: the mixer's relative gains stay.
    let motors: Vec<usize> = Var::ALL
        .iter()
        .filter(|v| v.is_motor())
        .map(|v| v.index())
        .collect();
    let shared = motors.iter().map(|&k| out[k].spread).sum::<f64>() / motors.len() as f64;
    for k in motors {
        out[k].spread = shared;
    }
    Ok(out)
}

/// The simulator's figures, and what they were measured on.
pub fn reference(rate_hz: f64) -> Result<([Stats; N_VARS], String)> {
    let batch = SimBatch {
        seeds: REFERENCE_SEED..REFERENCE_SEED + REFERENCE_FLIGHTS,
        duration_s: REFERENCE_DURATION_S,
        profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
        rate_hz,
        domain: SimDomain::Mixed,
    };
    let flights = simulate_batch(&batch, false)?;
    let what = format!(
        "{REFERENCE_FLIGHTS} healthy simulated flights (seeds {}..{}, {REFERENCE_DURATION_S} s, \
         manual/mission/mixed, sensor domain mixed, {rate_hz} Hz)",
        batch.seeds.start, batch.seeds.end
    );
    Ok((measure(&joined(&flights, 1.0), "the simulator")?, what))
}

/// The profile of a vehicle measured as `vehicle` against `reference`.
pub fn profile(
    vehicle: &[Stats; N_VARS],
    reference: &[Stats; N_VARS],
    source: String,
    reference_source: String,
) -> VehicleProfile {
    let variables = Var::ALL
        .iter()
        .map(|&v| {
            let k = v.index();
            let p = VarProfile {
                map: MapKind::for_var(v),
                vehicle: vehicle[k],
                reference: reference[k],
            };
            (v.name().to_string(), p)
        })
        .collect();
    VehicleProfile {
        source,
        reference: reference_source,
        variables,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(n: usize, c1: f32) -> FlightSeries {
        let mut s = [0.1f32; N_VARS];
        s[Var::Az.index()] = -9.8;
        let samples: Vec<_> = (0..n)
            .map(|i| {
                let mut x = s;
                for (k, v) in x.iter_mut().enumerate() {
                    *v += 0.01 * ((i * (k + 3)) % 17) as f32;
                }
                x[Var::C1.index()] = c1 + ((i * 7) % 11) as f32;
                x[Var::C2.index()] = c1 + ((i * 5) % 31) as f32;
                x
            })
            .collect();
        FlightSeries {
            rate_hz: 10.0,
            t0_s: 0.0,
            valid: vec![true; n],
            samples,
            source: "t".into(),
        }
    }

    #[test]
    fn joined_cuts_each_flight_and_separates_them() {
        let j = joined(&[series(100, 1400.0), series(50, 1500.0)], 0.5);
        assert_eq!(j.len(), 1 + 50 + 1 + 25);
        assert_eq!(j.valid.iter().filter(|v| !**v).count(), 2);
        assert!(!j.valid[51]);
    }

    #[test]
    fn measure_shares_the_motor_spread_and_refuses_short_flights() {
        let m = measure(&series(800, 1400.0), "x").unwrap();
        let c = Var::ALL
            .iter()
            .filter(|v| v.is_motor())
            .map(|v| m[v.index()].spread);
        let spreads: Vec<f64> = c.collect();
        assert!(spreads.iter().all(|s| *s == spreads[0]), "{spreads:?}");
        assert!((m[Var::C1.index()].level - 1405.0).abs() < 1.0);
        let e = measure(&series(300, 1400.0), "short.bin")
            .unwrap_err()
            .to_string();
        assert!(e.contains("short.bin") && e.contains("600"), "{e}");
    }

    /// The simulator against itself: a profile that maps nothing away.
    #[test]
    fn the_reference_is_measured_and_a_profile_of_it_validates() {
        let (r, what) = reference(10.0).unwrap();
        assert!(what.contains("24 healthy simulated flights"), "{what}");
        assert!(
            (r[Var::Az.index()].level + 9.8).abs() < 0.5,
            "{:?}",
            r[Var::Az.index()]
        );
        assert!((1000.0..2000.0).contains(&r[Var::C1.index()].level));
        let p = profile(&r, &r, "sim".into(), what);
        p.validate().unwrap();
        for (k, (scale, offset)) in p.affine().iter().enumerate() {
            assert_eq!((*scale, *offset), (1.0, 0.0), "{k}");
        }
    }
}
