#!/usr/bin/env bash
# Stage 3 of the shipped model (models/README.md): from the stage-2 file, a
# third warm-up + cosine cycle from lr 1e-3 over 70 epochs of new flights
# (seeds from 3,000,000), with per-node gated-convolution biases
# (--node-bias: the file's shared biases are copied to every node, so
# training starts from the same function), calibrated on the validation
# flights at the end. NODE_BIAS=0 runs the control without them; EPOCH_SEED
# gives a further cycle its own flights, EPOCHS and LR its length and peak rate.
#
#   models/recipe/train-stage3.sh [OUT_DIR] [INIT]   (defaults out/train, models/stdgcn.safetensors)
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train}
INIT=${2:-models/stdgcn.safetensors}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
NODE_BIAS_FLAG=--node-bias
[ "${NODE_BIAS:-1}" = 1 ] || NODE_BIAS_FLAG=
mkdir -p "$OUT/stage3"
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train --init "$INIT" $NODE_BIAS_FLAG \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed "${EPOCH_SEED:-3000000}" \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-70}" --patience 0 --lr "${LR:-1e-3}" --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/stage3/ckpt" --quiet --out "$OUT/stage3/stdgcn.safetensors"
