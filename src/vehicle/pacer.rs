//! Vehicle time against wall-clock time: real time (speed 1), faster (X), or
//! as fast as possible (0).

use std::time::Duration;

use tokio::time::Instant;

#[derive(Debug, thiserror::Error)]
#[error("--speed {0}: must be a finite number ≥ 0 (1 = real time, 10 = ten times faster, 0 = as fast as possible)")]
pub struct BadSpeed(pub f64);

/// Maps vehicle time (seconds) to wall-clock instants.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    speed: f64,
    wall0: Instant,
    t0: f64,
}

impl Pacer {
    /// Vehicle time `t0` is now.
    pub fn new(speed: f64, t0: f64) -> Result<Pacer, BadSpeed> {
        if !(speed.is_finite() && speed >= 0.0) {
            return Err(BadSpeed(speed));
        }
        Ok(Pacer {
            speed,
            wall0: Instant::now(),
            t0,
        })
    }

    pub fn speed(&self) -> f64 {
        self.speed
    }

    pub fn unpaced(&self) -> bool {
        self.speed == 0.0
    }

    /// The vehicle time that should have been reached at `now` (infinite
    /// when unpaced).
    pub fn target(&self, now: Instant) -> f64 {
        if self.unpaced() {
            return f64::INFINITY;
        }
        self.t0 + now.saturating_duration_since(self.wall0).as_secs_f64() * self.speed
    }

    /// When vehicle time `t` is due (now when unpaced or past).
    pub fn deadline(&self, t: f64) -> Instant {
        if self.unpaced() || t <= self.t0 {
            return self.wall0;
        }
        self.wall0 + Duration::from_secs_f64(((t - self.t0) / self.speed).min(1e9))
    }

    /// Vehicle time `t0` is now again (after a pause, or a replay loop).
    pub fn rebase(&mut self, t0: f64) {
        self.wall0 = Instant::now();
        self.t0 = t0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_time_at_speed() {
        let p = Pacer::new(10.0, 100.0).unwrap();
        let d = p.deadline(110.0);
        assert_eq!(d - p.wall0, Duration::from_secs(1));
        assert!((p.target(p.wall0 + Duration::from_millis(500)) - 105.0).abs() < 1e-9);
        assert_eq!(p.deadline(50.0), p.wall0);
        let fast = Pacer::new(0.0, 0.0).unwrap();
        assert!(fast.unpaced() && fast.target(Instant::now()).is_infinite());
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            assert!(Pacer::new(bad, 0.0).is_err());
        }
    }
}
