#!/usr/bin/env bash
# Coverage-guided fuzzing with AFL++ (cargo-afl, stable Rust): builds the
# targets of fuzz/, makes the seed corpus if it is missing, runs one target
# (or all, in turn) for SECONDS each and prints one line of figures per run.
#
#   scripts/fuzz.sh TARGET SECONDS     TARGET: tlog dataflash_binary dataflash_text
#   scripts/fuzz.sh all SECONDS                mavlink_pipeline weights config
#
# Needs: cargo install cargo-afl (then cargo afl config --build if it asks).
# Environment:
#   AFL_TARGET_DIR  cargo target dir of the AFL build (default fuzz/target)
#   UAVDIAG_BIN     a release uavdiag for the simulator's seeds
#                   (default target/release/uavdiag, built if missing)
#   JOBS            cargo build jobs (default 1)
#   FUZZ_RESUME=1   go on from fuzz/out/TARGET instead of starting afresh
# Findings are in fuzz/out/TARGET/default/{crashes,hangs}; copy each (after
# `cargo afl tmin`) to fuzz/regressions/TARGET/ once fixed.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
TARGETS=(mavlink_pipeline tlog dataflash_binary config weights dataflash_text)
usage() { echo "usage: $0 {${TARGETS[*]// /|}|all} SECONDS" >&2; exit 2; }
[ $# -eq 2 ] || usage
TARGET=$1
SECONDS_EACH=$2
[[ $SECONDS_EACH =~ ^[0-9]+$ ]] || usage
if [ "$TARGET" = all ]; then
    for t in "${TARGETS[@]}"; do "$0" "$t" "$SECONDS_EACH"; done
    exit 0
fi
[[ " ${TARGETS[*]} " == *" $TARGET "* ]] || usage

export CARGO_TARGET_DIR=${AFL_TARGET_DIR:-$ROOT/fuzz/target}
BIN_DIR=$CARGO_TARGET_DIR/release
(cd "$ROOT/fuzz" && nice -n 10 cargo afl build --release -j "${JOBS:-1}" --quiet)

CORPUS=$ROOT/fuzz/corpus/$TARGET
if [ -z "$(ls -A "$CORPUS" 2>/dev/null)" ]; then
    args=("$TARGET")
    case $TARGET in
    tlog | mavlink_pipeline)
        UAVDIAG_BIN=${UAVDIAG_BIN:-$ROOT/target/release/uavdiag}
        if [ ! -x "$UAVDIAG_BIN" ]; then
            (cd "$ROOT" && env -u CARGO_TARGET_DIR nice -n 10 cargo build --release -j "${JOBS:-1}")
        fi
        args+=(--uavdiag "$UAVDIAG_BIN")
        ;;
    weights)
        tiny=$ROOT/fuzz/corpus/tiny.safetensors
        "$BIN_DIR/seed_model" "$tiny"
        args+=(--tiny-model "$tiny")
        ;;
    esac
    python3 "$ROOT/scripts/fuzz_seeds.py" "${args[@]}"
fi

OUT=$ROOT/fuzz/out/$TARGET
if [ "${FUZZ_RESUME:-0}" = 1 ]; then
    export AFL_AUTORESUME=1
elif [ -e "$OUT" ]; then
    mv "$OUT" "$OUT.$(date +%Y%m%d-%H%M%S)"
fi
mkdir -p "$OUT"
DICT=()
[ -f "$ROOT/fuzz/dict/$TARGET.dict" ] && DICT=(-x "$ROOT/fuzz/dict/$TARGET.dict")

# One instance, niced, on no fixed core (the machine is shared); a hang is
# an input that takes over 1 s; 2 GB of address space at most (an input that
# makes the target allocate more is a crash: it would be on the vehicle too).
export AFL_SKIP_CPUFREQ=1 AFL_I_DONT_CARE_ABOUT_MISSING_CRASHES=1 AFL_NO_UI=1 \
    AFL_NO_AFFINITY=1
nice -n 10 cargo afl fuzz -i "$CORPUS" -o "$OUT" -V "$SECONDS_EACH" -t 1000 -m 2048 \
    "${DICT[@]}" -- "$BIN_DIR/$TARGET" >"$OUT/afl.log" 2>&1 || {
    echo "$TARGET: afl-fuzz failed, see $OUT/afl.log" >&2
    tail -20 "$OUT/afl.log" >&2
    exit 1
}

STATS=$OUT/default/fuzzer_stats
stat() { awk -F' *: *' -v k="$1" '$1 == k { print $2 }' "$STATS"; }
run_time=$(stat run_time)
execs=$(stat execs_done)
crashes=$(stat saved_crashes)
hangs=$(stat saved_hangs)
printf '%s: %s s, %s execs, %s execs/s, edges %s/%s (bitmap %s), corpus %s, crashes %s, hangs %s\n' \
    "$TARGET" "$run_time" "$execs" "$(( execs / (run_time > 0 ? run_time : 1) ))" \
    "$(stat edges_found)" "$(stat total_edges)" "$(stat bitmap_cvg)" "$(stat corpus_count)" \
    "$crashes" "$hangs" | tee -a "$ROOT/fuzz/out/summary.log"
