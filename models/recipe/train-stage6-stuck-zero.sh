#!/usr/bin/env bash
# Stage 6 (experiment, issue 13 part 4): stage 5's recipe from the stage-5
# file, with the stuck and zero indicator channels added to the input
# (`--stuck-zero`, config.stuck_zero: Δ¹x = 0 exactly, x = 0 exactly). Their
# weights start at zero, so training starts from stage 5's function. New
# epoch seeds (7,000,000 on), the same validation flights 90000..90011.
#
#   models/recipe/train-stage6-stuck-zero.sh [OUT_DIR] [INIT]   (defaults out/train6, models/stdgcn.safetensors)
# The shipped file (stage 6) was this script with EPOCHS=60 and INIT the
# stage-5 file: `git show 9cefc7a:models/stdgcn.safetensors > stage5.safetensors`.
# From a file that has the channels already (the shipped one) it is another
# cycle of training.
# Resume an interrupted run with INIT=OUT_DIR/stage6/ckpt/<last>.safetensors
# and EPOCH_SEED moved past the epochs done.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train6}
INIT=${2:-models/stdgcn.safetensors}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT/stage6"
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train --init "$INIT" --node-bias --stuck-zero \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed "${EPOCH_SEED:-7000000}" --epoch-domain "${DOMAIN:-mixed}" \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-60}" --patience 0 --lr "${LR:-3e-4}" --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/stage6/ckpt" --quiet --out "$OUT/stage6/stdgcn.safetensors"
