//! ArduPilot's EKF attitude output, modelled as the truth plus small, slow,
//! bounded errors (the EKF output is smooth; its error wanders over tens of
//! seconds: tenths of a degree in roll/pitch, a degree or two in yaw).

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;

use super::dynamics::RigidBody;

#[derive(Debug, Clone)]
pub struct AttitudeEstimator {
    /// Roll, pitch, yaw error (rad), first-order Gauss–Markov each.
    error: Vector3<f64>,
    sigma: Vector3<f64>,
    tau_s: Vector3<f64>,
    rng: StdRng,
}

impl AttitudeEstimator {
    pub fn new(mut rng: StdRng) -> AttitudeEstimator {
        let sigma = Vector3::new(
            rng.random_range(0.1..0.4_f64).to_radians(),
            rng.random_range(0.1..0.4_f64).to_radians(),
            rng.random_range(0.5..2.0_f64).to_radians(),
        );
        let error = sigma.map(|s| s * rng.sample::<f64, _>(StandardNormal));
        AttitudeEstimator {
            error,
            sigma,
            tau_s: Vector3::new(20.0, 20.0, 60.0),
            rng,
        }
    }

    pub fn update(&mut self, dt: f64) {
        for k in 0..3 {
            let a = (-dt / self.tau_s[k]).exp();
            let n: f64 = self.rng.sample(StandardNormal);
            self.error[k] = a * self.error[k] + (1.0 - a * a).sqrt() * self.sigma[k] * n;
        }
    }

    /// The estimated attitude (body → NED).
    pub fn attitude(&self, body: &RigidBody) -> UnitQuaternion<f64> {
        let (r, p, y) = body.euler();
        UnitQuaternion::from_euler_angles(r + self.error.x, p + self.error.y, y + self.error.z)
    }
}
