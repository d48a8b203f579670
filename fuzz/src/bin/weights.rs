//! AFL++ target: `uavdiag::fuzzing::weights` (see scripts/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| uavdiag::fuzzing::weights(data));
}
