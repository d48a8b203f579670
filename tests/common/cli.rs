//! The `uavdiag` binary this test run built, run to completion.

use std::process::Command;

/// Runs `uavdiag ARGS…`: (exit success, stdout, stderr).
pub fn uavdiag(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uavdiag"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
