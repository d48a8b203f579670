#!/usr/bin/env python3
"""PyTorch CPU reference of the uavdiag STDGCN for `cargo bench --bench inference`
and (with --train) `cargo bench --bench train_step`.

Builds the same network in PyTorch eager (nn.Conv2d with a (K, 1) kernel for
every gated convolution, as the paper's Paddle/PyTorch code would) from a
uavdiag weights file, then times one full recomputation of the window per
step, sliding along the given flight: preprocessing (yaw relative to the
window's first sample, (x - mean) / std), forward, softmax. One thread.

    pytorch_reference.py INPUT.json OUT.json

INPUT.json: {"samples": [[16 floats] x S] (raw SI, node order),
             "models": [{"name": str, "weights": path}],
             "steps": int, "rounds": int, "warmup": int,
             "check_starts": [int]}
OUT.json:   {"torch": version, "threads": int,
             "models": {name: {"wall_ms": [...], "cpu_ms": [...] (process CPU time),
                               "check": [{"start", "class_logits", "node_logits"}]}}}
or {"skipped": reason} when torch cannot be imported (CI does not need it).

    pytorch_reference.py --train INPUT.json

Training steps of the same network in train mode (batch norm with batch
statistics and running-stat updates), Adam, the joint loss of src/train.rs
(class cross-entropy + w * the faulty-variable cross-entropy over the windows
whose variable is known), driven over stdin/stdout so that the Rust side can
interleave its rounds with PyTorch's.

INPUT.json: {"weights": path (the initial weights), "learning_rate": float,
             "var_loss_weight": float, "check_steps": int, "warmup": int,
             "batches": [{"x": [B][T][N] normalised, "y": [B], "yv": [B], "mask": [B]}]}
stdout, first line: {"torch", "threads", "losses": [loss of each check step]}
                    (steps 0..max(check_steps, warmup) have run), or {"skipped": reason};
then for each stdin line "FROM N": N steps FROM..FROM+N (batch = step mod
len(batches)), answered by one line {"wall_ms", "cpu_ms", "minflt"} per step.

Needs only torch (the safetensors file is parsed by hand).
"""

import json
import os
import struct
import sys
import time

# Before torch starts its pools.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

SKIP = "torch not installed (pip install torch --index-url https://download.pytorch.org/whl/cpu)"
BN_EPS = 1e-5


def read_safetensors(path, torch):
    """(tensors by name as float32 torch tensors, the uavdiag metadata dict)."""
    with open(path, "rb") as f:
        raw = f.read()
    (header_len,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + header_len].decode("utf-8"))
    data = bytearray(raw[8 + header_len :])
    metadata = header.pop("__metadata__", {})
    tensors = {}
    for name, info in header.items():
        if info["dtype"] != "F32":
            raise ValueError(f"{path}: {name} has dtype {info['dtype']}, expected F32")
        start, end = info["data_offsets"]
        flat = torch.frombuffer(data[start:end], dtype=torch.float32)
        tensors[name] = flat.reshape(info["shape"]).clone()
    if "uavdiag" not in metadata:
        raise ValueError(f"{path}: no 'uavdiag' metadata, not a uavdiag weights file")
    return tensors, json.loads(metadata["uavdiag"])


def build(torch, params, meta):
    """The network as an nn.Module in eval mode: [B, T, N] normalised -> logits."""
    nn = torch.nn
    F = torch.nn.functional
    cfg = meta["config"]
    valid = cfg["temporal_padding"] == "valid"
    kernel = cfg["kernel"]
    variables = meta["variables"]
    n = len(variables)

    def adjacency():
        # D^-1/2 (A + I) D^-1/2 from the metadata's "a-b a-b ..." edge list.
        a = torch.eye(n)
        for pair in meta["graph_edges"].split():
            x, y = pair.split("-")
            i, j = variables.index(x), variables.index(y)
            a[i, j] = a[j, i] = 1.0
        d = a.sum(dim=1)
        return a / torch.sqrt(torch.outer(d, d))

    def conv(prefix, kernel_t):
        w = params[f"{prefix}.weight"]
        out_c, in_c = w.shape[0], w.shape[1]
        pad = 0 if valid or kernel_t == 1 else (kernel_t - 1) // 2
        m = nn.Conv2d(in_c, out_c, (kernel_t, 1), padding=(pad, 0))
        m.weight.data.copy_(w.reshape(out_c, in_c, kernel_t, 1))
        m.bias.data.copy_(params[f"{prefix}.bias"])
        return m

    class GatedConv(nn.Module):
        def __init__(self, prefix):
            super().__init__()
            self.conv = conv(prefix, kernel)

        def forward(self, x):
            # GLU: first half the value, second half the gate.
            return F.glu(self.conv(x), dim=1)

    class Stgcm(nn.Module):
        def __init__(self, prefix, a_hat):
            super().__init__()
            self.temporal1 = GatedConv(f"{prefix}.temporal1")
            self.graph = conv(f"{prefix}.graph", 1)
            self.temporal2 = GatedConv(f"{prefix}.temporal2")
            self.residual = conv(f"{prefix}.residual", 1) if f"{prefix}.residual.weight" in params else None
            c = params[f"{prefix}.bn.weight"].shape[0]
            self.bn = nn.BatchNorm2d(c, eps=BN_EPS)
            self.bn.weight.data.copy_(params[f"{prefix}.bn.weight"])
            self.bn.bias.data.copy_(params[f"{prefix}.bn.bias"])
            self.bn.running_mean.copy_(params[f"{prefix}.bn.running_mean"])
            self.bn.running_var.copy_(params[f"{prefix}.bn.running_var"])
            self.register_buffer("a_hat", a_hat)

        def forward(self, x):
            h = self.temporal1(x)
            h = self.graph(torch.matmul(h, self.a_hat))  # one hop, then channel mixing
            h = self.temporal2(h)
            r = x[:, :, x.shape[2] - h.shape[2] :]
            if self.residual is not None:
                r = self.residual(r)
            return self.bn(h + r)

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            a_hat = adjacency()
            self.blocks = nn.ModuleList(
                [Stgcm(f"stgcm{i + 1}", a_hat) for i in range(len(cfg["channels"]))]
            )
            self.head = GatedConv("head.temporal")
            self.fc1 = nn.Linear(*reversed(params["head.fc1.weight"].shape))
            self.fc2 = nn.Linear(*reversed(params["head.fc2.weight"].shape))
            self.node = nn.Linear(*reversed(params["head.node.weight"].shape))
            for name in ("fc1", "fc2", "node"):
                getattr(self, name).weight.data.copy_(params[f"head.{name}.weight"])
                getattr(self, name).bias.data.copy_(params[f"head.{name}.bias"])
            c_in = cfg["diff_order"] + 1 if cfg["use_difference"] else 1
            mask = torch.ones(1, c_in, 1, n)
            if not cfg.get("yaw_level", False):
                mask[0, 0, 0, variables.index("yaw")] = 0.0  # yaw only through its differences
            self.register_buffer("yaw_mask", mask)

        def difference(self, x):
            t, order = x.shape[2], cfg["diff_order"]
            orders = [x]
            for _ in range(order):
                prev = orders[-1]
                orders.append(prev[:, :, 1:] - prev[:, :, :-1])
            if valid:
                out = [o[:, :, o.shape[2] - (t - order) :] for o in orders]
            else:
                out = [F.pad(o, (0, 0, t - o.shape[2], 0)) for o in orders]
            return torch.cat(out, dim=1)

        def forward(self, x):
            h = x[:, None]
            if cfg["use_difference"]:
                h = self.difference(h)
            h = h * self.yaw_mask
            for block in self.blocks:
                h = block(h)
            pooled = self.head(h).mean(dim=2)  # [B, C, N]
            class_logits = self.fc2(torch.relu(self.fc1(pooled.flatten(1))))
            node_logits = self.node(pooled.transpose(1, 2)).squeeze(2)
            return class_logits, node_logits

    return Net().eval()


def run(torch, request):
    samples = torch.tensor(request["samples"], dtype=torch.float32)
    out = {"torch": torch.__version__, "threads": torch.get_num_threads(), "models": {}}
    models = {}
    for m in request["models"]:
        params, meta = read_safetensors(m["weights"], torch)
        net = build(torch, params, meta)
        yaw = meta["variables"].index("yaw")
        mean = torch.tensor(meta["norm_mean"], dtype=torch.float32)
        std = torch.tensor(meta["norm_std"], dtype=torch.float32)
        models[m["name"]] = (net, meta["window"], yaw, mean, std, meta["yaw_relative"])
        out["models"][m["name"]] = {"wall_ms": [], "cpu_ms": [], "check": []}

    def step(name, start):
        net, window, yaw, mean, std, yaw_relative = models[name]
        x = samples[start : start + window].clone()
        if yaw_relative:
            x[:, yaw] -= x[0, yaw].clone()
        x = ((x - mean) / std)[None]
        class_logits, node_logits = net(x)
        return (
            class_logits,
            node_logits,
            torch.softmax(class_logits, dim=-1),
            torch.softmax(node_logits, dim=-1),
        )

    steps, rounds, warmup = request["steps"], request["rounds"], request["warmup"]
    with torch.inference_mode():
        for name in models:
            for start in request["check_starts"]:
                c, n, _, _ = step(name, start)
                out["models"][name]["check"].append(
                    {"start": start, "class_logits": c[0].tolist(), "node_logits": n[0].tolist()}
                )
            for i in range(warmup):
                step(name, i)
        # Interleaved rounds, as the Rust side measures, so that load from
        # other processes falls on every model alike.
        per_round = steps // rounds
        for r in range(rounds):
            for name in models:
                wall = out["models"][name]["wall_ms"]
                cpu = out["models"][name]["cpu_ms"]
                for i in range(per_round):
                    start = r * per_round + i
                    c0, t0 = time.process_time_ns(), time.perf_counter_ns()
                    step(name, start)
                    wall.append((time.perf_counter_ns() - t0) / 1e6)
                    cpu.append((time.process_time_ns() - c0) / 1e6)
    return out


def train(torch, request):
    """The --train protocol (see the module docstring)."""
    import resource

    F = torch.nn.functional
    params, meta = read_safetensors(request["weights"], torch)
    net = build(torch, params, meta).train()
    opt = torch.optim.Adam(net.parameters(), lr=request["learning_rate"])
    w = request["var_loss_weight"]
    batches = [
        (
            torch.tensor(b["x"], dtype=torch.float32),
            torch.tensor(b["y"], dtype=torch.int64),
            torch.tensor(b["yv"], dtype=torch.int64),
            torch.tensor(b["mask"], dtype=torch.float32),
        )
        for b in request["batches"]
    ]

    def step(s):
        x, y, yv, mask = batches[s % len(batches)]
        opt.zero_grad(set_to_none=True)
        class_logits, node_logits = net(x)
        loss = F.cross_entropy(class_logits, y)
        known = float(mask.sum())
        if known > 0 and w != 0:
            logp = F.log_softmax(node_logits, dim=-1)
            picked = logp.gather(1, yv[:, None]).squeeze(1)
            loss = loss + w * (-(picked * mask).sum() / known)
        loss.backward()
        opt.step()
        return float(loss.detach())

    first = max(request["check_steps"], request["warmup"])
    losses = [step(s) for s in range(first)][: request["check_steps"]]
    print(
        json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(), "losses": losses}),
        flush=True,
    )
    for line in sys.stdin:
        start, n = (int(v) for v in line.split())
        out = {"wall_ms": [], "cpu_ms": [], "minflt": []}
        for s in range(start, start + n):
            f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            c0, t0 = time.process_time_ns(), time.perf_counter_ns()
            step(s)
            out["wall_ms"].append((time.perf_counter_ns() - t0) / 1e6)
            out["cpu_ms"].append((time.process_time_ns() - c0) / 1e6)
            out["minflt"].append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
        print(json.dumps(out), flush=True)


def import_torch():
    try:
        import torch
    except ImportError:
        return None
    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)
    return torch


def main(argv):
    if len(argv) == 3 and argv[1] == "--train":
        with open(argv[2]) as f:
            request = json.load(f)
        torch = import_torch()
        if torch is None:
            print(json.dumps({"skipped": SKIP}), flush=True)
        else:
            train(torch, request)
        return
    if len(argv) != 3:
        sys.exit(f"usage: {argv[0]} INPUT.json OUT.json")
    with open(argv[1]) as f:
        request = json.load(f)
    torch = import_torch()
    result = {"skipped": SKIP} if torch is None else run(torch, request)
    with open(argv[2], "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main(sys.argv)
