//! Without hardware: a simulated MAVLink vehicle, .tlog replay with fault
//! injection, and the one-command demo that puts the vehicle and the daemon
//! together on loopback.
//!
//! - [`sim_vehicle`]: `uavdiag sim --to CONN`, the simulator as a live
//!   ArduCopter ([`streams`] what it sends, [`commands`] what it answers).
//! - [`replay`]: `uavdiag replay FILE --to CONN`, a log re-sent with its
//!   original timing: a .tlog byte for byte unless a fault rewrites a
//!   record, a DataFlash log as the MAVLink the vehicle would have sent
//!   ([`dataflash_mavlink`]).
//! - [`field_faults`]: the paper's faults on the MAVLink fields that carry a
//!   variable, in SI units, re-encoded in the message's units;
//!   [`healthy_std`] the std(x) they scale with.
//! - [`demo`]: `uavdiag demo`, vehicle and daemon in one process, faults
//!   injected one after another, what the daemon sends printed live
//!   ([`demo_timeline`]) and scored ([`demo_score`]); `cli::demo` runs it
//!   with the real daemon.
//! - [`link`]: the vehicle's end of a connection; [`pacer`]: vehicle time
//!   against wall-clock time.

pub mod commands;
pub mod dataflash_mavlink;
pub mod demo;
pub mod demo_score;
pub mod demo_timeline;
pub mod field_faults;
pub mod healthy_std;
pub mod link;
pub mod pacer;
pub mod replay;
pub mod sim_vehicle;
pub mod streams;
