//! AFL++ target: `uavdiag::fuzzing::config` (see scripts/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| uavdiag::fuzzing::config(data));
}
