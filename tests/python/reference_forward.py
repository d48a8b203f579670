#!/usr/bin/env python3
"""Independent NumPy reference of the uavdiag STDGCN forward pass.

Written from the paper and the weights-file format, not from the Rust code:
it parses the safetensors file by hand, rebuilds the normalised adjacency
from the edge list in the metadata, preprocesses raw windows (yaw relative to
the first sample, then (x - mean) / std) and runs the network in float64
with plain convolutions (no im2col).

    reference_forward.py WEIGHTS.safetensors WINDOWS.json OUT.json

WINDOWS.json: {"windows": [[[16 floats] x window] x batch]} (raw SI samples).
OUT.json: {"class_logits", "node_logits", "class_probs", "var_probs"}, each
[batch][n].
"""

import json
import struct
import sys

import numpy as np

BN_EPS = 1e-5


def read_safetensors(path):
    """(tensors by name as float64 arrays, metadata dict)."""
    with open(path, "rb") as f:
        raw = f.read()
    (header_len,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + header_len].decode("utf-8"))
    data = raw[8 + header_len :]
    metadata = header.pop("__metadata__", {})
    tensors = {}
    for name, info in header.items():
        if info["dtype"] != "F32":
            raise ValueError(f"{name}: dtype {info['dtype']}, expected F32")
        start, end = info["data_offsets"]
        arr = np.frombuffer(data[start:end], dtype="<f4").reshape(info["shape"])
        tensors[name] = arr.astype(np.float64)
    return tensors, metadata


def normalized_adjacency(variables, edges_text):
    """D^-1/2 (A + I) D^-1/2 from the 'a-b a-b ...' edge list."""
    n = len(variables)
    a = np.eye(n)
    for pair in edges_text.split():
        x, y = pair.split("-")
        i, j = variables.index(x), variables.index(y)
        a[i, j] = a[j, i] = 1.0
    d = a.sum(axis=1)
    return a / np.sqrt(np.outer(d, d))


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def softmax(x):
    e = np.exp(x - x.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def difference(x, order, valid):
    """x [B,1,T,N] -> [B, order+1, T', N]; undefined leading values are 0."""
    t = x.shape[2]
    orders = [x]
    for _ in range(order):
        prev = orders[-1]
        orders.append(prev[:, :, 1:] - prev[:, :, :-1])
    if valid:
        out = [o[:, :, o.shape[2] - (t - order) :] for o in orders]
    else:
        out = [np.pad(o, ((0, 0), (0, 0), (t - o.shape[2], 0), (0, 0))) for o in orders]
    return np.concatenate(out, axis=1)


def stuck_zero(raw, order, valid, yaw):
    """Indicator channels from the raw windows [B,T,N]: equal to the tick
    before (aligned like order 1), exactly 0 (aligned like order 0; never
    for yaw, which the network sees relative to the window)."""
    t = raw.shape[1]
    stuck = (raw[:, 1:] == raw[:, :-1]).astype(np.float64)[:, None]
    zero = (raw == 0.0).astype(np.float64)[:, None]
    zero[:, :, :, yaw] = 0.0
    if valid:
        return np.concatenate([stuck[:, :, stuck.shape[2] - (t - order) :], zero[:, :, order:]], axis=1)
    stuck = np.pad(stuck, ((0, 0), (0, 0), (1, 0), (0, 0)))
    return np.concatenate([stuck, zero], axis=1)


def gated_conv(x, w, b, valid):
    """GLU over time: (K1*x + b1) * sigmoid(K2*x + b2); w [2Co, Ci, K]."""
    k = w.shape[2]
    if not valid:
        p = (k - 1) // 2
        x = np.pad(x, ((0, 0), (0, 0), (p, k - 1 - p), (0, 0)))
    t_out = x.shape[2] - k + 1
    y = np.zeros((x.shape[0], w.shape[0], t_out, x.shape[3]))
    for j in range(k):
        y += np.einsum("oc,bctn->botn", w[:, :, j], x[:, :, j : j + t_out, :])
    y += b[None, :, None, None]
    c_out = w.shape[0] // 2
    return y[:, :c_out] * sigmoid(y[:, c_out:])


def graph_conv(x, w, b, a_hat):
    """One hop over the graph, then channel mixing."""
    h = np.einsum("ij,bctj->bcti", a_hat, x)
    return np.einsum("oc,bctn->botn", w, h) + b[None, :, None, None]


def batch_norm_eval(x, p, prefix):
    def per_channel(name):
        return p[f"{prefix}.{name}"][None, :, None, None]

    mean, var = per_channel("running_mean"), per_channel("running_var")
    return (x - mean) / np.sqrt(var + BN_EPS) * per_channel("weight") + per_channel("bias")


def edge_mix(h, p, a_hat):
    """The per-edge channels: e[b,m,t,i] = bias[m,i] + sum over input
    channels c and nodes j with a_hat[i,j] != 0 of W[c,j,m,i] h[b,c,t,j]."""
    b, c, t, n = h.shape
    w = p["edge_mix.weight"].reshape(c, n, -1, n)  # [C, N_j, M, N_i]
    m = w.shape[2]
    w = w * (a_hat != 0).T[None, :, None, :]
    e = np.einsum("bctj,cjmi->bmti", h, w)
    return e + p["edge_mix.bias"].reshape(m, n)[None, :, None, :]


def stgcm(x, p, prefix, a_hat, valid):
    h = gated_conv(x, p[f"{prefix}.temporal1.weight"], p[f"{prefix}.temporal1.bias"], valid)
    h = graph_conv(h, p[f"{prefix}.graph.weight"], p[f"{prefix}.graph.bias"], a_hat)
    h = gated_conv(h, p[f"{prefix}.temporal2.weight"], p[f"{prefix}.temporal2.bias"], valid)
    r = x[:, :, x.shape[2] - h.shape[2] :]
    if f"{prefix}.residual.weight" in p:
        r = np.einsum("oc,bctn->botn", p[f"{prefix}.residual.weight"], r)
        r = r + p[f"{prefix}.residual.bias"][None, :, None, None]
    return batch_norm_eval(h + r, p, f"{prefix}.bn")


def forward(x, p, cfg, a_hat, yaw, raw):
    """x [B,T,N] normalised, raw [B,T,N] as given -> (class logits [B,C],
    node logits [B,N])."""
    valid = cfg["temporal_padding"] == "valid"
    h = x[:, None, :, :]
    if cfg["use_difference"]:
        h = difference(h, cfg["diff_order"], valid)
        if cfg.get("stuck_zero", False):
            h = np.concatenate([h, stuck_zero(raw, cfg["diff_order"], valid, yaw)], axis=1)
    if not cfg.get("yaw_level", False):
        # The network sees yaw only through its differences.
        h = h.copy()
        h[:, 0, :, yaw] = 0.0
    if cfg.get("edge_mix", 0):
        h = np.concatenate([h, edge_mix(h, p, a_hat)], axis=1)
    for i in range(len(cfg["channels"])):
        h = stgcm(h, p, f"stgcm{i + 1}", a_hat, valid)
    h = gated_conv(h, p["head.temporal.weight"], p["head.temporal.bias"], valid)
    pooled = h.mean(axis=2)  # [B, C, N]
    flat = pooled.reshape(pooled.shape[0], -1)
    hidden = np.maximum(flat @ p["head.fc1.weight"].T + p["head.fc1.bias"], 0.0)
    class_logits = hidden @ p["head.fc2.weight"].T + p["head.fc2.bias"]
    node_logits = np.einsum("bcn,c->bn", pooled, p["head.node.weight"][0]) + p["head.node.bias"][0]
    return class_logits, node_logits


def preprocess(windows, meta):
    x = np.array(windows, dtype=np.float32).astype(np.float64)  # [B, T, N]
    if meta["yaw_relative"]:
        yaw = meta["variables"].index("yaw")
        x[:, :, yaw] -= x[:, :1, yaw]
    mean = np.array(meta["norm_mean"], dtype=np.float32).astype(np.float64)
    std = np.array(meta["norm_std"], dtype=np.float32).astype(np.float64)
    return (x - mean) / std


def main(argv):
    weights_path, windows_path, out_path = argv[1:4]
    params, metadata = read_safetensors(weights_path)
    meta = json.loads(metadata["uavdiag"])
    cfg = meta["config"]
    with open(windows_path) as f:
        windows = json.load(f)["windows"]
    x = preprocess(windows, meta)
    if x.shape[1:] != (meta["window"], len(meta["variables"])):
        raise ValueError(f"windows have shape {x.shape}")
    a_hat = normalized_adjacency(meta["variables"], meta["graph_edges"])
    raw = np.array(windows, dtype=np.float32).astype(np.float64)
    class_logits, node_logits = forward(x, params, cfg, a_hat, meta["variables"].index("yaw"), raw)
    out = {
        "class_logits": class_logits.tolist(),
        "node_logits": node_logits.tolist(),
        "class_probs": softmax(class_logits).tolist(),
        "var_probs": softmax(node_logits).tolist(),
    }
    with open(out_path, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv)
