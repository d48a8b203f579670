#!/usr/bin/env bash
# Edge-mix experiment (issue 13): stage 6's recipe with the learned per-edge
# input channels added (`--edge-mix 8`, config.edge_mix: 8 channels per
# node, each a linear combination of the difference channels at the node
# and its graph neighbours, so a layer can see e.g. roll rate minus roll's
# first difference). The weights that read them start at zero, so training
# starts from INIT's function. The control run is
# models/recipe/train-stage6-stuck-zero.sh with the same INIT and EPOCH_SEED.
#
#   models/recipe/train-edge-mix.sh [OUT_DIR] [INIT]   (defaults out/train-edge-mix, models/stdgcn.safetensors)
# Measured (models/README.md, "Stage 8e"): EPOCHS=60 from the stage-7 file.
# Resume an interrupted run with INIT=OUT_DIR/edge-mix/ckpt/<last>.safetensors
# and EPOCH_SEED moved past the epochs done.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train-edge-mix}
INIT=${2:-models/stdgcn.safetensors}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT/edge-mix"
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train --init "$INIT" --node-bias --stuck-zero \
  --edge-mix "${EDGE_MIX:-8}" \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed "${EPOCH_SEED:-9000000}" --epoch-domain "${DOMAIN:-mixed}" \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-60}" --patience 0 --lr "${LR:-3e-4}" --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/edge-mix/ckpt" --quiet --out "$OUT/edge-mix/stdgcn.safetensors"
