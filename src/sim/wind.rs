//! Wind: a mean wind, turbulence (first-order Gauss–Markov per axis, the
//! shape of a Dryden spectrum's low-frequency part) and occasional discrete
//! "1 − cos" gusts.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::SimError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WindConfig {
    /// Mean wind speed is drawn uniformly in [0, this] (m/s), direction uniform.
    pub mean_speed_max: f64,
    /// Turbulence standard deviation, horizontal (m/s); vertical is half.
    pub turbulence_std: f64,
    /// Turbulence correlation time (s).
    pub turbulence_tau_s: f64,
    /// Discrete gusts per minute (Poisson).
    pub gusts_per_min: f64,
    /// Peak speed of a discrete gust is drawn in [0.3, 1]·this (m/s).
    pub gust_peak: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        WindConfig {
            mean_speed_max: 4.0,
            turbulence_std: 0.6,
            turbulence_tau_s: 2.0,
            gusts_per_min: 1.5,
            gust_peak: 3.0,
        }
    }
}

impl WindConfig {
    /// No wind at all.
    pub fn calm() -> Self {
        WindConfig {
            mean_speed_max: 0.0,
            turbulence_std: 0.0,
            turbulence_tau_s: 2.0,
            gusts_per_min: 0.0,
            gust_peak: 0.0,
        }
    }

    pub fn validate(&self) -> Result<(), SimError> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(ok(self.mean_speed_max)
            && ok(self.turbulence_std)
            && ok(self.gusts_per_min)
            && ok(self.gust_peak)
            && self.turbulence_tau_s.is_finite()
            && self.turbulence_tau_s > 0.0)
        {
            return Err(SimError::Config(format!(
                "wind: every value must be finite and ≥ 0 (turbulence_tau_s > 0): {self:?}"
            )));
        }
        if self.mean_speed_max > 20.0 || self.gust_peak > 20.0 {
            return Err(SimError::Config(
                "wind: mean_speed_max and gust_peak above 20 m/s are beyond what a small quad flies in"
                    .into(),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct Gust {
    start_s: f64,
    length_s: f64,
    peak: Vector3<f64>,
}

#[derive(Debug, Clone)]
pub struct Wind {
    cfg: WindConfig,
    mean: Vector3<f64>,
    turbulence: Vector3<f64>,
    gust: Option<Gust>,
    rng: StdRng,
}

impl Wind {
    pub fn new(cfg: WindConfig, mut rng: StdRng) -> Wind {
        let speed = rng.random_range(0.0..=1.0) * cfg.mean_speed_max;
        let dir = rng.random_range(0.0..std::f64::consts::TAU);
        Wind {
            mean: Vector3::new(speed * dir.cos(), speed * dir.sin(), 0.0),
            turbulence: Vector3::zeros(),
            gust: None,
            cfg,
            rng,
        }
    }

    /// Advance to time `t` by `dt` and return the air velocity (m/s, NED).
    pub fn update(&mut self, t: f64, dt: f64) -> Vector3<f64> {
        let a = (-dt / self.cfg.turbulence_tau_s).exp();
        let b = (1.0 - a * a).sqrt();
        let sigma = [
            self.cfg.turbulence_std,
            self.cfg.turbulence_std,
            0.5 * self.cfg.turbulence_std,
        ];
        for (k, s) in sigma.iter().enumerate() {
            let n: f64 = self.rng.sample(StandardNormal);
            self.turbulence[k] = a * self.turbulence[k] + b * s * n;
        }
        if self
            .gust
            .as_ref()
            .is_some_and(|g| t > g.start_s + g.length_s)
        {
            self.gust = None;
        }
        if self.gust.is_none()
            && self.cfg.gusts_per_min > 0.0
            && self
                .rng
                .random_bool((self.cfg.gusts_per_min / 60.0 * dt).min(1.0))
        {
            let speed = self.cfg.gust_peak * self.rng.random_range(0.3..=1.0);
            let dir = self.rng.random_range(0.0..std::f64::consts::TAU);
            self.gust = Some(Gust {
                start_s: t,
                length_s: self.rng.random_range(1.0..4.0),
                peak: Vector3::new(speed * dir.cos(), speed * dir.sin(), 0.0),
            });
        }
        let gust = self.gust.as_ref().map_or(Vector3::zeros(), |g| {
            let phase = (t - g.start_s) / g.length_s;
            g.peak * 0.5 * (1.0 - (std::f64::consts::TAU * phase).cos())
        });
        self.mean + self.turbulence + gust
    }
}
