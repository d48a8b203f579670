//! ESC + motor + propeller: PWM in, rotor speed out through a first-order
//! lag, thrust and drag torque proportional to Ω².

use super::airframe::{Airframe, SPIN_ARM, SPIN_MAX, SPIN_MIN};

/// Rotor speed at MOT_SPIN_ARM as a fraction of the maximum: an idling
/// propeller turns but lifts next to nothing.
const IDLE_OMEGA_FRACTION: f64 = 0.12;

#[derive(Debug, Clone)]
pub struct Motors {
    /// Rotor speeds Ω (rad/s).
    pub omega: [f64; 4],
    /// Rotor angles (rad, wrapped), which phase the vibration.
    pub angle: [f64; 4],
}

impl Motors {
    pub fn stopped() -> Motors {
        Motors {
            omega: [0.0; 4],
            angle: [0.0; 4],
        }
    }

    pub fn at_speed(omega: f64) -> Motors {
        Motors {
            omega: [omega; 4],
            angle: [0.0, 1.3, 2.6, 3.9],
        }
    }

    /// Advance by `dt` with PWM held (zero-order hold, as an ESC sees it):
    /// the first-order lag is integrated exactly.
    pub fn update(&mut self, af: &Airframe, pwm: &[u16; 4], dt: f64) {
        let k = 1.0 - (-dt / af.motor_tau_s).exp();
        for (i, &p) in pwm.iter().enumerate() {
            let target = steady_omega(af, p);
            let old = self.omega[i];
            self.omega[i] += (target - old) * k;
            let mean = 0.5 * (old + self.omega[i]);
            self.angle[i] = (self.angle[i] + mean * dt).rem_euclid(std::f64::consts::TAU);
        }
    }

    pub fn thrust(&self, af: &Airframe, i: usize) -> f64 {
        af.k_thrust * af.motor_scale[i] * self.omega[i] * self.omega[i]
    }

    pub fn thrusts(&self, af: &Airframe) -> [f64; 4] {
        std::array::from_fn(|i| self.thrust(af, i))
    }
}

/// The rotor speed a PWM settles to: the ESC's thrust curve
/// (thrust fraction = (1−e)·a + e·a² over the spin range, so that ArduPilot's
/// linearisation makes thrust proportional to its demand), and an idle speed
/// below MOT_SPIN_MIN.
pub fn steady_omega(af: &Airframe, pwm: u16) -> f64 {
    let actuator = ((pwm as f64 - 1000.0) / 1000.0).clamp(0.0, 1.0);
    if actuator < 0.5 * SPIN_ARM {
        return 0.0;
    }
    let a = ((actuator - SPIN_MIN) / (SPIN_MAX - SPIN_MIN)).clamp(0.0, 1.0);
    let e = af.thrust_expo;
    let thrust_fraction = (1.0 - e) * a + e * a * a;
    let idle = IDLE_OMEGA_FRACTION * af.omega_max * (actuator / SPIN_ARM).min(1.0);
    (af.omega_max * thrust_fraction.sqrt()).max(idle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::airframe::{actuator_to_pwm, thrust_to_actuator};
    use rand::SeedableRng;

    #[test]
    fn hover_pwm_gives_hover_thrust_after_the_lag() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let af = Airframe::random(&mut rng);
        let pwm = actuator_to_pwm(thrust_to_actuator(af.hover_throttle, af.thrust_expo));
        let pwm = [pwm.round() as u16; 4];
        let mut m = Motors::stopped();
        // One time constant: 63 % of the way.
        let dt = 0.0025;
        let n = (af.motor_tau_s / dt).round() as usize;
        for _ in 0..n {
            m.update(&af, &pwm, dt);
        }
        let target = steady_omega(&af, pwm[0]);
        let frac = m.omega[0] / target;
        assert!((frac - 0.632).abs() < 0.05, "after τ: {frac}");
        for _ in 0..2000 {
            m.update(&af, &pwm, dt);
        }
        // Nominal motors (the per-motor factor aside).
        let total: f64 = (0..4).map(|i| m.thrust(&af, i) / af.motor_scale[i]).sum();
        let weight = af.mass_kg * crate::sim::airframe::GRAVITY;
        // PWM is quantised to 1 µs: within 0.5 %.
        assert!((total / weight - 1.0).abs() < 0.005, "{total} vs {weight}");
        assert_eq!(steady_omega(&af, 1000), 0.0);
    }
}
