//! Recorded flights: the log formats and the import that turns a whole log
//! into the same ticks the live pipeline makes.
//!
//! - [`tlog`], [`dataflash`], [`dataflash_text`]: the log formats;
//!   [`read_ahead`] the buffered reader they share.
//! - [`dataflash_extract`]: DataFlash message → observations, as
//!   `telemetry::extract` does for MAVLink; [`dataflash_names`] what each
//!   ArduCopter generation calls the messages and columns it reads;
//!   [`dataflash_arming`] the arming state from EV and ARM records.
//! - [`import`]: a whole log or a message list → `FlightSeries` + report.
//! - [`series_csv`]: a `FlightSeries` as CSV, written and read back.
pub mod dataflash;
pub mod dataflash_arming;
pub mod dataflash_extract;
pub mod dataflash_names;
pub mod dataflash_text;
pub mod import;
mod read_ahead;
pub mod series_csv;
pub mod tlog;
