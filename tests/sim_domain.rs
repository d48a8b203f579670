//! The fitted simulator domain (issue 14, part 3) against the real logs:
//!
//! - the tick-to-tick noise of the gyros and accelerometers that
//!   `inspect --stats` measures on every real log falls inside the range of
//!   fitted simulated flights, where the nominal simulator leaves most of
//!   them outside;
//! - every real log's telemetry timing (rate, jitter, drops, duplicates and
//!   repeats per group, as `telemetry::timing` measures it) falls inside
//!   what the fitted draws make, and each fitted flight's timing, measured
//!   the same way, is what it drew;
//! - the share of ticks where an angular acceleration equals its previous
//!   tick ("stuck": an IMU stream slower than the ticks) of every real log
//!   falls inside the range of fitted flights (the stuck shares of all 16
//!   variables are printed).
//!
//! The flights are flown once and shared by the tests.

mod common;

use std::sync::OnceLock;

use common::data::real;
use uavdiag::logs::import::{import_file, ImportConfig};
use uavdiag::sim::domain::{
    TelemetryTiming, FITTED_DROP, FITTED_FAST_JITTER, FITTED_FAST_RATE_HZ, FITTED_LINK_JITTER,
    FITTED_LINK_RATE_HZ, FITTED_LINK_SHARE, FITTED_REPEAT_ATTITUDE, FITTED_REPEAT_IMU,
    FITTED_REPEAT_PWM,
};
use uavdiag::sim::mavlink_out::Stream;
use uavdiag::sim::{domain_draws, Profile, SimDomain};
use uavdiag::telemetry::resample::Group;
use uavdiag::telemetry::timing::{GroupTiming, StreamTimings};
use uavdiag::training::flight_stats::{
    flight_stats, outside, stats_range, stuck_shares, FlightStats, StatsRange,
};
use uavdiag::training::flights::{from_log, simulate_with_report, SimBatch};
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

/// The variables whose stuck share comes of the IMU stream's rate: the
/// angular accelerations, the backward difference of rates that lie on one
/// straight line between two observations when the stream is slower than the
/// ticks. Where a measured value itself repeats (motor outputs at idle or at
/// a limit, DataFlash attitudes at their 0.01° on a vehicle at rest, a tlog's
/// rates in whole mrad/s), its share comes of how long the vehicle sat armed
/// and still, which the domain does not draw: those are printed, not checked.
const FROM_RATE: [Var; 3] = [Var::RollAcc, Var::PitchAcc, Var::YawAcc];

/// The groups whose timing the domain draws, with a stream of each (the
/// gyro stands for the IMU: the accelerations come in the same messages).
const TIMED: [(Group, Stream); 3] = [
    (Group::Pwm, Stream::ServoOutputRaw),
    (Group::Attitude, Stream::Attitude),
    (Group::Gyro, Stream::RawImu),
];

/// The step figure (robust σ of the tick-to-tick change) in FIGURES order.
const STEP: usize = 4;

/// One flight's (or log's) figures.
struct Measured {
    name: String,
    stats: FlightStats,
    stuck: Vec<Option<f64>>,
    timing: StreamTimings,
    /// A simulated flight's drawn timing (`None`: nominal, or a real log).
    drawn: Option<TelemetryTiming>,
}

fn fly(domain: SimDomain) -> Vec<Measured> {
    let batch = SimBatch {
        seeds: 10_000..10_024,
        duration_s: 120.0,
        profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
        rate_hz: 10.0,
        domain,
    };
    let import_cfg = batch.import_config();
    batch
        .configs()
        .map(|cfg| {
            let (seed, domain) = (cfg.seed, cfg.domain);
            let (series, report) = simulate_with_report(cfg, &import_cfg).unwrap();
            Measured {
                name: format!("seed {seed}"),
                stats: flight_stats(&series),
                stuck: stuck_shares(&series),
                timing: report.timing,
                drawn: domain_draws(seed, domain).1,
            }
        })
        .collect()
}

fn nominal() -> &'static [Measured] {
    static FLIGHTS: OnceLock<Vec<Measured>> = OnceLock::new();
    FLIGHTS.get_or_init(|| fly(SimDomain::Nominal))
}

fn fitted() -> &'static [Measured] {
    static FLIGHTS: OnceLock<Vec<Measured>> = OnceLock::new();
    FLIGHTS.get_or_init(|| fly(SimDomain::Fitted))
}

fn logs() -> &'static [Measured] {
    static LOGS_MEASURED: OnceLock<Vec<Measured>> = OnceLock::new();
    LOGS_MEASURED.get_or_init(|| {
        let cfg = ImportConfig::default();
        LOGS.iter()
            .map(|name| {
                // The series with its disarmed ticks left out, and the report.
                let series = from_log(&real(name), &cfg).unwrap();
                let (_, report) = import_file(&real(name), &cfg).unwrap();
                Measured {
                    name: name.to_string(),
                    stats: flight_stats(&series),
                    stuck: stuck_shares(&series),
                    timing: report.timing,
                    drawn: None,
                }
            })
            .collect()
    })
}

fn sim_range(flights: &[Measured]) -> StatsRange {
    let stats: Vec<FlightStats> = flights.iter().map(|f| f.stats.clone()).collect();
    stats_range(&stats)
}

/// (log, variable, step, range) of every IMU step outside `range`.
fn outside_steps(logs: &[Measured], range: &StatsRange) -> Vec<(String, Var, f64, [f64; 2])> {
    let mut out = Vec::new();
    for log in logs {
        for v in IMU {
            let (Some(x), Some(r)) = (log.stats.vars[v as usize], range.vars[v as usize]) else {
                continue;
            };
            if outside(x.step, r[STEP]).is_some() {
                out.push((log.name.clone(), v, x.step, r[STEP]));
            }
        }
    }
    out
}

#[test]
fn fitted_sensors_cover_every_real_logs_imu_noise() {
    let logs = logs();
    let (nominal_range, fitted_range) = (sim_range(nominal()), sim_range(fitted()));
    for v in IMU {
        let r = |s: &StatsRange| s.vars[v as usize].map(|r| r[STEP]);
        let real: Vec<f64> = logs
            .iter()
            .filter_map(|l| l.stats.vars[v as usize].map(|x| x.step))
            .collect();
        let lo = real.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = real.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        println!(
            "{v:?} step: nominal {:?}, fitted {:?}, real {lo:.3}..{hi:.3}",
            r(&nominal_range),
            r(&fitted_range)
        );
    }
    let nominal = outside_steps(logs, &nominal_range);
    let fitted = outside_steps(logs, &fitted_range);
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

/// The figures of a group's timing, named, in the order of [`FIGURE_NAMES`].
fn figures(t: &GroupTiming) -> [f64; 5] {
    [
        t.rate_hz,
        t.jitter_share(),
        t.drops,
        t.duplicates,
        t.isolated_repeats,
    ]
}

const FIGURE_NAMES: [&str; 5] = [
    "rate (Hz)",
    "jitter (share of the period)",
    "drops",
    "duplicates",
    "isolated repeats",
];

/// What the fitted draws can make of each figure of `group`, as measured:
/// rates from the slowest link stream less its lost messages to the fastest
/// stream; interval spreads √2 × a send time's σ (the clip at 3σ takes 1.3 %
/// off); lost messages show as drops at most at their chance; no message
/// comes twice with one stamp; repeats at their chance.
fn drawable(group: Group) -> [[f64; 2]; 5] {
    let max_repeat = match group {
        Group::Pwm => FITTED_REPEAT_PWM,
        Group::Attitude => FITTED_REPEAT_ATTITUDE,
        Group::Gyro | Group::Accel => FITTED_REPEAT_IMU,
    };
    let sqrt2 = 2f64.sqrt();
    [
        [
            FITTED_LINK_RATE_HZ.0 * FITTED_LINK_SHARE.0 * (1.0 - FITTED_DROP),
            FITTED_FAST_RATE_HZ.1,
        ],
        [
            sqrt2 * FITTED_FAST_JITTER.0.min(FITTED_LINK_JITTER.0),
            sqrt2 * FITTED_LINK_JITTER.1.max(FITTED_FAST_JITTER.1),
        ],
        [0.0, FITTED_DROP],
        [0.0, 0.0],
        [0.0, max_repeat],
    ]
}

#[test]
fn fitted_telemetry_timing_covers_every_real_log_and_is_what_it_drew() {
    let logs = logs();
    let flights = fitted();
    let mut outside_fitted = Vec::new();
    for (group, _) in TIMED {
        let range = drawable(group);
        println!("{}:", group.name());
        for (k, name) in FIGURE_NAMES.iter().enumerate() {
            let span = |flights: &[Measured]| {
                let xs: Vec<f64> = flights
                    .iter()
                    .filter_map(|f| f.timing.group(group).map(|t| figures(t)[k]))
                    .collect();
                let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                format!("{lo:.4}..{hi:.4}")
            };
            println!(
                "  {name}: drawable {:.4}..{:.4}, 24 fitted flights {}, 24 nominal {}",
                range[k][0],
                range[k][1],
                span(flights),
                span(nominal())
            );
            for log in logs {
                let Some(t) = log.timing.group(group) else {
                    continue;
                };
                let x = figures(t)[k];
                println!("    {:.4}  {}", x, log.name);
                if outside(x, range[k]).is_some() {
                    outside_fitted.push((log.name.clone(), group, *name, x, range[k]));
                }
            }
        }
    }
    assert!(
        outside_fitted.is_empty(),
        "real timing the fitted draws cannot make: {outside_fitted:?}"
    );

    // Each fitted flight sends as it drew: so the draws' ranges are what the
    // measurement sees.
    let mut links = 0;
    for f in flights {
        let drawn = f.drawn.unwrap();
        links += usize::from(drawn.link);
        for (group, stream) in TIMED {
            let d = stream.timing(&drawn).unwrap();
            let t = f.timing.group(group).unwrap();
            let n = t.intervals as f64;
            let what = format!("{} {}: {t:?} drawn {d:?}", f.name, group.name());
            assert!(
                (t.rate_hz / (d.rate_hz * (1.0 - d.drop)) - 1.0).abs() < 0.03,
                "rate: {what}"
            );
            // ATTITUDE's time_boot_ms floors to the millisecond: σ 1/√6 ms.
            let period = 1.0 / d.rate_hz;
            let resolution = if group == Group::Attitude {
                1e-3 / 6f64.sqrt()
            } else {
                0.0
            };
            let want =
                (2.0 * 0.973 * (d.jitter * period).powi(2) + resolution.powi(2)).sqrt() / period;
            // (A lost message makes an interval of 2 periods, which the
            // spread keeps half the time: only streams that lose none.)
            let ratio = t.jitter_share() / want;
            if d.drop == 0.0 {
                assert!((0.8..1.25).contains(&ratio), "jitter ×{ratio:.2}: {what}");
            }
            // A lost message is a gap over 2 periods half the time; jitter
            // alone never makes one (3σ < 0.45 period).
            let sigma3 = |p: f64| 3.0 * (p / n).sqrt() + 2.0 / n;
            assert!(t.drops <= d.drop + sigma3(d.drop), "drops: {what}");
            if d.drop == 0.0 {
                assert_eq!(t.drops, 0.0, "drops: {what}");
            }
            assert_eq!(t.duplicates, 0.0, "duplicates: {what}");
            // Repeats: those drawn, and those of the values themselves:
            // motor outputs in whole µs repeat as often as the airframe
            // flies smoothly (nominal flights: up to 1.3 %), the gyro's
            // mrad/s seldom (up to 0.07 %), ATTITUDE's floats never.
            assert!(
                t.isolated_repeats >= d.repeat - sigma3(d.repeat),
                "repeats: {what}"
            );
            if group != Group::Pwm {
                assert!(
                    t.isolated_repeats <= d.repeat + sigma3(d.repeat) + 0.001,
                    "repeats: {what}"
                );
            }
        }
    }
    assert!((4..20).contains(&links), "{links} of 24 flights on a link");
}

#[test]
fn fitted_stuck_shares_cover_every_real_logs_angular_accelerations() {
    let logs = logs();
    let range = |flights: &[Measured], v: Var| -> [f64; 2] {
        let xs: Vec<f64> = flights.iter().filter_map(|f| f.stuck[v as usize]).collect();
        [
            xs.iter().copied().fold(f64::INFINITY, f64::min),
            xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ]
    };
    let mut outside_fitted = Vec::new();
    for v in Var::ALL {
        let (n, f) = (range(nominal(), v), range(fitted(), v));
        let real: Vec<String> = logs
            .iter()
            .map(|l| l.stuck[v as usize].map_or("-".into(), |x| format!("{:.1}", 100.0 * x)))
            .collect();
        println!(
            "{:<10} stuck %: nominal {:.1}..{:.1}, fitted {:.1}..{:.1}, real {}",
            v.name(),
            100.0 * n[0],
            100.0 * n[1],
            100.0 * f[0],
            100.0 * f[1],
            real.join(" ")
        );
        if FROM_RATE.contains(&v) {
            for l in logs {
                if let Some(x) = l.stuck[v as usize] {
                    if outside(x, f).is_some() {
                        outside_fitted.push((l.name.clone(), v, x, f));
                    }
                }
            }
        }
    }
    assert!(
        outside_fitted.is_empty(),
        "angular-acceleration stuck shares outside the fitted range: {outside_fitted:?}"
    );
}
