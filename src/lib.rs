//! uavdiag: onboard, real-time sensor-fault diagnosis for multicopters.
//!
//! Data flows one way:
//! link → [`telemetry`] (extract, resample, window) → [`model`] (STDGCN) →
//! [`diagnosis`] (decide, report) → link. The same extraction and resampling
//! feed training ([`dataset`], [`train`]) from the simulator ([`sim`]) and
//! from real logs, so what is trained is what runs.

pub mod alloc_tuning;
pub mod classes;
pub mod series;
pub mod series_csv;
pub mod variables;

// The network and its graph.
pub mod graph;
pub mod model;

// Flight data.
pub mod faults;
pub mod sim;
pub mod telemetry;
pub mod vehicle;

// Training and evaluation.
pub mod baseline;
pub mod blind_spots;
pub mod breakdown;
pub mod calibration;
pub mod dataset;
pub mod epoch_data;
pub mod flights;
pub mod metrics;
pub mod train;
pub mod train_cli;

// The daemon.
pub mod config;
pub mod daemon;
pub mod diagnose;
pub mod diagnosis;
pub mod link;

pub mod logging;
pub mod plot;
pub mod progress;
