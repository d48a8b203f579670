//! The vehicle's physical parameters: a quad X of 250–650 mm, ArduCopter
//! motor order, with everything the dynamics, motors and controller need.

use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::SimError;

/// Standard gravity (m/s²), the value ArduPilot uses for milli-g.
pub const GRAVITY: f64 = 9.80665;
/// Sea-level air density (kg/m³).
pub const AIR_DENSITY: f64 = 1.225;

/// Motor positions as unit vectors in the body frame (FRD: x forward,
/// y right, z down), in ArduCopter's quad-X order: 1 front-right,
/// 2 back-left, 3 front-left, 4 back-right.
pub const MOTOR_DIRS: [[f64; 2]; 4] = [
    [
        std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    ],
    [
        -std::f64::consts::FRAC_1_SQRT_2,
        -std::f64::consts::FRAC_1_SQRT_2,
    ],
    [
        std::f64::consts::FRAC_1_SQRT_2,
        -std::f64::consts::FRAC_1_SQRT_2,
    ],
    [
        -std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    ],
];

/// Propeller spin seen from above: +1 counter-clockwise (motors 1, 2),
/// −1 clockwise (3, 4). A CCW propeller's drag torque yaws the body
/// clockwise from above, which is positive yaw in FRD.
pub const MOTOR_SPIN: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

/// ArduPilot's MOT_SPIN_ARM, MOT_SPIN_MIN, MOT_SPIN_MAX defaults.
pub const SPIN_ARM: f64 = 0.10;
pub const SPIN_MIN: f64 = 0.15;
pub const SPIN_MAX: f64 = 0.95;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Airframe {
    /// Take-off mass (kg).
    pub mass_kg: f64,
    /// Centre-to-motor distance (m); the frame "size" is twice this.
    pub arm_m: f64,
    /// Principal moments of inertia Ixx, Iyy, Izz (kg·m²).
    pub inertia: [f64; 3],
    /// Propeller diameter (m).
    pub prop_diameter_m: f64,
    /// Thrust coefficient: F = k_t·Ω² (N·s²/rad²).
    pub k_thrust: f64,
    /// Drag-torque coefficient: M = k_m·Ω² (N·m·s²/rad²).
    pub k_torque: f64,
    /// Rotor speed at full throttle (rad/s).
    pub omega_max: f64,
    /// First-order rotor-speed time constant (s).
    pub motor_tau_s: f64,
    /// MOT_THST_HOVER: thrust demand (0..1, after linearisation) at hover.
    pub hover_throttle: f64,
    /// MOT_THST_EXPO: curvature of the ESC/motor thrust curve, which the mixer
    /// linearises (thrust fraction = (1−e)·a + e·a²).
    pub thrust_expo: f64,
    /// Linear translational drag (N per m/s).
    pub drag_linear: f64,
    /// Quadratic translational drag (N per (m/s)²).
    pub drag_quadratic: f64,
    /// Post-filter vibration amplitude on the gyro (rad/s) and accelerometer
    /// (m/s²) at hover rotor speed; grows with Ω² (rotor imbalance).
    pub vibration_gyro: f64,
    pub vibration_accel: f64,
    /// Per motor and axis phase of the vibration (rad), fixed per airframe.
    pub vibration_phase: [[f64; 3]; 4],
    /// Per-motor factor on k_thrust and k_torque: no two motor-propeller
    /// pairs are the same (so hover PWMs differ, as in real logs).
    pub motor_scale: [f64; 4],
}

impl Airframe {
    /// A plausible real quad X of 250–650 mm, drawn from `rng`.
    pub fn random<R: Rng>(rng: &mut R) -> Airframe {
        let arm_m = rng.random_range(0.125..0.325);
        // 0 for a 250 mm racer, 1 for a 650 mm heavy lifter.
        let size = (arm_m - 0.125) / 0.2;
        let mass_kg = ((0.55 + 1.9 * size) * rng.random_range(0.8..1.25_f64)).clamp(0.5, 2.5);
        // Hover throttle and thrust curve such that hover PWM stays where real
        // quads hover (1300–1700 µs): builders don't fly one with no headroom.
        let (hover_throttle, thrust_expo) = loop {
            let h = rng.random_range(0.3..0.6);
            let e = rng.random_range(0.25..0.65);
            let pwm = actuator_to_pwm(thrust_to_actuator(h, e));
            if (1300.0..=1700.0).contains(&pwm) {
                break (h, e);
            }
        };
        let prop_diameter_m = arm_m * rng.random_range(1.0..1.2);
        let motor_tau_s = (0.015 + 0.03 * size) * rng.random_range(0.85..1.15);
        let vibration_phase = std::array::from_fn(|_| {
            std::array::from_fn(|_| rng.random_range(0.0..std::f64::consts::TAU))
        });
        let inertia = inertia_of(mass_kg, arm_m, rng.random_range(0.3..0.45));
        let drag_linear = rng.random_range(0.05..0.15) * mass_kg;
        let frontal_area = 0.15 * (2.0 * arm_m).powi(2);
        let drag_quadratic = 0.5 * AIR_DENSITY * rng.random_range(0.8..1.2) * frontal_area;
        let torque_ratio = rng.random_range(0.06..0.08) * prop_diameter_m;
        Airframe::from_parts(AirframeParts {
            mass_kg,
            arm_m,
            inertia,
            prop_diameter_m,
            hover_throttle,
            thrust_expo,
            torque_ratio,
            motor_tau_s,
            drag_linear,
            drag_quadratic,
            vibration_gyro: rng.random_range(0.005..0.03),
            vibration_accel: rng.random_range(0.2..1.2),
            vibration_phase,
            motor_scale: std::array::from_fn(|_| rng.random_range(0.97..1.03)),
        })
    }

    /// Derive the rotor constants from the primary parameters: maximum thrust
    /// from the hover throttle, maximum rotor speed from a propeller of
    /// thrust coefficient C_T ≈ 0.1 (T = C_T·ρ·n²·D⁴).
    pub fn from_parts(p: AirframeParts) -> Airframe {
        let t_max = p.mass_kg * GRAVITY / (4.0 * p.hover_throttle);
        let n_max = (t_max / (0.1 * AIR_DENSITY * p.prop_diameter_m.powi(4))).sqrt();
        let omega_max = n_max * std::f64::consts::TAU;
        let k_thrust = t_max / (omega_max * omega_max);
        Airframe {
            mass_kg: p.mass_kg,
            arm_m: p.arm_m,
            inertia: p.inertia,
            prop_diameter_m: p.prop_diameter_m,
            k_thrust,
            k_torque: k_thrust * p.torque_ratio,
            omega_max,
            motor_tau_s: p.motor_tau_s,
            hover_throttle: p.hover_throttle,
            thrust_expo: p.thrust_expo,
            drag_linear: p.drag_linear,
            drag_quadratic: p.drag_quadratic,
            vibration_gyro: p.vibration_gyro,
            vibration_accel: p.vibration_accel,
            vibration_phase: p.vibration_phase,
            motor_scale: p.motor_scale,
        }
    }

    /// Reject parameters that are not a flyable quad (a given airframe comes
    /// from outside).
    pub fn validate(&self) -> Result<(), SimError> {
        let checks: [(&str, f64, f64, f64); 13] = [
            ("mass_kg", self.mass_kg, 0.05, 50.0),
            ("arm_m", self.arm_m, 0.02, 2.0),
            ("inertia[0]", self.inertia[0], 1e-6, 10.0),
            ("inertia[1]", self.inertia[1], 1e-6, 10.0),
            ("inertia[2]", self.inertia[2], 1e-6, 10.0),
            ("prop_diameter_m", self.prop_diameter_m, 0.02, 2.0),
            ("k_thrust", self.k_thrust, 1e-12, 1.0),
            ("omega_max", self.omega_max, 10.0, 1e5),
            ("motor_tau_s", self.motor_tau_s, 0.001, 0.5),
            ("hover_throttle", self.hover_throttle, 0.1, 0.8),
            ("thrust_expo", self.thrust_expo, 0.0, 1.0),
            ("vibration_gyro", self.vibration_gyro, 0.0, 1.0),
            ("vibration_accel", self.vibration_accel, 0.0, 20.0),
        ];
        for (name, v, lo, hi) in checks {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(SimError::Airframe(format!(
                    "{name} = {v} is outside [{lo}, {hi}]"
                )));
            }
        }
        for (i, m) in self.motor_scale.iter().enumerate() {
            if !(m.is_finite() && (0.8..=1.2).contains(m)) {
                return Err(SimError::Airframe(format!(
                    "motor_scale[{i}] = {m} is outside [0.8, 1.2]"
                )));
            }
        }
        for (name, v) in [
            ("k_torque", self.k_torque),
            ("drag_linear", self.drag_linear),
            ("drag_quadratic", self.drag_quadratic),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::Airframe(format!("{name} = {v} must be ≥ 0")));
            }
        }
        Ok(())
    }

    /// Maximum thrust of a nominal motor (N).
    pub fn max_thrust(&self) -> f64 {
        self.k_thrust * self.omega_max * self.omega_max
    }

    pub fn inertia_vec(&self) -> Vector3<f64> {
        Vector3::from(self.inertia)
    }

    /// PWM (µs) of every motor in a steady hover.
    pub fn hover_pwm(&self) -> f64 {
        actuator_to_pwm(thrust_to_actuator(self.hover_throttle, self.thrust_expo))
    }

    /// Rotor speed at hover (rad/s).
    pub fn hover_omega(&self) -> f64 {
        self.omega_max * self.hover_throttle.sqrt()
    }

    /// Angular acceleration (rad/s²) about x, y, z per unit of the mixer's
    /// roll, pitch, yaw demand (ArduPilot normalises the factors to ±0.5):
    /// what a rate-loop tune scales its gains by.
    pub fn authority(&self) -> Vector3<f64> {
        let t_max = self.max_thrust();
        let lever = self.arm_m * std::f64::consts::FRAC_1_SQRT_2;
        // Four motors, each ±0.5·T_max per unit demand, at lever `lever`.
        let roll = 4.0 * 0.5 * t_max * lever;
        let yaw = 4.0 * 0.5 * t_max * (self.k_torque / self.k_thrust);
        Vector3::new(
            roll / self.inertia[0],
            roll / self.inertia[1],
            yaw / self.inertia[2],
        )
    }

    /// Motor positions (m) in the body frame.
    pub fn motor_position(&self, i: usize) -> Vector3<f64> {
        Vector3::new(
            MOTOR_DIRS[i][0] * self.arm_m,
            MOTOR_DIRS[i][1] * self.arm_m,
            0.0,
        )
    }
}

/// The primary parameters an [`Airframe`] is built from.
#[derive(Debug, Clone)]
pub struct AirframeParts {
    pub mass_kg: f64,
    pub arm_m: f64,
    pub inertia: [f64; 3],
    pub prop_diameter_m: f64,
    pub hover_throttle: f64,
    pub thrust_expo: f64,
    /// k_torque / k_thrust (m).
    pub torque_ratio: f64,
    pub motor_tau_s: f64,
    pub drag_linear: f64,
    pub drag_quadratic: f64,
    pub vibration_gyro: f64,
    pub vibration_accel: f64,
    pub vibration_phase: [[f64; 3]; 4],
    pub motor_scale: [f64; 4],
}

/// Inertia of a quad: a fraction `arm_fraction` of the mass in motors, props
/// and arms, lumped at 0.85 of the arm; the rest a flat box at the centre.
pub fn inertia_of(mass_kg: f64, arm_m: f64, arm_fraction: f64) -> [f64; 3] {
    let r = 0.85 * arm_m;
    let m_arms = arm_fraction * mass_kg;
    let m_body = mass_kg - m_arms;
    let (a, c) = (0.7 * arm_m, 0.35 * arm_m);
    // Four point masses at (±r/√2, ±r/√2): Σy² = 2r², Σ(x²+y²) = 4r².
    let ixx = m_arms * r * r / 2.0 + m_body * (a * a + c * c) / 12.0;
    let izz = m_arms * r * r + m_body * (2.0 * a * a) / 12.0;
    [ixx, ixx, izz]
}

/// ArduPilot's thrust linearisation (AP_MotorsMulticopter::thrust_to_actuator):
/// invert thrust = (1−e)·a + e·a², then map into the spin range.
pub fn thrust_to_actuator(thrust: f64, expo: f64) -> f64 {
    let thrust = thrust.clamp(0.0, 1.0);
    let lin = if expo <= 1e-6 {
        thrust
    } else {
        (-(1.0 - expo) + ((1.0 - expo).powi(2) + 4.0 * expo * thrust).sqrt()) / (2.0 * expo)
    };
    SPIN_MIN + (SPIN_MAX - SPIN_MIN) * lin
}

/// Actuator fraction (0..1) to PWM with MOT_PWM_MIN 1000, MOT_PWM_MAX 2000.
pub fn actuator_to_pwm(actuator: f64) -> f64 {
    1000.0 + 1000.0 * actuator.clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn random_airframes_are_real_quads() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..200 {
            let a = Airframe::random(&mut rng);
            a.validate().unwrap();
            assert!((0.5..=2.5).contains(&a.mass_kg));
            assert!((0.125..=0.325).contains(&a.arm_m));
            assert!((0.3..0.6).contains(&a.hover_throttle));
            assert!((1300.0..=1700.0).contains(&a.hover_pwm()));
            // Thrust-to-weight of real quads: 1.6 (heavy) .. 3.4 (light).
            let tw = 4.0 * a.max_thrust() / (a.mass_kg * GRAVITY);
            assert!((1.6..3.4).contains(&tw), "T/W {tw}");
            // Max rotor speed: 4000 rpm (15" props) .. 25000 rpm (5").
            let rpm = a.omega_max * 60.0 / std::f64::consts::TAU;
            assert!((3000.0..25000.0).contains(&rpm), "rpm {rpm}");
        }
    }

    #[test]
    fn linearisation_inverts_the_thrust_curve() {
        for e in [0.0, 0.3, 0.65] {
            for t in [0.0, 0.2, 0.5, 0.9, 1.0] {
                let a = (thrust_to_actuator(t, e) - SPIN_MIN) / (SPIN_MAX - SPIN_MIN);
                let back = (1.0 - e) * a + e * a * a;
                assert!((back - t).abs() < 1e-12, "e={e} t={t} back={back}");
            }
        }
    }
}
