#!/usr/bin/env bash
# Stage 1 of the shipped model (models/README.md): new simulated flights every
# epoch (seeds from 1,000,000), warm-up + cosine decay from lr 2e-3, gradient
# clipping, the per-node class head, difference orders on one scale,
# validation on 12 fixed flights (seeds 90000..90012) never trained on.
# The shipped file took stage 1's best epoch (12 of the 17 it ran under load).
#
#   models/recipe/train-stage1.sh [OUT_DIR]     (default out/train)
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT/stage1"
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed 1000000 \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-24}" --patience 0 --lr 2e-3 --warmup 100 --min-lr-ratio 0.02 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/stage1/ckpt" --quiet --out "$OUT/stage1/stdgcn.safetensors"
