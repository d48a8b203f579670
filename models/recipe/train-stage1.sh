#!/usr/bin/env bash
# Shipped-model candidate r1: fresh flights every epoch, warm-up + cosine, clipping,
# per-node class head, difference orders on one scale, calibrated on the validation flights.
cd /work/runs/r1
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 /work/runs/uavdiag-r1 train \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed 1000000 \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs 24 --patience 0 --lr 2e-3 --warmup 100 --min-lr-ratio 0.02 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints /work/runs/r1/ckpt --quiet --out /work/runs/r1/stdgcn.safetensors
