#!/usr/bin/env bash
# Re-measure the shipped model's card (models/README.md) on flights it never
# saw: held-out simulator seeds (so other random airframes, winds and
# pilots), a profile it was not trained on (hover), and the real tlog in
# ../shared/data/real/ with the paper's faults injected into it.
#
#   models/evaluate.sh [MODEL] [OUT_DIR]    (defaults: models/stdgcn.safetensors, out/eval)
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:-models/stdgcn.safetensors}
OUT=${2:-out/eval}
REAL=${REAL:-../shared/data/real/dronekit_flight_replay_2015-07-05_quad.tlog}
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT"

run() { # name, eval args...
  local name=$1; shift
  "$BIN" eval "$MODEL" "$@" --json "$OUT/$name.json" --png "$OUT/$name.png" \
    --reliability-png "$OUT/$name.reliability.png" > "$OUT/$name.txt"
  echo "== $name: $*"
  grep -E "^(accuracy|faulty-variable|healthy windows|calibration)" "$OUT/$name.txt"
}

# The detector issue's headline set: 24 new seeds, the three trained profiles.
run heldout-24 --flights 24 --seed 10000 --duration 120 --profiles manual,mission,mixed --fault-seed 10000
# The same seeds with the IMU noise fitted to the real logs (src/sim/domain.rs).
run heldout-24-fitted --flights 24 --seed 10000 --duration 120 --profiles manual,mission,mixed --fault-seed 10000 --sim-domain fitted

run heldout-seeds --flights 12 --seed 10000 --duration 120 --profiles manual,mission,mixed --fault-seed 10000
# The same seeds with 40 faulted copies per flight (480 faults): enough per
# variable and class for the breakdown table of the card.
run heldout-seeds-40faults --flights 12 --seed 10000 --duration 120 --profiles manual,mission,mixed --fault-seed 10000 --faults-per-flight 40
run heldout-hover --flights 6 --seed 20000 --duration 120 --profiles hover --fault-seed 20000
if [ -f "$REAL" ]; then
  run real-tlog --flights 0 --log "$REAL" --faults-per-flight 60 --fault-seed 30000
else
  echo "== real-tlog: skipped, $REAL not found"
fi

# The daemon end to end: the demo's five faults on five seeds (--strict fails
# on a missed fault or a false alarm; the score table is kept either way).
if [ "${DEMO:-1}" = 1 ]; then
  for s in 1 2 3 4 5; do
    if "$BIN" demo --model "$MODEL" --seed "$s" --strict > "$OUT/demo-seed$s.txt" 2>&1; then r=pass; else r=FAIL; fi
    echo "== demo --seed $s --strict: $r"
    grep -E "^(result|false alarms)" "$OUT/demo-seed$s.txt" || true
  done
fi

# The real autopilot: ArduPilot SITL's held-out healthy flights and its own
# IMU faults (models/evaluate-sitl.sh records what is missing, then scores),
# and the demo with SITL as the vehicle.
AUTOPILOT=${AUTOPILOT:-../shared/sitl/arducopter}
if [ "${SITL:-1}" = 1 ] && [ -x "$AUTOPILOT" ]; then
  BIN="$BIN" AUTOPILOT="$AUTOPILOT" models/evaluate-sitl.sh "$MODEL" "$OUT/sitl" | tail -1
  if "$BIN" demo --model "$MODEL" --autopilot "$AUTOPILOT" --seed 1 --strict > "$OUT/demo-autopilot-seed1.txt" 2>&1; then r=pass; else r=FAIL; fi
  echo "== demo --autopilot $AUTOPILOT --seed 1 --strict: $r"
  grep -E "^(result|false alarms)" "$OUT/demo-autopilot-seed1.txt" || true
else
  echo "== SITL rows: skipped (SITL=0, or no $AUTOPILOT)"
fi
