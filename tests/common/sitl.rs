//! ArduPilot Copter SITL for the tests: `uavdiag::autopilot::sitl` on
//! `../shared/sitl/arducopter` beside the project, or $UAVDIAG_SITL. A test
//! without the binary fails, saying where it looked: it must not pass
//! without an autopilot.

use std::path::{Path, PathBuf};

pub use uavdiag::autopilot::sitl::Sitl;

/// The SITL binary the tests fly.
pub fn binary() -> PathBuf {
    match std::env::var_os("UAVDIAG_SITL") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/sitl/arducopter"),
    }
}

/// Starts SITL at `speedup` with `extra` arguments; panics with the reason.
pub fn start(speedup: f64, extra: &[String]) -> Sitl {
    Sitl::start(&binary(), speedup, extra).unwrap_or_else(|e| {
        panic!("{e:#} (set UAVDIAG_SITL to an arducopter SITL build; ../shared/sitl/README.md says how it was built)")
    })
}
