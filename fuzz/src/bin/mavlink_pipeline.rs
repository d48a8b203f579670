//! AFL++ target: `uavdiag::fuzzing::mavlink_pipeline` (see scripts/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| uavdiag::fuzzing::mavlink_pipeline(data));
}
