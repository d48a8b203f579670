//! AFL++ target: `uavdiag::fuzzing::tlog` (see scripts/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| uavdiag::fuzzing::tlog(data));
}
