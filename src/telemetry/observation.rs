//! What the extractor makes of one telemetry message: a timestamped reading of
//! one group of variables, already in SI units. DataFlash readers and the
//! simulator produce the same values, so everything downstream (resampler,
//! window, model) has one definition of a sample.

/// A reading on the vehicle's clock (seconds since autopilot boot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub t_s: f64,
    pub reading: Reading,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reading {
    /// Motor outputs c1..c4 in microseconds.
    Pwm([f32; 4]),
    /// Roll, pitch, yaw in radians (yaw wrapped to ±π as sent; the resampler unwraps).
    Attitude([f32; 3]),
    /// Body rates p, q, r in rad/s.
    Gyro([f32; 3]),
    /// Body specific force ax, ay, az in m/s².
    Accel([f32; 3]),
}
