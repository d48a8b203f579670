//! AFL++ target: `uavdiag::fuzzing::dataflash_binary` (see scripts/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| uavdiag::fuzzing::dataflash_binary(data));
}
