#!/usr/bin/env bash
# Stage 4 (experiment): stage 3's recipe from the shipped file, with six real
# logs of ../shared/data/real beside each epoch's new simulated flights
# (--train-log: faulted afresh every epoch, never validated on). The other
# real logs stay held out for models/evaluate-real.sh:
#   training:  the three Erle-Brain logs (erlebrain3, _22, _24), erlerobot_pxf_218,
#              erlerobot_pxf_25, forum_log_0038
#   held out:  dronekit tlog, dronekit-la-testdata_log171, erlerobot_pxf_103
#              (same PXF airframe family as two training logs), spark404
#
#   models/recipe/train-stage4-real.sh [OUT_DIR] [INIT]   (defaults out/train4r, models/stdgcn.safetensors)
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-out/train4r}
INIT=${2:-models/stdgcn.safetensors}
REAL=${REAL_DIR:-../shared/data/real}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
LOGS=()
for f in erlerobot_erlebrain3_stab_althold_quad.bin erlerobot_erlebrain_22_highvibe_clipping_quad.bin \
  erlerobot_erlebrain_24_normalvibe_quad.bin erlerobot_pxf_218_loiter_auto_rtl_quad.bin \
  erlerobot_pxf_25_repeated_gpsglitch_baroerr_quad.bin forum_log_0038_mechanical_failure_quad.bin; do
  LOGS+=(--train-log "$REAL/$f")
done
mkdir -p "$OUT/stage4"
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 "$BIN" train --init "$INIT" --node-bias \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed "${EPOCH_SEED:-5000000}" "${LOGS[@]}" \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs "${EPOCHS:-20}" --patience 0 --lr "${LR:-3e-4}" --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints "$OUT/stage4/ckpt" --quiet --out "$OUT/stage4/stdgcn.safetensors"
