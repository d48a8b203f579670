//! The fitted simulator domain (issue 14, part 3) against the real logs:
//! the tick-to-tick noise of the gyros and accelerometers that
//! `inspect --stats` measures on every real log falls inside the range of
//! fitted simulated flights, where the nominal simulator leaves most of
//! them outside.

mod common;

use common::data::real;
use uavdiag::logs::import::ImportConfig;
use uavdiag::sim::{Profile, SimDomain};
use uavdiag::training::flight_stats::{
    flight_stats, outside, stats_range, FlightStats, StatsRange,
};
use uavdiag::training::flights::{from_log, simulate_batch, SimBatch};
use uavdiag::variables::Var;

/// The real logs with armed flight at 10 Hz (the 3.1.1 text log has 137
/// armed ticks with motor outputs that never change; the 3.1.3 log has no
/// motor outputs).
const LOGS: [&str; 10] = [
    "dronekit_flight_replay_2015-07-05_quad.tlog",
    "dronekit-la-testdata_log171_pixhawk_ekfcheck_flip_quad.bin",
    "erlerobot_erlebrain3_stab_althold_quad.bin",
    "erlerobot_erlebrain_22_highvibe_clipping_quad.bin",
    "erlerobot_erlebrain_24_normalvibe_quad.bin",
    "erlerobot_pxf_103_loiter_rtl_crashcheck_quad.bin",
    "erlerobot_pxf_218_loiter_auto_rtl_quad.bin",
    "erlerobot_pxf_25_repeated_gpsglitch_baroerr_quad.bin",
    "forum_log_0038_mechanical_failure_quad.bin",
    "spark404-dataflashlog_rtl_land_segment_highvibeZ_quad.bin",
];

/// The IMU variables whose noise the domain widens.
const IMU: [Var; 6] = [
    Var::RollRate,
    Var::PitchRate,
    Var::YawRate,
    Var::Ax,
    Var::Ay,
    Var::Az,
];

/// The step figure (robust σ of the tick-to-tick change) in FIGURES order.
const STEP: usize = 4;

fn sim_range(domain: SimDomain) -> StatsRange {
    let batch = SimBatch {
        seeds: 10_000..10_024,
        duration_s: 120.0,
        profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
        rate_hz: 10.0,
        domain,
    };
    let flights: Vec<FlightStats> = simulate_batch(&batch, false)
        .unwrap()
        .iter()
        .map(flight_stats)
        .collect();
    stats_range(&flights)
}

/// (log, variable, step, range) of every IMU step outside `range`.
fn outside_steps(
    logs: &[(&str, FlightStats)],
    range: &StatsRange,
) -> Vec<(String, Var, f64, [f64; 2])> {
    let mut out = Vec::new();
    for (name, s) in logs {
        for v in IMU {
            let (Some(x), Some(r)) = (s.vars[v as usize], range.vars[v as usize]) else {
                continue;
            };
            if outside(x.step, r[STEP]).is_some() {
                out.push((name.to_string(), v, x.step, r[STEP]));
            }
        }
    }
    out
}

#[test]
fn fitted_sensors_cover_every_real_logs_imu_noise() {
    let cfg = ImportConfig::default();
    let logs: Vec<(&str, FlightStats)> = LOGS
        .iter()
        .map(|name| (*name, flight_stats(&from_log(&real(name), &cfg).unwrap())))
        .collect();
    let (nominal_range, fitted_range) =
        (sim_range(SimDomain::Nominal), sim_range(SimDomain::Fitted));
    for v in IMU {
        let r = |s: &StatsRange| s.vars[v as usize].map(|r| r[STEP]);
        let real: Vec<f64> = logs
            .iter()
            .filter_map(|(_, s)| s.vars[v as usize].map(|x| x.step))
            .collect();
        let lo = real.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = real.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        println!(
            "{v:?} step: nominal {:?}, fitted {:?}, real {lo:.3}..{hi:.3}",
            r(&nominal_range),
            r(&fitted_range)
        );
    }
    let nominal = outside_steps(&logs, &nominal_range);
    let fitted = outside_steps(&logs, &fitted_range);
    println!("outside nominal: {}", nominal.len());
    for o in &nominal {
        println!("  {o:?}");
    }
    println!("outside fitted: {fitted:?}");
    // The gap the domain is for: most logs have IMU noise the nominal
    // simulator never makes.
    let logs_outside: std::collections::BTreeSet<&String> = nominal.iter().map(|o| &o.0).collect();
    assert!(logs_outside.len() >= 8, "{nominal:?}");
    assert!(
        fitted.is_empty(),
        "IMU steps outside the fitted range: {fitted:?}"
    );
}
