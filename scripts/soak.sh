#!/usr/bin/env bash
# The long soak run (issue 16, part 3): the release build of `uavdiag run`
# against a simulated vehicle for HOURS of vehicle time (default 24) at 50x,
# with a fault, a flood, a link drop and a reboot every 600 s of vehicle
# time. It is the `soak_long` test of tests/soak.rs (the same driver as the
# CI's `soak_short`) and prints its figures table at the end; it fails if
# any of the test's assertions does (VmRSS growth > 1 MB after the warm-up
# cycle, the FD count changed, a panic, a fault unreported or a clear
# unseen, counters that do not add up). Wall time: about HOURS x 1.2 min.
#
#   scripts/soak.sh          # 24 h of vehicle time, about 29 min of wall time
#   scripts/soak.sh 5        # 5 h
#   UAVDIAG_SOAK_SPEED=25 scripts/soak.sh 5
set -euo pipefail
cd "$(dirname "$0")/.."
HOURS="${1:-24}"
cargo build --locked --release --bin uavdiag
export UAVDIAG_SOAK_HOURS="$HOURS"
export UAVDIAG_SOAK_BIN="${CARGO_TARGET_DIR:-$PWD/target}/release/uavdiag"
exec cargo test --locked --test soak soak_long -- --ignored --nocapture --test-threads 1
