//! What really happened at one physics step, for tests and for labelling:
//! the state at the start of the step and the loads and accelerations
//! applied over it (so rates[k+1] = rates[k] + ang_acc[k]·dt exactly).

use serde::{Deserialize, Serialize};

use super::flight_mode::FlightMode;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthSample {
    /// Vehicle clock (s since boot), the same clock as the messages.
    pub t_s: f64,
    /// NED relative to home (m, m/s, m/s²).
    pub pos: [f64; 3],
    pub vel: [f64; 3],
    pub acc: [f64; 3],
    /// True roll, pitch, yaw (rad).
    pub euler: [f64; 3],
    /// True body rates (rad/s) and angular accelerations (rad/s²), FRD.
    pub rates: [f64; 3],
    pub ang_acc: [f64; 3],
    /// What an ideal accelerometer reads (m/s², body).
    pub specific_force: [f64; 3],
    /// Rotor speeds (rad/s), thrusts (N), rotor torque on the body (N·m).
    pub motor_omega: [f64; 4],
    pub motor_thrust: [f64; 4],
    pub torque: [f64; 3],
    /// PWM applied over the step (µs).
    pub pwm: [u16; 4],
    /// Air velocity (m/s, NED).
    pub wind: [f64; 3],
    pub armed: bool,
    pub landed: bool,
    pub mode: FlightMode,
}
