//! The quad-X motor mixer (AP_MotorsMatrix): roll, pitch, yaw demands and
//! throttle to four thrust demands, attitude before yaw before throttle when
//! the motors saturate, then thrust linearisation to PWM.

use super::airframe::{actuator_to_pwm, thrust_to_actuator, MOTOR_DIRS, MOTOR_SPIN};

/// MOT_YAW_HEADROOM: yaw always gets this much, even at saturation.
const YAW_HEADROOM: f64 = 0.2;

/// Which demands had to be cut last time (for the PIDs' anti-windup).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MixerLimits {
    pub roll_pitch: bool,
    pub yaw: bool,
    pub throttle_low: bool,
    pub throttle_high: bool,
}

/// ArduPilot's normalised factors: roll −y, pitch +x, yaw by spin, each ±0.5.
fn factors(i: usize) -> (f64, f64, f64) {
    let [x, y] = MOTOR_DIRS[i];
    let s = std::f64::consts::FRAC_1_SQRT_2;
    (-y * s, x * s, 0.5 * MOTOR_SPIN[i])
}

/// Mix demands (roll, pitch, yaw in thrust units, throttle 0..1) into
/// per-motor thrust demands in 0..1.
pub fn mix(roll: f64, pitch: f64, yaw: f64, throttle: f64) -> ([f64; 4], MixerLimits) {
    let mut limits = MixerLimits::default();
    let throttle_in = throttle.clamp(0.0, 1.0);
    let f: [(f64, f64, f64); 4] = std::array::from_fn(factors);
    let rp: [f64; 4] = std::array::from_fn(|i| roll * f[i].0 + pitch * f[i].1);

    // How much yaw fits on top of roll and pitch at this throttle.
    let mut yaw_allowed = f64::INFINITY;
    for i in 0..4 {
        let yf = f[i].2;
        let room = if yaw * yf > 0.0 {
            1.0 - (throttle_in + rp[i])
        } else {
            throttle_in + rp[i]
        };
        yaw_allowed = yaw_allowed.min(room.max(0.0) / yf.abs());
    }
    let yaw_allowed = yaw_allowed.max(YAW_HEADROOM);
    let yaw = if yaw.abs() > yaw_allowed {
        limits.yaw = true;
        yaw.signum() * yaw_allowed
    } else {
        yaw
    };

    let rpy: [f64; 4] = std::array::from_fn(|i| rp[i] + yaw * f[i].2);
    let lo = rpy.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = rpy.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mut scale = 1.0;
    if hi - lo > 1.0 {
        scale = 1.0 / (hi - lo);
        limits.roll_pitch = true;
        limits.yaw = true;
    }
    // Throttle moves to make room for attitude.
    let t_lo = -lo * scale;
    let t_hi = 1.0 - hi * scale;
    let t = if throttle_in < t_lo {
        limits.throttle_low = true;
        t_lo
    } else if throttle_in > t_hi {
        limits.throttle_high = true;
        t_hi
    } else {
        throttle_in
    };
    let out = std::array::from_fn(|i| (t + scale * rpy[i]).clamp(0.0, 1.0));
    (out, limits)
}

/// Thrust demands to PWM (µs, quantised to 1 µs as the timer is).
pub fn to_pwm(thrust: &[f64; 4], expo: f64) -> [u16; 4] {
    std::array::from_fn(|i| actuator_to_pwm(thrust_to_actuator(thrust[i], expo)).round() as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roll_right_slows_the_right_motors() {
        let (t, l) = mix(0.2, 0.0, 0.0, 0.5);
        // Motors 1 (front-right) and 4 (back-right) slow down.
        assert!(t[0] < 0.5 && t[3] < 0.5 && t[1] > 0.5 && t[2] > 0.5);
        assert_eq!(l, MixerLimits::default());
        let (t, _) = mix(0.0, 0.2, 0.0, 0.5);
        // Nose up: front motors 1 and 3 speed up.
        assert!(t[0] > 0.5 && t[2] > 0.5 && t[1] < 0.5 && t[3] < 0.5);
        let (t, _) = mix(0.0, 0.0, 0.2, 0.5);
        // Yaw right: the CCW motors 1 and 2 speed up.
        assert!(t[0] > 0.5 && t[1] > 0.5 && t[2] < 0.5 && t[3] < 0.5);
    }

    #[test]
    fn saturation_keeps_attitude_and_flags_it() {
        let (t, l) = mix(3.0, 0.0, 0.0, 0.9);
        assert!(l.roll_pitch);
        assert!(t.iter().all(|x| (0.0..=1.0).contains(x)));
        // Full authority used: one side at 1, the other at 0.
        let max = t.iter().cloned().fold(0.0, f64::max);
        let min = t.iter().cloned().fold(1.0, f64::min);
        assert!((max - 1.0).abs() < 1e-12 && min.abs() < 1e-12);
        let (_, l) = mix(0.0, 0.0, 0.9, 0.95);
        assert!(l.yaw);
        let (t, l) = mix(0.3, 0.0, 0.0, 0.02);
        assert!(l.throttle_low);
        assert!(t.iter().all(|x| *x >= 0.0));
    }
}
