#!/usr/bin/env bash
# Stage 2 of the shipped model (models/README.md): from stage 1's best
# checkpoint, a new warm-up + cosine cycle from lr 1e-3 on new flights (seeds
# from 2,000,000), calibrated on the validation flights at the end. Give
# another INIT (e.g. models/stdgcn.safetensors) to train the shipped file
# further.
#
#   models/recipe/train-stage2.sh [OUT_DIR] [INIT]   (defaults out/train, OUT_DIR/stage1/ckpt/best.safetensors)
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train}
INIT=${2:-$OUT/stage1/ckpt/best.safetensors}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT/stage2"
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train --init "$INIT" \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed 2000000 \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-20}" --patience 0 --lr 1e-3 --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/stage2/ckpt" --quiet --out "$OUT/stage2/stdgcn.safetensors"
