//! The flight controller's cascade for one 400 Hz tick: command (pilot
//! sticks or autopilot target) → position control → attitude control →
//! rate control → mixer → PWM, with ArduPilot's spool states on the ground.

use nalgebra::{UnitQuaternion, Vector3};

use super::airframe::{actuator_to_pwm, Airframe, SPIN_ARM};
use super::attitude_control::AttitudeController;
use super::mixer::{mix, to_pwm, MixerLimits};
use super::position_control::{PosTarget, PositionController};

/// MOT_PWM_MIN: what a disarmed vehicle outputs.
pub const PWM_DISARMED: u16 = 1000;

/// What the flight mode asks of the controller this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Motors off (PWM at minimum).
    Disarmed,
    /// Armed on the ground, propellers idling at MOT_SPIN_ARM.
    GroundIdle,
    /// STABILIZE: lean angles (rad), yaw rate (rad/s), throttle (0..1, after
    /// the pilot's throttle curve, before angle boost).
    Stabilize {
        roll: f64,
        pitch: f64,
        yaw_rate: f64,
        throttle: f64,
    },
    /// AUTO/LAND: follow a position target.
    Position(PosTarget),
}

/// The controller's view of the vehicle (estimates, not truth).
#[derive(Debug, Clone, Copy)]
pub struct Feedback {
    pub att: UnitQuaternion<f64>,
    /// Bias-corrected gyro (rad/s).
    pub gyro: Vector3<f64>,
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub landed: bool,
}

#[derive(Debug, Clone)]
pub struct Controller {
    att: AttitudeController,
    pos: PositionController,
    limits: MixerLimits,
    hover_throttle: f64,
    thrust_expo: f64,
    /// Thrust demands of the last tick (0..1).
    pub thrust_demand: [f64; 4],
}

impl Controller {
    pub fn new(af: &Airframe) -> Controller {
        Controller {
            att: AttitudeController::new(af),
            pos: PositionController::default(),
            limits: MixerLimits::default(),
            hover_throttle: af.hover_throttle,
            thrust_expo: af.thrust_expo,
            thrust_demand: [0.0; 4],
        }
    }

    pub fn limits(&self) -> MixerLimits {
        self.limits
    }

    /// Body-rate target of the last tick.
    pub fn rate_target(&self) -> Vector3<f64> {
        self.att.rate_target
    }

    pub fn update(&mut self, cmd: &Command, fb: &Feedback, dt: f64) -> [u16; 4] {
        let (roll_demand_throttle, heading) = match *cmd {
            Command::Disarmed => {
                self.idle(fb);
                return [PWM_DISARMED; 4];
            }
            Command::GroundIdle => {
                self.idle(fb);
                return [actuator_to_pwm(SPIN_ARM).round() as u16; 4];
            }
            Command::Stabilize { throttle, .. } if fb.landed && throttle < 0.05 => {
                self.idle(fb);
                return [actuator_to_pwm(SPIN_ARM).round() as u16; 4];
            }
            Command::Stabilize {
                roll,
                pitch,
                yaw_rate,
                throttle,
            } => ((roll, pitch, throttle), Heading::Rate(yaw_rate)),
            Command::Position(target) => {
                let (_, _, yaw) = fb.att.euler_angles();
                let (roll, pitch, throttle) =
                    self.pos
                        .update(&target, &fb.pos, &fb.vel, yaw, self.hover_throttle, dt);
                (
                    (roll, pitch, throttle),
                    Heading::Angle(target.yaw, target.yaw_rate),
                )
            }
        };
        let (roll, pitch, throttle) = roll_demand_throttle;
        if fb.landed {
            // ArduPilot keeps the integrators empty until lift-off.
            self.att.relax_integrators();
            self.pos.reset();
        }
        match heading {
            Heading::Rate(r) => self.att.input_angles_yaw_rate(roll, pitch, r, dt),
            Heading::Angle(y, r) => self.att.input_angles_heading(roll, pitch, y, r, dt),
        }
        let demand = self.att.update(&fb.att, &fb.gyro, &self.limits, dt);
        let (thrust, limits) = mix(demand.x, demand.y, demand.z, angle_boost(throttle, &fb.att));
        self.limits = limits;
        self.thrust_demand = thrust;
        to_pwm(&thrust, self.thrust_expo)
    }

    fn idle(&mut self, fb: &Feedback) {
        self.att.reset(&fb.att);
        self.pos.reset();
        self.limits = MixerLimits::default();
        self.thrust_demand = [0.0; 4];
    }
}

enum Heading {
    Rate(f64),
    Angle(f64, f64),
}

/// AC_AttitudeControl_Multi::get_throttle_boosted: hold altitude when
/// leaning, fade out when (nearly) inverted.
fn angle_boost(throttle: f64, att: &UnitQuaternion<f64>) -> f64 {
    let (r, p, _) = att.euler_angles();
    let cos_tilt = r.cos() * p.cos();
    let inverted = (2.0 * cos_tilt).clamp(0.0, 1.0);
    let boost = 1.0 / cos_tilt.clamp(0.5, 1.0);
    (throttle * inverted * boost).clamp(0.0, 1.0)
}
