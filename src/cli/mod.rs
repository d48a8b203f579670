//! The subcommands of `uavdiag`: one file each, arguments and body. Only
//! `main.rs` uses this module; nothing in the library below depends on it.
pub mod baseline;
pub mod calibrate;
pub mod demo;
pub mod diagnose;
pub mod flight_source;
pub mod graph;
pub mod inspect;
pub mod inspect_stats;
pub mod logging;
pub mod plot;
pub mod record;
pub mod replay;
pub mod run;
pub mod sim;
pub mod sim_live;
pub mod status;
pub mod train;
