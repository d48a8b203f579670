//! Shared by the telemetry/import integration tests: where the real logs are.

use std::path::{Path, PathBuf};

/// A real log: in $UAVDIAG_REAL_DATA, else `../shared/data/real` beside the
/// repository (CI clones it beside a copy of shared/), else
/// /work/shared/data/real (development).
pub fn real(name: &str) -> PathBuf {
    let mut dirs = Vec::new();
    if let Some(d) = std::env::var_os("UAVDIAG_REAL_DATA") {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real"));
    dirs.push(PathBuf::from("/work/shared/data/real"));
    dirs.iter()
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("{name} not found in any of {dirs:?}; set UAVDIAG_REAL_DATA"))
}
