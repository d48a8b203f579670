//! A PID as ArduPilot's AC_PID uses it: filtered error for the D term,
//! an integrator with a limit that stops growing while the output saturates.

#[derive(Debug, Clone)]
pub struct Pid {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Integrator limit (output units).
    pub imax: f64,
    /// D-term low-pass cut-off (Hz).
    pub d_filter_hz: f64,
    integrator: f64,
    last_error: Option<f64>,
    derivative: f64,
}

impl Pid {
    pub fn new(kp: f64, ki: f64, kd: f64, imax: f64, d_filter_hz: f64) -> Pid {
        Pid {
            kp,
            ki,
            kd,
            imax,
            d_filter_hz,
            integrator: 0.0,
            last_error: None,
            derivative: 0.0,
        }
    }

    /// One update. `saturated` tells that the last output was clipped
    /// downstream: the integrator may then only shrink (anti-windup).
    pub fn update(&mut self, error: f64, dt: f64, saturated: bool) -> f64 {
        if let Some(last) = self.last_error {
            let raw = (error - last) / dt;
            let alpha = dt / (dt + 1.0 / (std::f64::consts::TAU * self.d_filter_hz));
            self.derivative += alpha * (raw - self.derivative);
        }
        self.last_error = Some(error);
        let step = self.ki * error * dt;
        if !saturated || step * self.integrator < 0.0 {
            self.integrator = (self.integrator + step).clamp(-self.imax, self.imax);
        }
        self.kp * error + self.integrator + self.kd * self.derivative
    }

    pub fn integrator(&self) -> f64 {
        self.integrator
    }

    /// Forget the integrator and the derivative (landed, mode change).
    pub fn reset(&mut self) {
        self.integrator = 0.0;
        self.last_error = None;
        self.derivative = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrator_is_limited_and_frozen_when_saturated() {
        let mut p = Pid::new(0.0, 1.0, 0.0, 0.5, 20.0);
        for _ in 0..100 {
            p.update(1.0, 0.1, false);
        }
        assert_eq!(p.integrator(), 0.5);
        p.reset();
        p.update(1.0, 0.1, true);
        assert_eq!(p.integrator(), 0.0);
        p.update(1.0, 0.1, false);
        assert!((p.integrator() - 0.1).abs() < 1e-12);
        // Unwinding is allowed while saturated.
        p.update(-1.0, 0.1, true);
        assert!(p.integrator().abs() < 1e-12);
    }
}
