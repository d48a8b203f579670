//! ArduPilot-style position control (AC_PosControl): position error →
//! square-root controller → velocity target → velocity PID → acceleration →
//! lean angles and throttle. Horizontal NED x/y, vertical positive up.

use nalgebra::{Vector2, Vector3};

use super::airframe::GRAVITY;
use super::pid::Pid;
use super::shaping::sqrt_controller;

/// PSC_POSXY_P, PSC_POSZ_P, PSC_VELZ_P.
const POS_XY_P: f64 = 1.0;
const POS_Z_P: f64 = 1.0;
const VEL_Z_P: f64 = 5.0;
/// Correction limits (m/s², m/s).
const ACCEL_XY_MAX: f64 = 4.0;
const ACCEL_Z_MAX: f64 = 5.0;
const SPEED_XY_MAX: f64 = 12.0;
const CLIMB_MAX: f64 = 3.0;
const DESCENT_MAX: f64 = 2.5;

/// Where the autopilot wants the vehicle: a point moving along a trajectory,
/// with its velocity and acceleration as feed-forward, and a heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosTarget {
    /// NED (m).
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub acc: Vector3<f64>,
    pub yaw: f64,
    pub yaw_rate: f64,
}

impl PosTarget {
    pub fn hold(pos: Vector3<f64>, yaw: f64) -> PosTarget {
        PosTarget {
            pos,
            vel: Vector3::zeros(),
            acc: Vector3::zeros(),
            yaw,
            yaw_rate: 0.0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct PositionController {
    vel_xy: [Pid; 2],
    vel_z_i: Pid,
    /// ANGLE_MAX (rad).
    pub angle_max: f64,
}

impl Default for PositionController {
    fn default() -> Self {
        // PSC_VELXY_P 2, I 1, D 0.5 (5 Hz); IMAX 10 m/s².
        let xy = || Pid::new(2.0, 1.0, 0.25, 10.0, 5.0);
        PositionController {
            vel_xy: [xy(), xy()],
            vel_z_i: Pid::new(0.0, 1.0, 0.0, 3.0, 5.0),
            angle_max: 30f64.to_radians(),
        }
    }
}

impl PositionController {
    pub fn reset(&mut self) {
        for p in &mut self.vel_xy {
            p.reset();
        }
        self.vel_z_i.reset();
    }

    /// Lean angles (roll, pitch, rad) and throttle (thrust demand, before
    /// angle boost) for `target`, from position and velocity (NED) and the
    /// estimated yaw.
    pub fn update(
        &mut self,
        target: &PosTarget,
        pos: &Vector3<f64>,
        vel: &Vector3<f64>,
        yaw: f64,
        hover_throttle: f64,
        dt: f64,
    ) -> (f64, f64, f64) {
        // Horizontal.
        let err = Vector2::new(target.pos.x - pos.x, target.pos.y - pos.y);
        let dist = err.norm();
        let correction = if dist > 1e-9 {
            err * (sqrt_controller(dist, POS_XY_P, ACCEL_XY_MAX, dt) / dist)
        } else {
            Vector2::zeros()
        };
        let mut vel_cmd = Vector2::new(target.vel.x, target.vel.y) + correction;
        if vel_cmd.norm() > SPEED_XY_MAX {
            vel_cmd *= SPEED_XY_MAX / vel_cmd.norm();
        }
        let a_max = GRAVITY * self.angle_max.tan();
        let mut acc = Vector2::new(target.acc.x, target.acc.y);
        let saturated = acc.norm() >= a_max;
        for k in 0..2 {
            acc[k] += self.vel_xy[k].update(vel_cmd[k] - vel[k], dt, saturated);
        }
        if acc.norm() > a_max {
            acc *= a_max / acc.norm();
        }
        // accel_to_lean_angles: forward/right in the heading frame.
        let (sy, cy) = yaw.sin_cos();
        let fwd = acc.x * cy + acc.y * sy;
        let right = -acc.x * sy + acc.y * cy;
        let pitch = (-fwd / GRAVITY).atan();
        let roll = (right * pitch.cos() / GRAVITY).atan();

        // Vertical, positive up.
        let z_err = -target.pos.z + pos.z;
        let vz_cmd = (-target.vel.z + sqrt_controller(z_err, POS_Z_P, ACCEL_Z_MAX, dt))
            .clamp(-DESCENT_MAX, CLIMB_MAX);
        let vz_err = vz_cmd + vel.z;
        let a_up = (-target.acc.z + VEL_Z_P * vz_err).clamp(-ACCEL_Z_MAX, ACCEL_Z_MAX);
        let i = self.vel_z_i.update(vz_err, dt, false);
        let throttle = hover_throttle * (GRAVITY + a_up + i) / GRAVITY;
        (roll, pitch, throttle.clamp(0.0, 1.0))
    }
}
