//! The IMU as ArduPilot reports it: calibrated, low-pass filtered gyro and
//! accelerometer with white noise, a slowly wandering bias, and the residual
//! of motor vibration at the rotor frequency (aliased when sampled slowly, as
//! in a real log); a magnetometer reading the Earth's field.

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;

use super::airframe::Airframe;
use super::domain::NoiseScale;
use super::dynamics::RigidBody;
use super::motors::Motors;

/// Earth field (gauss, NED) at a mid latitude.
const EARTH_FIELD_NED: [f64; 3] = [0.21, 0.01, 0.43];

/// One IMU sample in SI units, body frame (FRD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// rad/s
    pub gyro: Vector3<f64>,
    /// m/s² (specific force: −g on z at rest)
    pub accel: Vector3<f64>,
    /// gauss
    pub mag: Vector3<f64>,
}

#[derive(Debug, Clone)]
pub struct Imu {
    gyro_noise: f64,
    accel_noise: f64,
    gyro_bias_walk: f64,
    accel_bias_walk: f64,
    /// Extra factor on the accelerometer's z vibration and noise (1: the
    /// airframe's own; more for a soft-mounted or loose flight controller).
    accel_z: f64,
    /// Offsets left after the boot calibration, wandering with temperature.
    pub gyro_bias: Vector3<f64>,
    pub accel_bias: Vector3<f64>,
    rng: StdRng,
}

impl Imu {
    /// An MPU6000-class IMU with noise and bias drawn from `rng`.
    pub fn new(mut rng: StdRng) -> Imu {
        let n3 = |s: f64, rng: &mut StdRng| {
            Vector3::from_fn(|_, _| s * rng.sample::<f64, _>(StandardNormal))
        };
        let gyro_bias = n3(0.002, &mut rng);
        let accel_bias = n3(0.05, &mut rng);
        Imu {
            gyro_noise: rng.random_range(0.002..0.006),
            accel_noise: rng.random_range(0.02..0.06),
            gyro_bias_walk: rng.random_range(5e-5..2e-4),
            accel_bias_walk: rng.random_range(5e-4..2e-3),
            accel_z: 1.0,
            gyro_bias,
            accel_bias,
            rng,
        }
    }

    /// Apply the domain's factors: on the white noise here (the airframe's
    /// vibration amplitudes are scaled where the airframe is made), and on
    /// the accelerometer's z, noise and vibration both.
    pub fn scale_noise(&mut self, scale: NoiseScale) {
        self.gyro_noise *= scale.gyro;
        self.accel_noise *= scale.accel;
        self.accel_z *= scale.accel_z;
    }

    /// Random-walk the biases over `dt`, kept within a calibrated IMU's range.
    pub fn update_bias(&mut self, dt: f64) {
        let sg = self.gyro_bias_walk * dt.sqrt();
        let sa = self.accel_bias_walk * dt.sqrt();
        for k in 0..3 {
            let (a, b): (f64, f64) = (
                self.rng.sample(StandardNormal),
                self.rng.sample(StandardNormal),
            );
            self.gyro_bias[k] = (self.gyro_bias[k] + sg * a).clamp(-0.02, 0.02);
            self.accel_bias[k] = (self.accel_bias[k] + sa * b).clamp(-0.3, 0.3);
        }
    }

    /// Sample at `dt_since_step` after the body's state (the rotor angles
    /// advance within the step, so vibration is continuous in time).
    /// `bias_corrected`: the EKF's view (what the rate loop uses).
    /// The noise comes from `rng`: the controller's and the telemetry's
    /// samples draw from separate streams, so message rates do not change
    /// the flight.
    pub fn sample(
        &self,
        af: &Airframe,
        body: &RigidBody,
        motors: &Motors,
        dt_since_step: f64,
        bias_corrected: bool,
        rng: &mut StdRng,
    ) -> ImuSample {
        let (vg, mut va) = vibration(af, motors, dt_since_step);
        let mut noise = |s: f64| Vector3::from_fn(|_, _| s * rng.sample::<f64, _>(StandardNormal));
        let gn = noise(self.gyro_noise);
        let mut an = noise(self.accel_noise);
        va.z *= self.accel_z;
        an.z *= self.accel_z;
        let mn = noise(0.002);
        let (gb, ab) = if bias_corrected {
            (Vector3::zeros(), Vector3::zeros())
        } else {
            (self.gyro_bias, self.accel_bias)
        };
        ImuSample {
            gyro: body.rates + gb + gn + vg,
            accel: body.specific_force + ab + an + va,
            mag: mag_body(&body.att) + mn,
        }
    }
}

/// Vibration residual on gyro and accel: each rotor's imbalance shakes the
/// frame at its rotation frequency with amplitude ∝ Ω².
fn vibration(af: &Airframe, motors: &Motors, dt: f64) -> (Vector3<f64>, Vector3<f64>) {
    let hover = af.hover_omega();
    let mut v = Vector3::zeros();
    for i in 0..4 {
        let s = motors.omega[i] / hover;
        let angle = motors.angle[i] + motors.omega[i] * dt;
        for k in 0..3 {
            v[k] += 0.5 * s * s * (angle + af.vibration_phase[i][k]).sin();
        }
    }
    // Less on z for the gyro (yaw is stiffer), more on z for the accel.
    let g = Vector3::new(v.x, v.y, 0.5 * v.z) * af.vibration_gyro;
    let a = Vector3::new(v.x, v.y, 1.5 * v.z) * af.vibration_accel;
    (g, a)
}

fn mag_body(att: &UnitQuaternion<f64>) -> Vector3<f64> {
    att.inverse() * Vector3::from(EARTH_FIELD_NED)
}
