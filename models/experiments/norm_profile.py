#!/usr/bin/env python3
"""Experiment (not adopted; models/README.md): a per-vehicle input profile as
a rewritten normalisation. Each variable's median and robust tick-to-tick
spread on a vehicle's healthy flight are mapped onto the simulator's, by
rewriting norm_mean/norm_std in a copy of the model file's metadata. No
weight changes; yaw is left alone.

  uavdiag dataset --flights 0 --log LOG --out VEH_DIR
  uavdiag dataset --flights 6 --seed 10000 --duration 120 --out SIM_DIR
  python3 norm_profile.py MODEL VEH_DIR SIM_DIR OUT.safetensors
  uavdiag eval OUT.safetensors --flights 0 --log LOG --faults-per-flight 20 --fault-seed 30000
"""
import glob
import json
import struct
import sys

import numpy as np

YAW = 6


def flights(folder):
    return [np.genfromtxt(f, delimiter=",", skip_header=2) for f in sorted(glob.glob(folder + "/*.csv"))]


def stats(folder):
    """Median of the valid ticks and robust spread of consecutive valid ticks' changes."""
    levels, steps = [], []
    for a in flights(folder):
        valid, x = a[:, 1] == 1, a[:, 2:]
        levels.append(x[valid])
        steps.append(np.diff(x, axis=0)[valid[1:] & valid[:-1]])
    levels, steps = np.concatenate(levels), np.concatenate(steps)
    spread = 1.4826 * np.median(np.abs(steps - np.median(steps, 0)), 0)
    return np.median(levels, 0), spread


def main():
    model, vehicle, sim, out = sys.argv[1:5]
    mu_v, d_v = stats(vehicle)
    mu_r, d_r = stats(sim)
    raw = open(model, "rb").read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + n])
    meta = json.loads(header["__metadata__"]["uavdiag"])
    ratio = d_v / np.maximum(d_r, 1e-9)
    for k in range(16):
        if k == YAW:
            continue
        # x' = mu_r + (x - mu_v) / ratio, then (x' - m) / s == (x - m') / s'.
        m, s = meta["norm_mean"][k], meta["norm_std"][k]
        meta["norm_mean"][k] = float(mu_v[k] - (mu_r[k] - m) * ratio[k])
        meta["norm_std"][k] = float(s * ratio[k])
    print("spread ratio vehicle/simulator:", np.round(ratio, 2))
    header["__metadata__"]["uavdiag"] = json.dumps(meta)
    hb = json.dumps(header).encode()
    hb += b" " * ((8 - len(hb) % 8) % 8)
    open(out, "wb").write(struct.pack("<Q", len(hb)) + hb + raw[8 + n :])


if __name__ == "__main__":
    main()
