//! A human pilot flying STABILIZE: the paper's movements (hover, translation,
//! rotation, circle, ascent, descent) as intents lasting a few seconds each,
//! flown by eye with human gains and lag, plus smooth random stick wander and
//! the occasional sharp input. The pilot keeps the vehicle within sight.

use nalgebra::{Vector2, Vector3};
use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;

use super::airframe::GRAVITY;
use super::shaping::wrap_pi;
use super::vehicle_view::VehicleView;

/// ANGLE_MAX (full stick lean).
pub const ANGLE_MAX: f64 = 30.0 * std::f64::consts::PI / 180.0;
/// Full-stick yaw rate.
pub const YAW_RATE_MAX: f64 = 200.0 * std::f64::consts::PI / 180.0;
/// How far from home the pilot lets it go (m).
const LEASH_M: f64 = 45.0;
/// Human reaction lag on the sticks (s).
const HAND_LAG_S: f64 = 0.12;

/// Stick positions: roll, pitch, yaw in −1..1 (pitch positive: nose up),
/// throttle in 0..1 (0.5 is mid-stick).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sticks {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub throttle: f64,
}

/// What the pilot is doing with the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PilotTask {
    TakeOff(f64),
    Fly,
    Land,
}

#[derive(Debug, Clone, Copy)]
enum Intent {
    Hover,
    Translate {
        course: f64,
        speed: f64,
        turn_nose: bool,
    },
    Rotate {
        rate: f64,
    },
    Circle {
        course: f64,
        speed: f64,
        turn_rate: f64,
    },
    Climb,
}

#[derive(Debug, Clone, Copy)]
struct Pulse {
    axis: usize,
    amplitude: f64,
    start_s: f64,
    length_s: f64,
}

#[derive(Debug, Clone)]
pub struct Pilot {
    rng: StdRng,
    intent: Intent,
    intent_until: f64,
    /// Smooth random stick wander (roll, pitch, yaw).
    wander: Vector3<f64>,
    pulse: Option<Pulse>,
    next_pulse_s: f64,
    alt_target: f64,
    hand: Sticks,
}

impl Pilot {
    pub fn new(mut rng: StdRng, alt_target: f64) -> Pilot {
        let next_pulse_s = rng.random_range(3.0..15.0);
        Pilot {
            rng,
            intent: Intent::Hover,
            intent_until: 0.0,
            wander: Vector3::zeros(),
            pulse: None,
            next_pulse_s,
            alt_target,
            hand: Sticks::default(),
        }
    }

    /// Hold the current altitude from now (taking over from the autopilot).
    pub fn take_over(&mut self, v: &VehicleView) {
        self.alt_target = v.altitude().max(2.0);
        self.intent = Intent::Hover;
        self.intent_until = v.t_s + 2.0;
        self.hand.throttle = 0.5;
    }

    pub fn sticks(&mut self, v: &VehicleView, task: PilotTask, dt: f64) -> Sticks {
        let flying = matches!(task, PilotTask::Fly);
        if flying && v.t_s >= self.intent_until {
            self.next_intent(v);
        }
        let (vel_wanted, mut yaw) = match task {
            PilotTask::Fly => self.intent_velocity_yaw(v, dt),
            _ => (Vector2::zeros(), 0.0),
        };
        let mut vel_wanted = vel_wanted;
        let home = -Vector2::new(v.pos.x, v.pos.y);
        if home.norm() > LEASH_M {
            vel_wanted = home.normalize() * 4.0;
        }

        // Fly the wanted ground velocity by eye: lean into the error.
        let vel = Vector2::new(v.vel.x, v.vel.y);
        let mut acc = 0.5 * (vel_wanted - vel);
        if acc.norm() > 3.5 {
            acc *= 3.5 / acc.norm();
        }
        let (sy, cy) = v.yaw.sin_cos();
        let fwd = acc.x * cy + acc.y * sy;
        let right = -acc.x * sy + acc.y * cy;
        let mut roll = (right / GRAVITY).atan() / ANGLE_MAX;
        let mut pitch = (-fwd / GRAVITY).atan() / ANGLE_MAX;

        // Wander and sharp inputs: only in the air and not while taking off.
        self.update_wander(dt);
        if flying {
            roll += self.wander.x;
            pitch += self.wander.y;
            yaw += self.wander.z;
            if let Some(p) = self.pulse_value(v.t_s) {
                match p.0 {
                    0 => roll += p.1,
                    1 => pitch += p.1,
                    _ => yaw += p.1,
                }
            }
        }

        let throttle = self.throttle(v, task, dt);
        let want = Sticks {
            roll: roll.clamp(-1.0, 1.0),
            pitch: pitch.clamp(-1.0, 1.0),
            yaw: yaw.clamp(-1.0, 1.0),
            throttle,
        };
        let k = 1.0 - (-dt / HAND_LAG_S).exp();
        self.hand.roll += k * (want.roll - self.hand.roll);
        self.hand.pitch += k * (want.pitch - self.hand.pitch);
        self.hand.yaw += k * (want.yaw - self.hand.yaw);
        // Throttle to zero at once on touchdown (pilots chop it).
        if throttle == 0.0 {
            self.hand.throttle = 0.0;
        } else {
            self.hand.throttle += k * (want.throttle - self.hand.throttle);
        }
        self.hand
    }

    fn throttle(&mut self, v: &VehicleView, task: PilotTask, dt: f64) -> f64 {
        match task {
            PilotTask::TakeOff(alt) => self.alt_target = alt,
            PilotTask::Land => {
                if v.landed {
                    return 0.0;
                }
                // Come down at about 0.8 m/s, then settle it on.
                self.alt_target = (self.alt_target.min(v.altitude()) - 0.8 * dt).max(-1.0);
            }
            PilotTask::Fly => {}
        }
        let climb = -v.vel.z;
        let correction =
            (0.06 * (self.alt_target - v.altitude()) - 0.18 * climb).clamp(-0.35, 0.35);
        (0.5 + correction).clamp(0.0, 1.0)
    }

    fn next_intent(&mut self, v: &VehicleView) {
        let r = &mut self.rng;
        let toward_home = (-v.pos.y).atan2(-v.pos.x);
        let far = v.pos.xy().norm() > 0.75 * LEASH_M;
        let pick: f64 = r.random();
        self.intent = if pick < 0.25 {
            Intent::Hover
        } else if pick < 0.55 {
            let course = if far {
                toward_home + r.random_range(-0.5..0.5)
            } else {
                r.random_range(-std::f64::consts::PI..std::f64::consts::PI)
            };
            Intent::Translate {
                course,
                speed: r.random_range(1.5..5.0),
                turn_nose: r.random_bool(0.5),
            }
        } else if pick < 0.7 {
            let rate = r.random_range(15f64..60.0).to_radians();
            Intent::Rotate {
                rate: if r.random_bool(0.5) { rate } else { -rate },
            }
        } else if pick < 0.85 {
            let speed = r.random_range(2.0..4.0);
            let radius = r.random_range(8.0..20.0);
            let sign = if r.random_bool(0.5) { 1.0 } else { -1.0 };
            Intent::Circle {
                course: v.yaw,
                speed,
                turn_rate: sign * speed / radius,
            }
        } else {
            let delta = r.random_range(3.0..12.0) * if r.random_bool(0.5) { 1.0 } else { -1.0 };
            self.alt_target = (v.altitude() + delta).clamp(3.0, 40.0);
            Intent::Climb
        };
        self.intent_until = v.t_s + self.rng.random_range(4.0..15.0);
    }

    /// Ground velocity the pilot is after, and the yaw stick the intent needs.
    fn intent_velocity_yaw(&mut self, v: &VehicleView, dt: f64) -> (Vector2<f64>, f64) {
        match &mut self.intent {
            Intent::Hover | Intent::Climb => (Vector2::zeros(), 0.0),
            Intent::Translate {
                course,
                speed,
                turn_nose,
            } => {
                let yaw = if *turn_nose {
                    (0.8 * wrap_pi(*course - v.yaw)).clamp(-0.4, 0.4)
                } else {
                    0.0
                };
                (Vector2::new(course.cos(), course.sin()) * *speed, yaw)
            }
            Intent::Rotate { rate } => (Vector2::zeros(), *rate / YAW_RATE_MAX),
            Intent::Circle {
                course,
                speed,
                turn_rate,
            } => {
                *course = wrap_pi(*course + *turn_rate * dt);
                let yaw = *turn_rate / YAW_RATE_MAX + 0.5 * wrap_pi(*course - v.yaw);
                (Vector2::new(course.cos(), course.sin()) * *speed, yaw)
            }
        }
    }

    fn update_wander(&mut self, dt: f64) {
        // Gauss–Markov: σ 0.04 stick (≈1.2°) on roll/pitch, 0.03 on yaw.
        let sigma = [0.04, 0.04, 0.03];
        let tau = [0.7, 0.7, 1.0];
        for k in 0..3 {
            let a = (-dt / tau[k]).exp();
            let n: f64 = self.rng.sample(StandardNormal);
            self.wander[k] = a * self.wander[k] + (1.0 - a * a).sqrt() * sigma[k] * n;
        }
    }

    /// The sharp input in progress, as (axis, stick offset).
    fn pulse_value(&mut self, t: f64) -> Option<(usize, f64)> {
        if self.pulse.is_none() && t >= self.next_pulse_s {
            let axis = if self.rng.random_bool(0.8) {
                self.rng.random_range(0..2)
            } else {
                2
            };
            let amplitude = self.rng.random_range(0.3..0.8)
                * if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
            self.pulse = Some(Pulse {
                axis,
                amplitude,
                start_s: t,
                length_s: self.rng.random_range(0.15..0.6),
            });
            self.next_pulse_s = t + self.rng.random_range(8.0..30.0);
        }
        let p = self.pulse?;
        if t > p.start_s + p.length_s {
            self.pulse = None;
            return None;
        }
        Some((p.axis, p.amplitude))
    }
}

/// ArduCopter's pilot throttle curve (Mode::get_pilot_desired_throttle):
/// mid-stick is the hover throttle, cubic expo either side.
pub fn stick_to_throttle(stick: f64, hover: f64) -> f64 {
    let stick = stick.clamp(0.0, 1.0);
    let mid = 0.5;
    let input = if stick < mid {
        stick * 0.5 / mid
    } else {
        0.5 + (stick - mid) * 0.5 / (1.0 - mid)
    };
    let expo = (-(hover - 0.5) / 0.375).clamp(-0.5, 1.0);
    input * (1.0 - expo) + expo * input * input * input
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mid_stick_is_hover_throttle() {
        for h in [0.3, 0.45, 0.6] {
            assert!((stick_to_throttle(0.5, h) - h).abs() < 1e-12);
            assert_eq!(stick_to_throttle(0.0, h), 0.0);
            assert!((stick_to_throttle(1.0, h) - 1.0).abs() < 1e-12);
        }
    }
}
