//! A flight as the model sees it: the 16 variables on a fixed tick.
//!
//! Produced by the telemetry resampler (from live MAVLink, a .tlog or a
//! DataFlash log) and by the simulator (through the same resampler), consumed
//! by fault injection, datasets, training and offline diagnosis.

use crate::variables::{Sample, Var, N_VARS};

#[derive(Debug, Clone, Default)]
pub struct FlightSeries {
    /// Tick rate in Hz (10 by default).
    pub rate_hz: f64,
    /// Vehicle-clock time (seconds since autopilot boot) of `samples[0]`.
    pub t0_s: f64,
    /// One sample per tick, SI units, node order of [`Var`].
    pub samples: Vec<Sample>,
    /// `false` where the tick had no fresh data (a telemetry gap, NaN repair,
    /// vehicle on the ground, ...); windows that touch one are not trusted.
    pub valid: Vec<bool>,
    /// Where it came from (file path, "sim seed=..", ...), for reports.
    pub source: String,
}

impl FlightSeries {
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 / self.rate_hz
    }

    /// Vehicle time of tick `i`.
    pub fn time_of(&self, i: usize) -> f64 {
        self.t0_s + i as f64 / self.rate_hz
    }

    /// One variable as a column.
    pub fn column(&self, v: Var) -> Vec<f32> {
        self.samples.iter().map(|s| s[v.index()]).collect()
    }

    /// Recompute the derived angular accelerations from the body rates by a
    /// backward difference (causal, as the daemon sees it live). Call after
    /// anything that changes a rate (resampling, fault injection on a gyro),
    /// so that a faulty gyro shows in its derivative as it would in flight.
    pub fn derive_angular_acc(&mut self) {
        derive_angular_acc(&mut self.samples, self.rate_hz);
    }

    /// Per-variable mean and (population) standard deviation over valid ticks.
    pub fn mean_std(&self) -> ([f32; N_VARS], [f32; N_VARS]) {
        let mut sum = [0f64; N_VARS];
        let mut sq = [0f64; N_VARS];
        let mut n = 0usize;
        for (s, ok) in self.samples.iter().zip(&self.valid) {
            if !ok {
                continue;
            }
            n += 1;
            for k in 0..N_VARS {
                sum[k] += s[k] as f64;
                sq[k] += (s[k] as f64).powi(2);
            }
        }
        let mut mean = [0f32; N_VARS];
        let mut std = [0f32; N_VARS];
        if n > 0 {
            for k in 0..N_VARS {
                let m = sum[k] / n as f64;
                mean[k] = m as f32;
                std[k] = (sq[k] / n as f64 - m * m).max(0.0).sqrt() as f32;
            }
        }
        (mean, std)
    }
}

/// Backward-difference angular accelerations on a run of consecutive ticks;
/// the first tick gets zero (nothing before it).
pub fn derive_angular_acc(samples: &mut [Sample], rate_hz: f64) {
    let pairs = [
        (Var::RollRate, Var::RollAcc),
        (Var::PitchRate, Var::PitchAcc),
        (Var::YawRate, Var::YawAcc),
    ];
    for i in (0..samples.len()).rev() {
        for (rate, acc) in pairs {
            samples[i][acc.index()] = if i == 0 {
                0.0
            } else {
                ((samples[i][rate.index()] - samples[i - 1][rate.index()]) as f64 * rate_hz) as f32
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_ignores_invalid_ticks() {
        let mut s = FlightSeries {
            rate_hz: 10.0,
            ..Default::default()
        };
        for (i, ok) in [(1.0f32, true), (3.0, true), (1000.0, false)] {
            let mut x = [0f32; N_VARS];
            x[Var::Ax.index()] = i;
            s.samples.push(x);
            s.valid.push(ok);
        }
        let (m, sd) = s.mean_std();
        assert_eq!(m[Var::Ax.index()], 2.0);
        assert_eq!(sd[Var::Ax.index()], 1.0);
        assert_eq!(s.duration_s(), 0.3);
        assert!((s.time_of(2) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn angular_acc_is_the_backward_difference_of_the_rate() {
        let mut s = FlightSeries {
            rate_hz: 10.0,
            samples: (0..4)
                .map(|i| {
                    let mut x = [0f32; N_VARS];
                    x[Var::PitchRate.index()] = (i * i) as f32;
                    x
                })
                .collect(),
            valid: vec![true; 4],
            ..Default::default()
        };
        s.derive_angular_acc();
        assert_eq!(s.column(Var::PitchAcc), vec![0.0, 10.0, 30.0, 50.0]);
        assert_eq!(s.column(Var::RollAcc), vec![0.0; 4]);
    }
}
