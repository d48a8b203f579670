//! uavdiag: onboard, real-time sensor-fault diagnosis for multicopters.
//!
//! Data flows one way:
//! link → [`telemetry`] (extract, resample, window) → [`model`] (STDGCN) →
//! [`diagnosis`] (decide, report) → link. The same extraction and resampling
//! feed training ([`training`]) from the simulator ([`sim`]) and
//! from real logs, so what is trained is what runs.

// Shared vocabulary: what a sample, a class, a series and a fault are.
pub mod classes;
pub mod faults;
pub mod graph;
pub mod series;
pub mod variables;

// The pipeline, in the order data flows through it.
pub mod daemon;
pub mod diagnosis;
pub mod link;
pub mod logs;
pub mod model;
pub mod telemetry;

// Flights without hardware (the built-in simulator, a real autopilot's
// SITL), training, figures.
pub mod autopilot;
pub mod plot;
pub mod sim;
pub mod training;
pub mod vehicle;

// The subcommands.
pub mod cli;

/// Fuzz targets: every parser of untrusted bytes (logs, link, model file,
/// config) as one `fn(&[u8])` that must never panic; driven by `fuzz/`.
pub mod fuzzing;
