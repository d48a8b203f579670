#!/usr/bin/env bash
# Stage 9 (issue 17 part 3): the stage-8 file trained on with its recipe plus
# healthy flights of the real autopilot, ArduPilot Copter SITL, as fixed
# training logs that get the paper's faults injected afresh every epoch
# (`--train-log`, as stage 4 used real logs). SITL's telemetry is what the
# built-in simulator never made: RAW_IMU's 1 mrad/s steps on a quiet gyro
# (yaw_rate stuck for half its ticks), an accelerometer with no vibration
# (tick-to-tick step 0.05-0.3 m/s², the simulator's 0.26-1.0), EKF3 attitude.
#
#   models/recipe/train-stage9-sitl.sh [OUT_DIR] [INIT]   (defaults out/train9, models/stdgcn.safetensors)
#
# The training flights are seeds 1..16 of `uavdiag record` (180 s airborne
# each, speed-up 5), recorded into OUT_DIR/sitl first if absent (about 8 min
# wall, two at a time). Seeds 17..32 are held out for models/evaluate-sitl.sh.
# Resume an interrupted run with INIT=OUT_DIR/stage9/ckpt/<last>.safetensors
# and EPOCH_SEED moved past the epochs done.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train9}
INIT=${2:-models/stdgcn.safetensors}
BIN=${BIN:-target/release/uavdiag}
AUTOPILOT=${AUTOPILOT:-../shared/sitl/arducopter}
SITL=${SITL_DIR:-$OUT/sitl}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT/stage9" "$SITL"
record() {
  for s in "$@"; do
    [ -f "$SITL/sitl-$s.json" ] || "$BIN" record --autopilot "$AUTOPILOT" --seed "$s" \
      --duration 180 --out "$SITL/sitl-$s.tlog" 2>> "$SITL/record.log"
  done
}
record 1 3 5 7 9 11 13 15 & record 2 4 6 8 10 12 14 16; wait
LOGS=()
for s in $(seq 1 16); do LOGS+=(--train-log "$SITL/sitl-$s.tlog"); done
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train --init "$INIT" --node-bias --stuck-zero \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights "${EPOCH_FLIGHTS:-16}" --epoch-seed "${EPOCH_SEED:-11000000}" --epoch-domain "${DOMAIN:-mixed}" "${LOGS[@]}" \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-24}" --patience 0 --lr "${LR:-3e-4}" --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/stage9/ckpt" --quiet --out "$OUT/stage9/stdgcn.safetensors"
