//! Which range of sensors and telemetry a simulated flight draws from.
//!
//! `Nominal` is the simulator's own range, the one the evaluation protocol
//! flies; the shipped model trained on `Mixed` in its last stage (before the
//! telemetry timing was fitted). `Fitted` widens the IMU's noise and
//! vibration to cover what `uavdiag inspect --stats` measured on the real
//! logs in `shared/data/real` (README, "Is my vehicle like the simulator?"):
//! the robust spread of tick-to-tick changes at 10 Hz, per variable.
//!
//! Steps over 24 flights (seeds 10000–10023, 120 s; `tests/sim_domain.rs`
//! prints them) and over the ten real logs with armed flight:
//!
//! | step at 10 Hz | nominal | fitted | real logs | fitted factor on the nominal draw |
//! |---|---|---|---|---|
//! | roll rate (rad/s) | 0.010–0.048 | 0.006–0.254 | 0.028 (dronekit tlog) – 0.202 (Erle PXF 103) | gyro noise and vibration × log-uniform 1–10 |
//! | pitch rate | 0.010–0.048 | 0.007–0.258 | 0.034 (dronekit tlog) – 0.180 (Erle PXF 103) | the same |
//! | ax (m/s²) | 0.18–1.11 | 0.024–1.25 | 0.073 (Erle PXF 218) – 0.541 (log171) | accel noise and vibration × log-uniform 0.15–1.5 |
//! | ay | 0.19–1.14 | 0.025–1.17 | 0.102 (Erle PXF 218) – 0.493 (Erle-Brain 22) | the same |
//! | az | 0.26–1.60 | 0.037–3.12 | 0.130 (Erle PXF 218) – 1.348 (spark404) | the same, and z alone × log-uniform 1–3 (spark404's az step is 3.9× its ax's) |
//!
//! (The fitted steps spread wider than the factors alone make them: a
//! stream slower than the ticks smooths the noise between its samples.)
//!
//! It also draws the telemetry's timing per group (SERVO_OUTPUT_RAW,
//! ATTITUDE, the IMU messages), to cover what `uavdiag inspect` measures on
//! the armed stretches of the real logs ([`crate::telemetry::timing`]; the
//! nominal telemetry is every group at 25 Hz, send times σ 1.5 ms, nothing
//! lost or repeated). The figures as measured, over the ten logs and over
//! 24 flights each (`tests/sim_domain.rs`):
//!
//! | per group | nominal | fitted draw | 24 fitted flights | real logs |
//! |---|---|---|---|---|
//! | rate (Hz), PWM | 25.00 | on a link (half the flights): one rate log-uniform 2.5–5 Hz for all groups, × 0.95–1 each; else each group log-uniform 5–55 Hz | 2.45–52.3 | 2.72 (dronekit tlog) – 49.58 (log171) |
//! | rate, attitude | 25.00 | the same | 2.48–38.9 | 2.71 (dronekit tlog) – 23.68 (Erle-Brain 22) |
//! | rate, IMU | 25.00 | the same | 2.46–47.9 | 2.77 (dronekit tlog) – 50.00 (Erle PXF 103, 218) |
//! | jitter: σ of the intervals / period, PWM | 5.1–5.5 % | a send's σ / period log-uniform 2–15 % on a link, 0.1–5 % off one (intervals √2 ×) | 0.3–12.7 % | 0.2 (forum 0038) – 17.8 % (dronekit tlog) |
//! | jitter, attitude | 5.2–5.5 % | the same (and ATTITUDE's stamp in whole ms) | 0.5–20.3 % | 0.2 (forum 0038) – 18.2 % (dronekit tlog) |
//! | jitter, IMU | 5.2–5.5 % | the same | 0.2–19.3 % | 1.1 (forum 0038) – 19.4 % (dronekit tlog) |
//! | drops: intervals over 2 periods, PWM | 0 | none in half the groups, else each message lost at a chance of 0–0.5 % (a loss shows as a drop half the time) | 0–0.86 % | 0 (8 logs) – 0.16 % (Erle-Brain 24) |
//! | drops, attitude | 0 | the same | 0–0.32 % | 0 (8 logs) – 0.06 % (Erle-Brain 24) |
//! | drops, IMU | 0 | the same | 0–0.46 % | 0 (6 logs) – 0.17 % (dronekit tlog) |
//! | duplicates: the same stamp again | 0 | none | 0 | 0 (every log) |
//! | isolated repeats: a message with the values before it, PWM | 0–1.32 % (whole µs of a smooth flight) | none in half the groups, else each message at a chance of 0–0.2 % | 0–0.48 % | 0 (4 logs) – 0.09 % (dronekit tlog) |
//! | isolated repeats, attitude | 0 | the same, 0–1.5 % | 0–1.66 % | 0 (4 logs) – 1.03 % (forum 0038) |
//! | isolated repeats, IMU | 0–0.07 % | the same, 0–0.1 % | 0–0.14 % | 0 (9 logs) – 0.06 % (Erle PXF 25) |
//! | stuck roll / pitch / yaw acc at 10 Hz (ticks equal to the one before) | 0 / 0 / 0–0.1 % | (of the rates) | 0–23.1 / 24.3 / 24.5 % | 0 (9 logs) – 19.7 / 18.8 / 19.5 % (dronekit tlog) |
//!
//! The factors and the timing are drawn from streams of their own (10, and
//! 11 and 12 for the timing and its lost and repeated messages): a fitted
//! flight is the nominal flight of the same seed (airframe, pilot, wind)
//! with other sensors (and so slightly other control) and other telemetry,
//! and nominal seeds are unchanged. Not fitted yet: attitude-estimate lag,
//! accelerometer clipping, the spread of the angles and rates, and how long
//! a vehicle sits armed and still (motor outputs at idle, rates in whole
//! mrad/s and DataFlash attitudes in 0.01° repeating: the stuck shares of
//! PWM, attitude and rates that the real logs have beyond the simulator's).

use std::fmt;
use std::str::FromStr;

use rand::rngs::StdRng;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// The sensor range of a simulated flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SimDomain {
    /// The simulator's own ranges.
    #[default]
    Nominal,
    /// Ranges widened to cover the real logs' measured noise.
    Fitted,
    /// Each flight nominal or fitted, at even odds (drawn per seed).
    Mixed,
}

/// Gyro factor range (noisier: real gyros at 10 Hz, up to 4.2× the
/// nominal maximum).
pub const FITTED_GYRO: (f64, f64) = (1.0, 10.0);
/// Accelerometer factor range (quieter: real accelerometers down to 0.28×
/// the nominal minimum).
pub const FITTED_ACCEL: (f64, f64) = (0.15, 1.5);
/// Extra factor on z of the accelerometer (spark404: az's step 3.9× ax's,
/// where the airframe's vibration makes it 1.5×).
pub const FITTED_ACCEL_Z: (f64, f64) = (1.0, 3.0);

/// A fitted flight's telemetry is a radio link (one rate, asked of every
/// stream, as a ground station asks) at even odds, else each stream at a rate
/// of its own (a faster link, or a log written on board).
pub const FITTED_LINK_ODDS: f64 = 0.5;
/// The link's rate (Hz, log-uniform): the dronekit tlog streams at 2.71–2.77
/// Hz; from 2.5 Hz down, intervals pass the resampler's 0.5 s gap limit.
pub const FITTED_LINK_RATE_HZ: (f64, f64) = (2.5, 5.0);
/// Each stream's share of the link's rate (uniform): the tlog's three groups
/// lie within 2 % of one another.
pub const FITTED_LINK_SHARE: (f64, f64) = (0.95, 1.0);
/// A stream's rate off a link (Hz, log-uniform, each stream its own): the
/// DataFlash logs write 9.39–49.58 Hz (PWM), 9.89–23.68 Hz (attitude),
/// 23.48–50.00 Hz (IMU).
pub const FITTED_FAST_RATE_HZ: (f64, f64) = (5.0, 55.0);
/// The standard deviation of a send time around its schedule, as a share of
/// the stream's period (log-uniform; clipped at 3σ, as the nominal jitter):
/// on a link (the tlog's intervals spread 17.8–19.4 % of the period, a send
/// time √2 less), and off one (the DataFlash logs' 0.2–5.9 %).
pub const FITTED_LINK_JITTER: (f64, f64) = (0.02, 0.15);
pub const FITTED_FAST_JITTER: (f64, f64) = (0.001, 0.05);
/// Odds that a stream loses no message at all, and else the chance of each
/// message to be lost (uniform): gaps over 2 periods in 0–0.17 % of the
/// intervals (none in 8 of the 10 logs' PWM and attitude, 6 of their IMU);
/// a lost message makes one half the time (the two sends around it jitter).
pub const FITTED_NO_DROP_ODDS: f64 = 0.5;
pub const FITTED_DROP: f64 = 0.005;
/// Odds that a stream repeats no message at all, and else the chance of each
/// message to carry the previous one's values again with a new time stamp
/// (uniform), per group: the logs' isolated repeats, 0–0.09 % (PWM), 0–1.03
/// % (attitude), 0–0.06 % (IMU).
pub const FITTED_NO_REPEAT_ODDS: f64 = 0.5;
pub const FITTED_REPEAT_PWM: f64 = 0.002;
pub const FITTED_REPEAT_ATTITUDE: f64 = 0.015;
pub const FITTED_REPEAT_IMU: f64 = 0.001;

/// How one group of streams sends in a fitted flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamTiming {
    pub rate_hz: f64,
    /// σ of a send time around its schedule, as a share of the period.
    pub jitter: f64,
    /// Chance of a message to be lost.
    pub drop: f64,
    /// Chance of a message to repeat the previous one's values.
    pub repeat: f64,
}

/// A fitted flight's telemetry timing, per group: SERVO_OUTPUT_RAW,
/// ATTITUDE, and the IMU messages (RAW_IMU, SCALED_IMU, HIGHRES_IMU, each
/// with a phase of its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetryTiming {
    /// Whether the flight's telemetry is a radio link (one rate for all).
    pub link: bool,
    pub pwm: StreamTiming,
    pub attitude: StreamTiming,
    pub imu: StreamTiming,
}

/// Multipliers on the IMU's noise and vibration amplitudes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseScale {
    pub gyro: f64,
    pub accel: f64,
    /// On top of `accel`, for z alone.
    pub accel_z: f64,
}

impl SimDomain {
    /// `Mixed`: this flight's domain, nominal or fitted at even odds (one
    /// draw); the others are themselves and draw nothing.
    pub fn resolve(self, rng: &mut StdRng) -> SimDomain {
        match self {
            SimDomain::Mixed if rng.random_bool(0.5) => SimDomain::Fitted,
            SimDomain::Mixed => SimDomain::Nominal,
            d => d,
        }
    }

    /// This flight's multipliers (1, 1 for `Nominal`, which draws nothing;
    /// `Mixed` resolves first, from `rng`).
    pub fn noise_scale(self, rng: &mut StdRng) -> NoiseScale {
        match self.resolve(rng) {
            SimDomain::Fitted => NoiseScale {
                gyro: log_uniform(rng, FITTED_GYRO),
                accel: log_uniform(rng, FITTED_ACCEL),
                accel_z: log_uniform(rng, FITTED_ACCEL_Z),
            },
            _ => NoiseScale {
                gyro: 1.0,
                accel: 1.0,
                accel_z: 1.0,
            },
        }
    }

    /// This flight's telemetry timing: `None` for `Nominal` (the configured
    /// rates; nothing drawn), drawn for `Fitted`. `Mixed` resolves first,
    /// from `rng`: the simulator resolves a flight once, for both its noise
    /// and its timing ([`crate::sim::simulator::domain_draws`]).
    pub fn telemetry_timing(self, rng: &mut StdRng) -> Option<TelemetryTiming> {
        if self.resolve(rng) != SimDomain::Fitted {
            return None;
        }
        let link = rng.random_bool(FITTED_LINK_ODDS);
        let link_hz = log_uniform(rng, FITTED_LINK_RATE_HZ);
        let mut stream = |max_repeat: f64| {
            let (rate_hz, jitter) = if link {
                let (lo, hi) = FITTED_LINK_SHARE;
                (
                    link_hz * rng.random_range(lo..=hi),
                    log_uniform(rng, FITTED_LINK_JITTER),
                )
            } else {
                (
                    log_uniform(rng, FITTED_FAST_RATE_HZ),
                    log_uniform(rng, FITTED_FAST_JITTER),
                )
            };
            let mut chance = |none_odds: f64, max: f64| {
                if rng.random_bool(none_odds) {
                    0.0
                } else {
                    rng.random_range(0.0..=max)
                }
            };
            StreamTiming {
                rate_hz,
                jitter,
                drop: chance(FITTED_NO_DROP_ODDS, FITTED_DROP),
                repeat: chance(FITTED_NO_REPEAT_ODDS, max_repeat),
            }
        };
        Some(TelemetryTiming {
            link,
            pwm: stream(FITTED_REPEAT_PWM),
            attitude: stream(FITTED_REPEAT_ATTITUDE),
            imu: stream(FITTED_REPEAT_IMU),
        })
    }
}

fn log_uniform(rng: &mut StdRng, (lo, hi): (f64, f64)) -> f64 {
    (rng.random_range(lo.ln()..=hi.ln())).exp()
}

impl fmt::Display for SimDomain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SimDomain::Nominal => "nominal",
            SimDomain::Fitted => "fitted",
            SimDomain::Mixed => "mixed",
        })
    }
}

impl FromStr for SimDomain {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "nominal" => Ok(SimDomain::Nominal),
            "fitted" => Ok(SimDomain::Fitted),
            "mixed" => Ok(SimDomain::Mixed),
            other => Err(format!(
                "unknown simulator domain {other:?} (nominal, fitted or mixed)"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn fitted_factors_stay_in_their_ranges_and_spread_over_them() {
        let mut rng = StdRng::seed_from_u64(3);
        let s: Vec<NoiseScale> = (0..400)
            .map(|_| SimDomain::Fitted.noise_scale(&mut rng))
            .collect();
        let within = |x: f64, (lo, hi): (f64, f64)| (lo..=hi).contains(&x);
        assert!(s.iter().all(|n| within(n.gyro, FITTED_GYRO)));
        assert!(s.iter().all(|n| within(n.accel, FITTED_ACCEL)));
        assert!(s.iter().all(|n| within(n.accel_z, FITTED_ACCEL_Z)));
        // Log-uniform: a quarter of the draws in each quarter of the log range.
        let low_gyro = s.iter().filter(|n| n.gyro < 5f64.powf(0.25)).count();
        let low_accel = s.iter().filter(|n| n.accel < 0.2f64.powf(0.75)).count();
        assert!((70..130).contains(&low_gyro), "{low_gyro}");
        assert!((70..130).contains(&low_accel), "{low_accel}");
    }

    #[test]
    fn fitted_timing_stays_in_its_ranges_and_flies_on_and_off_links() {
        let mut rng = StdRng::seed_from_u64(5);
        let draws: Vec<TelemetryTiming> = (0..400)
            .map(|_| SimDomain::Fitted.telemetry_timing(&mut rng).unwrap())
            .collect();
        let within = |x: f64, (lo, hi): (f64, f64)| (lo..=hi).contains(&x);
        let links = draws.iter().filter(|t| t.link).count();
        assert!((160..240).contains(&links), "{links}");
        let (share_lo, share_hi) = FITTED_LINK_SHARE;
        let link_range = (
            FITTED_LINK_RATE_HZ.0 * share_lo,
            FITTED_LINK_RATE_HZ.1 * share_hi,
        );
        let mut fast_rates = Vec::new();
        for t in &draws {
            let groups = [
                (t.pwm, FITTED_REPEAT_PWM),
                (t.attitude, FITTED_REPEAT_ATTITUDE),
                (t.imu, FITTED_REPEAT_IMU),
            ];
            for (s, max_repeat) in groups {
                if t.link {
                    assert!(within(s.rate_hz, link_range), "{t:?}");
                    assert!(within(s.jitter, FITTED_LINK_JITTER), "{t:?}");
                } else {
                    assert!(within(s.rate_hz, FITTED_FAST_RATE_HZ), "{t:?}");
                    assert!(within(s.jitter, FITTED_FAST_JITTER), "{t:?}");
                    fast_rates.push(s.rate_hz);
                }
                // 3σ of jitter stays within half a period: no reordering.
                assert!(3.0 * s.jitter < 0.5, "{t:?}");
                assert!(within(s.drop, (0.0, FITTED_DROP)), "{t:?}");
                assert!(within(s.repeat, (0.0, max_repeat)), "{t:?}");
            }
            if t.link {
                // One rate asked of every stream.
                let r = [t.pwm.rate_hz, t.attitude.rate_hz, t.imu.rate_hz];
                let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = r.iter().copied().fold(0.0, f64::max);
                assert!(hi / lo <= share_hi / share_lo + 1e-12, "{t:?}");
            }
        }
        // Off a link, log-uniform: below the geometric middle half the time.
        let (lo, hi) = FITTED_FAST_RATE_HZ;
        let low = fast_rates.iter().filter(|&&r| r < (lo * hi).sqrt()).count();
        let low_share = low as f64 / fast_rates.len() as f64;
        assert!((low_share - 0.5).abs() < 0.07, "{low_share}");
        // Half the streams lose nothing, half repeat nothing.
        let streams: Vec<StreamTiming> = draws
            .iter()
            .flat_map(|t| [t.pwm, t.attitude, t.imu])
            .collect();
        let no_drop = streams.iter().filter(|s| s.drop == 0.0).count();
        let no_repeat = streams.iter().filter(|s| s.repeat == 0.0).count();
        assert!((520..680).contains(&no_drop), "{no_drop}");
        assert!((520..680).contains(&no_repeat), "{no_repeat}");
    }

    #[test]
    fn nominal_draws_no_timing_and_a_mixed_flight_is_fitted_in_noise_and_timing_alike() {
        let mut rng = StdRng::seed_from_u64(3);
        assert_eq!(SimDomain::Nominal.telemetry_timing(&mut rng), None);
        // Nothing was drawn.
        assert_eq!(
            rng.random::<u64>(),
            StdRng::seed_from_u64(3).random::<u64>()
        );
        let mut fitted = 0;
        for seed in 0..200 {
            let (noise, timing) = crate::sim::domain_draws(seed, SimDomain::Mixed);
            assert_eq!(noise.gyro != 1.0, timing.is_some(), "seed {seed}");
            if timing.is_some() {
                fitted += 1;
                // The timing is the fitted flight's of the same seed.
                assert_eq!(timing, crate::sim::domain_draws(seed, SimDomain::Fitted).1);
            }
            assert_eq!(crate::sim::domain_draws(seed, SimDomain::Nominal).1, None);
        }
        assert!((70..130).contains(&fitted), "{fitted}");
    }

    #[test]
    fn nominal_is_one_and_names_round_trip() {
        let mut rng = StdRng::seed_from_u64(3);
        assert_eq!(
            SimDomain::Nominal.noise_scale(&mut rng),
            NoiseScale {
                gyro: 1.0,
                accel: 1.0,
                accel_z: 1.0
            }
        );
        for d in [SimDomain::Nominal, SimDomain::Fitted, SimDomain::Mixed] {
            assert_eq!(d.to_string().parse::<SimDomain>(), Ok(d));
        }
        assert!("real"
            .parse::<SimDomain>()
            .unwrap_err()
            .contains("fitted or mixed"));
        // Mixed: about half the flights keep the nominal sensors.
        let nominal = (0..400)
            .filter(|_| SimDomain::Mixed.noise_scale(&mut rng).gyro == 1.0)
            .count();
        assert!((160..240).contains(&nominal), "{nominal}");
    }
}
