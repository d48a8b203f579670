//! From telemetry to samples: the one path that both the live daemon and the
//! dataset builder take, so what is trained is what runs.
//!
//! - [`extract`]: MAVLink message → [`observation::Observation`]s (SI units,
//!   seconds since boot); `logs::dataflash_extract` does the same for DataFlash.
//!   [`imu_source`] names where the rates come from; [`imu_choice`] picks the
//!   IMU message with `gyro_source = auto`.
//! - [`resample`]: observations → one 16-variable sample per fixed tick of the
//!   vehicle clock, gaps marked, yaw unwrapped, angular accelerations derived.
//! - [`window`]: the last 100 samples, as the model sees them.
//! - [`pipeline`]: extract + resample, driven message by message (the daemon).
//! - [`timing`]: how each group's observations arrived (rate, jitter, drops,
//!   repeats), measured by the import on logs and simulated flights alike.
pub mod arming;
pub mod config;
pub mod extract;
pub mod imu_choice;
pub mod imu_source;
pub mod observation;
pub mod pipeline;
pub mod resample;
pub mod timing;
pub mod window;
