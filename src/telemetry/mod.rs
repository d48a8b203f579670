//! From telemetry to samples: the one path that both the live daemon and the
//! dataset builder take, so what is trained is what runs.
pub mod dataflash;
pub mod dataflash_text;
pub mod extract;
pub mod observation;
mod read_ahead;
pub mod resample;
pub mod tlog;
pub mod window;
