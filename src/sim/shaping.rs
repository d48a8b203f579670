//! ArduPilot's command-shaping primitives (AP_Math/control.cpp): the square-
//! root controller and acceleration-limited input shaping, which make its
//! targets smooth and its corrections bounded.

/// Proportional near zero, square root far away so that the implied
/// deceleration never exceeds `accel_max`; never overshoots in one step.
pub fn sqrt_controller(error: f64, p: f64, accel_max: f64, dt: f64) -> f64 {
    let rate = if accel_max <= 0.0 {
        error * p
    } else if p <= 0.0 {
        error.signum() * (2.0 * accel_max * error.abs()).sqrt()
    } else {
        let linear_dist = accel_max / (p * p);
        if error.abs() > linear_dist {
            error.signum() * (2.0 * accel_max * (error.abs() - linear_dist / 2.0)).sqrt()
        } else {
            error * p
        }
    };
    if dt > 0.0 {
        let limit = error.abs() / dt;
        rate.clamp(-limit, limit)
    } else {
        rate
    }
}

/// Move `target_rate` towards `desired_rate` at no more than `accel_max`.
pub fn shape_rate(target_rate: f64, desired_rate: f64, accel_max: f64, dt: f64) -> f64 {
    let step = accel_max * dt;
    target_rate + (desired_rate - target_rate).clamp(-step, step)
}

/// Limits of shaped input on one axis (ATC_INPUT_TC, ATC_ACCEL_*_MAX,
/// ATC_RATE_*_MAX).
#[derive(Debug, Clone, Copy)]
pub struct ShapeLimits {
    pub tc: f64,
    pub accel_max: f64,
    pub rate_max: f64,
}

/// One axis of shaped angle input: the target angle approaches `desired`
/// (moving at `desired_rate`) with time constant `tc`, its rate limited to
/// `rate_max` and its acceleration to `accel_max`. Returns the new target rate.
pub fn shape_angle(
    target_angle: f64,
    target_rate: f64,
    desired: f64,
    desired_rate: f64,
    lim: ShapeLimits,
    dt: f64,
) -> f64 {
    let want = (desired_rate
        + sqrt_controller(
            desired - target_angle,
            1.0 / lim.tc.max(0.01),
            lim.accel_max,
            dt,
        ))
    .clamp(-lim.rate_max, lim.rate_max);
    shape_rate(target_rate, want, lim.accel_max, dt)
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqrt_controller_is_linear_then_square_root() {
        assert!((sqrt_controller(0.01, 4.0, 10.0, 0.0) - 0.04).abs() < 1e-12);
        let far = sqrt_controller(10.0, 4.0, 10.0, 0.0);
        let expect = (2.0f64 * 10.0 * (10.0 - 10.0 / 32.0)).sqrt();
        assert!((far - expect).abs() < 1e-12);
        assert_eq!(sqrt_controller(-10.0, 4.0, 10.0, 0.0), -far);
        // Continuous at the switch.
        let d = 10.0 / 16.0;
        let a = sqrt_controller(d - 1e-9, 4.0, 10.0, 0.0);
        let b = sqrt_controller(d + 1e-9, 4.0, 10.0, 0.0);
        assert!((a - b).abs() < 1e-6);
    }

    #[test]
    fn wrap_pi_wraps() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-12);
    }
}
