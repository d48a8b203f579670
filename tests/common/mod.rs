//! The one test-support module of the integration tests (`mod common;` in a
//! test file). Each test binary uses a different subset.
//!
//! - [`cli`]: the built binary run to completion; [`child`]: child processes
//!   (pymavlink's Python, pipes, bounded waits, killed at drop); [`mavlink`]: frames encoded and decoded on the test's side;
//!   [`net`]: free loopback ports; [`tempdir`]: a directory removed at drop;
//!   [`data`]: where the real logs are; [`model`]: random models and
//!   flight-like windows.
//! - [`e2e`]: the daemon in-process and a simulated autopilot on loopback;
//!   [`daemon`]: the daemon's link with a responder of its own parts;
//!   [`vehicle`]: a UDP peer for the vehicle, replay and demo tests;
//!   [`plot`]: a synthetic flight and PNGs read back.
//! - [`sitl`]: ArduPilot SITL on an instance of its own; [`udp_tap`]: a
//!   recording UDP relay between an autopilot and the daemon.
#![allow(dead_code, unused_imports)]

pub mod child;
pub mod cli;
pub mod daemon;
pub mod data;
pub mod e2e;
pub mod mavlink;
pub mod model;
pub mod net;
pub mod plot;
pub mod sitl;
pub mod tempdir;
pub mod udp_tap;
pub mod vehicle;
