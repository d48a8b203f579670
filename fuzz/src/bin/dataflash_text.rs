//! AFL++ target: `uavdiag::fuzzing::dataflash_text` (see scripts/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| uavdiag::fuzzing::dataflash_text(data));
}
