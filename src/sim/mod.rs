//! A quadrotor flight simulator that emits the MAVLink an ArduCopter would.
//!
//! 6-DOF rigid body ([`dynamics`]) of a random real 250–650 mm quad X
//! ([`airframe`]) with lagging motors ([`motors`]), drag and wind ([`wind`]);
//! an ArduPilot-style cascade ([`position_control`] → [`attitude_control`] →
//! [`mixer`], wired in [`controller`]); a human pilot ([`pilot`]) or a
//! waypoint mission ([`mission`]) in a flight from power-on to shutdown
//! ([`flight_plan`]); IMU and EKF models ([`sensors`], [`estimator`]); and
//! ATTITUDE, SERVO_OUTPUT_RAW, RAW_IMU, SCALED_IMU, HIGHRES_IMU, HEARTBEAT,
//! SYSTEM_TIME at their own rates ([`mavlink_out`]). Deterministic from a seed.
//!
//! ```no_run
//! use uavdiag::sim::{fly, Profile, SimConfig};
//! let flight = fly(SimConfig { seed: 7, duration_s: 120.0, profile: Profile::Manual, ..Default::default() })?;
//! println!("{} messages", flight.messages.len());
//! # Ok::<(), uavdiag::sim::SimError>(())
//! ```

pub mod airframe;
pub mod attitude_control;
pub mod config;
pub mod controller;
pub mod domain;
pub mod dynamics;
pub mod error;
pub mod estimator;
pub mod flight_mode;
pub mod flight_plan;
pub mod mavlink_out;
pub mod mission;
pub mod mixer;
pub mod motors;
pub mod pid;
pub mod pilot;
pub mod position_control;
pub mod sensors;
pub mod shaping;
pub mod simulator;
pub mod truth;
pub mod vehicle_view;
pub mod wind;

pub use airframe::Airframe;
pub use config::{AirframeSpec, Profile, SimConfig};
pub use domain::SimDomain;
pub use error::SimError;
pub use flight_mode::FlightMode;
pub use mavlink_out::StreamRates;
pub use mission::{ManeuverKind, Outcome, WaypointEvent};
pub use simulator::{domain_draws, fly, SimFlight, Simulator};
pub use truth::TruthSample;
pub use wind::WindConfig;
