//! Which range of sensors a simulated flight draws from.
//!
//! `Nominal` is the simulator's own range, the one the evaluation protocol
//! flies; the shipped model trained on `Mixed` in its last stage.
//! `Fitted` widens the IMU's noise and vibration to cover what
//! `uavdiag inspect --stats` measured on the real logs in
//! `shared/data/real` (README, "Is my vehicle like the simulator?"): the
//! robust spread of tick-to-tick changes at 10 Hz, per variable.
//!
//! Steps over 24 flights (seeds 10000–10023, 120 s; `tests/sim_domain.rs`
//! prints them) and over the ten real logs with armed flight:
//!
//! | step at 10 Hz | nominal | fitted | real logs | fitted factor on the nominal draw |
//! |---|---|---|---|---|
//! | roll rate (rad/s) | 0.010–0.048 | 0.012–0.218 | 0.028 (dronekit tlog) – 0.202 (Erle PXF 103) | gyro noise and vibration × log-uniform 1–10 |
//! | pitch rate | 0.010–0.048 | 0.015–0.231 | 0.034 (dronekit tlog) – 0.180 (Erle PXF 103) | the same |
//! | ax (m/s²) | 0.18–1.11 | 0.042–0.86 | 0.073 (Erle PXF 218) – 0.541 (log171) | accel noise and vibration × log-uniform 0.15–1.5 |
//! | ay | 0.19–1.14 | 0.046–0.84 | 0.102 (Erle PXF 218) – 0.493 (Erle-Brain 22) | the same |
//! | az | 0.26–1.60 | 0.061–2.73 | 0.130 (Erle PXF 218) – 1.348 (spark404) | the same, and z alone × log-uniform 1–3 (spark404's az step is 3.9× its ax's) |
//!
//! The factors are drawn from a stream of their own: a fitted flight is
//! the nominal flight of the same seed (airframe, pilot, wind) with other
//! sensors (and so slightly other control), and nominal seeds are
//! unchanged. Not fitted yet: telemetry rates and jitter, attitude-estimate
//! lag, accelerometer clipping, the spread of the angles and rates.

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

/// Multipliers on the IMU's noise and vibration amplitudes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseScale {
    pub gyro: f64,
    pub accel: f64,
    /// On top of `accel`, for z alone.
    pub accel_z: f64,
}

impl SimDomain {
    /// This flight's multipliers (1, 1 for `Nominal`, which draws nothing).
    pub fn noise_scale(self, rng: &mut StdRng) -> NoiseScale {
        match self {
            SimDomain::Nominal => NoiseScale {
                gyro: 1.0,
                accel: 1.0,
                accel_z: 1.0,
            },
            SimDomain::Mixed => {
                if rng.random_bool(0.5) {
                    SimDomain::Fitted.noise_scale(rng)
                } else {
                    SimDomain::Nominal.noise_scale(rng)
                }
            }
            SimDomain::Fitted => NoiseScale {
                gyro: log_uniform(rng, FITTED_GYRO),
                accel: log_uniform(rng, FITTED_ACCEL),
                accel_z: log_uniform(rng, FITTED_ACCEL_Z),
            },
        }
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
