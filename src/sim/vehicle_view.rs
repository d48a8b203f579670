//! What pilot and autopilot see of the vehicle at a tick.

use nalgebra::Vector3;

/// What pilot and autopilot see of the vehicle (position from GPS/EKF, taken
/// as exact; heading from the EKF estimate).
#[derive(Debug, Clone, Copy)]
pub struct VehicleView {
    /// Flight time (s since the start of the simulation).
    pub t_s: f64,
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub yaw: f64,
    pub landed: bool,
}

impl VehicleView {
    pub fn altitude(&self) -> f64 {
        -self.pos.z
    }
}
