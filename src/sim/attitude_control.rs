//! ArduPilot-style attitude control (AC_AttitudeControl): shaped angle
//! targets → attitude error (quaternion) → square-root angle controller →
//! body-rate targets → rate PIDs → roll, pitch, yaw demands for the mixer.
//!
//! Gains are set from the airframe the way a tune would end up: the rate
//! loop's bandwidth from the motor time constant, its output scaled by the
//! airframe's control authority (so one set of physical gains flies every
//! frame size).

use nalgebra::{UnitQuaternion, Vector3};

use super::airframe::Airframe;
use super::mixer::MixerLimits;
use super::pid::Pid;
use super::shaping::{shape_angle, shape_rate, sqrt_controller, wrap_pi, ShapeLimits};

/// ATC_INPUT_TC default.
const INPUT_TC: f64 = 0.15;
/// Largest yaw error ArduPilot lets the target run ahead by.
const YAW_ERROR_MAX: f64 = 0.5;

#[derive(Debug, Clone)]
pub struct AttitudeController {
    authority: Vector3<f64>,
    rate_pid: [Pid; 3],
    ang_p: Vector3<f64>,
    limits: [ShapeLimits; 3],
    /// Euler target (roll, pitch, yaw) and its rate.
    target: Vector3<f64>,
    target_rate: Vector3<f64>,
    /// Body-rate target of the last update (rad/s).
    pub rate_target: Vector3<f64>,
}

impl AttitudeController {
    pub fn new(af: &Airframe) -> AttitudeController {
        let authority = af.authority();
        let tau = af.motor_tau_s;
        let kp = 0.6 / tau;
        let kp_yaw = 0.35 / tau;
        let pid = |kp: f64, ki: f64, kd: f64, auth: f64| Pid::new(kp, ki, kd, 0.5 * auth, 20.0);
        let rate_pid = [
            pid(kp, 2.0 * kp, 0.3 * tau * kp, authority.x),
            pid(kp, 2.0 * kp, 0.3 * tau * kp, authority.y),
            pid(kp_yaw, 0.5 * kp_yaw, 0.0, authority.z),
        ];
        // Crossover ≈ 0.9·kp; the angle loop sits well below it.
        let ang_rp = (0.3 * 0.9 * kp).min(4.5);
        let ang_y = (0.3 * 0.9 * kp_yaw).min(4.5);
        let rp = |auth: f64| ShapeLimits {
            tc: INPUT_TC,
            accel_max: (0.3 * auth).clamp(3.0, 20.0),
            rate_max: 200f64.to_radians(),
        };
        let limits = [
            rp(authority.x),
            rp(authority.y),
            ShapeLimits {
                tc: INPUT_TC,
                accel_max: (0.25 * authority.z).clamp(1.0, 5.0),
                rate_max: 120f64.to_radians(),
            },
        ];
        AttitudeController {
            authority,
            rate_pid,
            ang_p: Vector3::new(ang_rp, ang_rp, ang_y),
            limits,
            target: Vector3::zeros(),
            target_rate: Vector3::zeros(),
            rate_target: Vector3::zeros(),
        }
    }

    /// Forget integrators and put the target on the current attitude
    /// (disarmed, landed, ground idle).
    pub fn reset(&mut self, att: &UnitQuaternion<f64>) {
        let (r, p, y) = att.euler_angles();
        self.target = Vector3::new(r, p, y);
        self.target_rate = Vector3::zeros();
        self.rate_target = Vector3::zeros();
        for pid in &mut self.rate_pid {
            pid.reset();
        }
    }

    /// Landed but flying the motors: integrators only.
    pub fn relax_integrators(&mut self) {
        for pid in &mut self.rate_pid {
            pid.reset();
        }
    }

    /// STABILIZE input: roll and pitch angles, yaw rate.
    pub fn input_angles_yaw_rate(&mut self, roll: f64, pitch: f64, yaw_rate: f64, dt: f64) {
        self.shape_roll_pitch(roll, pitch, dt);
        let l = self.limits[2];
        self.target_rate.z = shape_rate(
            self.target_rate.z,
            yaw_rate.clamp(-l.rate_max, l.rate_max),
            l.accel_max,
            dt,
        );
        self.integrate_target(dt);
    }

    /// AUTO input: roll and pitch angles, heading with a rate feed-forward.
    pub fn input_angles_heading(
        &mut self,
        roll: f64,
        pitch: f64,
        yaw: f64,
        yaw_rate: f64,
        dt: f64,
    ) {
        self.shape_roll_pitch(roll, pitch, dt);
        let desired = self.target.z + wrap_pi(yaw - self.target.z);
        self.target_rate.z = shape_angle(
            self.target.z,
            self.target_rate.z,
            desired,
            yaw_rate,
            self.limits[2],
            dt,
        );
        self.integrate_target(dt);
    }

    fn shape_roll_pitch(&mut self, roll: f64, pitch: f64, dt: f64) {
        for (k, desired) in [roll, pitch].into_iter().enumerate() {
            self.target_rate[k] = shape_angle(
                self.target[k],
                self.target_rate[k],
                desired,
                0.0,
                self.limits[k],
                dt,
            );
        }
    }

    fn integrate_target(&mut self, dt: f64) {
        self.target += self.target_rate * dt;
        self.target.z = wrap_pi(self.target.z);
    }

    /// Rate-loop step: from the estimated attitude and the (bias-corrected)
    /// gyro to normalised roll, pitch, yaw demands. `limits` are the
    /// mixer's saturation flags from the previous step (anti-windup).
    pub fn update(
        &mut self,
        att: &UnitQuaternion<f64>,
        gyro: &Vector3<f64>,
        limits: &MixerLimits,
        dt: f64,
    ) -> Vector3<f64> {
        let (_, _, yaw) = att.euler_angles();
        let lead = wrap_pi(self.target.z - yaw);
        if lead.abs() > YAW_ERROR_MAX {
            self.target.z = wrap_pi(yaw + lead.signum() * YAW_ERROR_MAX);
        }
        let target_q =
            UnitQuaternion::from_euler_angles(self.target.x, self.target.y, self.target.z);
        let error = (att.inverse() * target_q).scaled_axis();
        let ff = euler_rate_to_body(&self.target, &self.target_rate);
        let saturated = [limits.roll_pitch, limits.roll_pitch, limits.yaw];
        let mut demand = Vector3::zeros();
        for k in 0..3 {
            let l = self.limits[k];
            let correction = sqrt_controller(error[k], self.ang_p[k], l.accel_max, dt);
            self.rate_target[k] = (ff[k] + correction).clamp(-1.5 * l.rate_max, 1.5 * l.rate_max);
            let alpha = self.rate_pid[k].update(self.rate_target[k] - gyro[k], dt, saturated[k]);
            demand[k] = alpha / self.authority[k];
        }
        demand
    }
}

/// Euler-angle rates to body rates at Euler attitude `e`.
pub fn euler_rate_to_body(e: &Vector3<f64>, rate: &Vector3<f64>) -> Vector3<f64> {
    let (sr, cr) = e.x.sin_cos();
    let (sp, cp) = e.y.sin_cos();
    Vector3::new(
        rate.x - sp * rate.z,
        cr * rate.y + sr * cp * rate.z,
        -sr * rate.y + cr * cp * rate.z,
    )
}
