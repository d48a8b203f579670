//! 6-DOF rigid body in NED (world) and FRD (body) frames, with ground contact.
//!
//! Integration: semi-implicit (symplectic) Euler at the controller's rate.
//! ArduPilot's rate loop runs at 400 Hz and holds its outputs between ticks,
//! so forces are piecewise constant over a step anyway; the motor lag is
//! integrated exactly (see `motors`), the attitude by the exact rotation of a
//! constant body rate over the step. RK4 would cost four force evaluations for
//! accuracy the zero-order hold throws away, and semi-implicit Euler keeps the
//! stiff-ish closed loop stable at dt/τ ≤ 0.2.

use nalgebra::{UnitQuaternion, Vector3};

use super::airframe::{Airframe, GRAVITY, MOTOR_SPIN};
use super::motors::Motors;

#[derive(Debug, Clone)]
pub struct RigidBody {
    /// Position (m), NED relative to home; z = 0 is the ground.
    pub pos: Vector3<f64>,
    /// Velocity (m/s), NED.
    pub vel: Vector3<f64>,
    /// Attitude, body → NED.
    pub att: UnitQuaternion<f64>,
    /// Body rates p, q, r (rad/s), FRD.
    pub rates: Vector3<f64>,
    /// Acceleration (m/s², NED) and angular acceleration (rad/s², body)
    /// applied over the last step.
    pub acc: Vector3<f64>,
    pub ang_acc: Vector3<f64>,
    /// What an ideal accelerometer reads (m/s², body): (a − g) in body axes.
    pub specific_force: Vector3<f64>,
    /// Resting on the ground (normal force holds it; no motion).
    pub landed: bool,
}

/// Forces and torques of one step, kept for the truth record.
#[derive(Debug, Clone, Copy, Default)]
pub struct Loads {
    pub thrust: [f64; 4],
    /// Body torque from the rotors (N·m).
    pub torque: Vector3<f64>,
    /// Aerodynamic drag (N, NED).
    pub drag: Vector3<f64>,
}

impl RigidBody {
    pub fn on_ground(yaw: f64) -> RigidBody {
        RigidBody {
            pos: Vector3::zeros(),
            vel: Vector3::zeros(),
            att: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            rates: Vector3::zeros(),
            acc: Vector3::zeros(),
            ang_acc: Vector3::zeros(),
            specific_force: Vector3::new(0.0, 0.0, -GRAVITY),
            landed: true,
        }
    }

    pub fn hovering(altitude_m: f64, yaw: f64) -> RigidBody {
        RigidBody {
            pos: Vector3::new(0.0, 0.0, -altitude_m),
            landed: false,
            ..RigidBody::on_ground(yaw)
        }
    }

    pub fn altitude(&self) -> f64 {
        -self.pos.z
    }

    /// Roll, pitch, yaw (rad).
    pub fn euler(&self) -> (f64, f64, f64) {
        self.att.euler_angles()
    }

    /// Rotor loads for the current rotor speeds.
    pub fn loads(
        af: &Airframe,
        motors: &Motors,
        air_vel: Vector3<f64>,
        vel: Vector3<f64>,
    ) -> Loads {
        let thrust = motors.thrusts(af);
        let mut torque = Vector3::zeros();
        for (i, t) in thrust.iter().enumerate() {
            let r = af.motor_position(i);
            torque += r.cross(&Vector3::new(0.0, 0.0, -t));
            let k_m = af.k_torque * af.motor_scale[i];
            torque.z += MOTOR_SPIN[i] * k_m * motors.omega[i] * motors.omega[i];
        }
        let rel = vel - air_vel;
        let drag = -af.drag_linear * rel - af.drag_quadratic * rel.norm() * rel;
        Loads {
            thrust,
            torque,
            drag,
        }
    }

    /// Advance by `dt` under `loads` (semi-implicit Euler).
    pub fn step(&mut self, af: &Airframe, loads: &Loads, dt: f64) {
        let total_thrust: f64 = loads.thrust.iter().sum();
        let thrust_ned = self.att * Vector3::new(0.0, 0.0, -total_thrust);
        let gravity = Vector3::new(0.0, 0.0, af.mass_kg * GRAVITY);
        let force = thrust_ned + gravity + loads.drag;

        if self.landed {
            // Lifts off once the thrust's upward part outweighs the vehicle.
            if -thrust_ned.z > af.mass_kg * GRAVITY {
                self.landed = false;
            } else {
                self.rest();
                return;
            }
        }

        let inertia = af.inertia_vec();
        let gyroscopic = self.rates.cross(&inertia.component_mul(&self.rates));
        self.ang_acc = (loads.torque - gyroscopic).component_div(&inertia);
        self.acc = force / af.mass_kg;
        self.specific_force = self.att.inverse() * (self.acc - Vector3::new(0.0, 0.0, GRAVITY));

        self.vel += self.acc * dt;
        self.pos += self.vel * dt;
        self.rates += self.ang_acc * dt;
        self.att *= UnitQuaternion::from_scaled_axis(self.rates * dt);

        // Touchdown: the ground stops it (no bounce).
        if self.pos.z >= 0.0 && self.vel.z >= 0.0 {
            self.pos.z = 0.0;
            self.landed = true;
            self.rest();
        }
    }

    /// On the ground: level, still, the accelerometer reading −g on z.
    fn rest(&mut self) {
        let (_, _, yaw) = self.euler();
        self.att = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        self.pos.z = 0.0;
        self.vel = Vector3::zeros();
        self.rates = Vector3::zeros();
        self.acc = Vector3::zeros();
        self.ang_acc = Vector3::zeros();
        self.specific_force = Vector3::new(0.0, 0.0, -GRAVITY);
    }
}
