#!/usr/bin/env bash
# Stage 5 (experiment, issue 14 part 3): stage 3's recipe from the shipped
# file, with each epoch's new simulated flights drawn from the `mixed`
# sensor domain (half nominal, half with the IMU noise fitted to the real
# logs: src/sim/domain.rs). No real log is trained on, so every real log in
# ../shared/data/real stays held out for models/evaluate-real.sh.
# Validation and calibration stay on the nominal flights 90000..90011.
#
#   models/recipe/train-stage5-fitted.sh [OUT_DIR] [INIT]   (defaults out/train5f, models/stdgcn.safetensors)
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train5f}
INIT=${2:-models/stdgcn.safetensors}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT/stage5"
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train --init "$INIT" --node-bias \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed "${EPOCH_SEED:-6000000}" --epoch-domain "${DOMAIN:-mixed}" \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-40}" --patience 0 --lr "${LR:-3e-4}" --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/stage5/ckpt" --quiet --out "$OUT/stage5/stdgcn.safetensors"
