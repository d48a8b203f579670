#!/usr/bin/env bash
# Candidate r3: r1's best checkpoint (epoch 12 of 17 run, step 684, val loss 2.325) trained further with the fused
# training kernels: a new warm-up + cosine cycle on new flights (seeds from 2,000,000).
cd /work/runs/r3
RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 /work/runs/uavdiag-r3 train \
  --init /work/runs/r3/init-r1-best.safetensors \
  --flights 12 --seed 90000 --duration 120 --val-fraction 1.0 \
  --epoch-flights 16 --epoch-seed 2000000 \
  --stride 50 --healthy-stride 50 --faults-per-flight 10 --healthy-ratio 1.5 \
  --epochs 20 --patience 0 --lr 1e-3 --warmup 50 --min-lr-ratio 0.05 --clip 1 \
  --node-loss 0.5 --scale-orders --calibrate \
  --checkpoints /work/runs/r3/ckpt --quiet --out /work/runs/r3/stdgcn.safetensors
