//! From telemetry to samples: the one path that both the live daemon and the
//! dataset builder take, so what is trained is what runs.
//!
//! - [`extract`]: MAVLink message → [`observation::Observation`]s (SI units,
//!   seconds since boot); [`dataflash_extract`] does the same for DataFlash.
//! - [`resample`]: observations → one 16-variable sample per fixed tick of the
//!   vehicle clock, gaps marked, yaw unwrapped, angular accelerations derived.
//! - [`window`]: the last 100 samples, as the model sees them.
//! - [`pipeline`]: extract + resample, driven message by message (the daemon).
//! - [`import`]: a whole log or a message list → `FlightSeries` + report.
//! - [`tlog`], [`dataflash`], [`dataflash_text`]: the log formats.
//! - [`inspect`]: `uavdiag inspect FILE`.
pub mod dataflash;
pub mod dataflash_extract;
pub mod dataflash_text;
pub mod extract;
pub mod import;
pub mod inspect;
pub mod observation;
pub mod pipeline;
mod read_ahead;
pub mod resample;
pub mod tlog;
pub mod window;
