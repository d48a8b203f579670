#!/usr/bin/env python3
"""Seed corpora for the fuzz targets (scripts/fuzz.sh), written to
fuzz/corpus/<target>/. Generated, never committed: the real logs stay in
../shared/data/real and only small cuts of them go to the corpus.

AFL wants small inputs (a few kB): a large log is cut into its start and a
few middle chunks. A DataFlash chunk from the middle has no FMT records, so
it is also given the log's FMT records of the types it holds (a "distilled"
seed that reaches the extraction and the resampler). MAVLink seeds for the
link target are .tlog records with their timestamps stripped, starting at
the autopilot's HEARTBEAT (the daemon learns the autopilot from it).

usage: scripts/fuzz_seeds.py [--uavdiag BIN] [--tiny-model FILE] [TARGET ...]
"""

import argparse
import glob
import os
import shutil
import struct
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REAL = os.path.join(ROOT, "..", "shared", "data", "real")
CORPUS = os.path.join(ROOT, "fuzz", "corpus")
TARGETS = ["tlog", "dataflash_binary", "dataflash_text", "mavlink_pipeline", "weights", "config"]
CHUNK = 4096
DF_HEAD = b"\xa3\x95"
FMT_TYPE = 128
FMT_LEN = 89


def write(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# --- .tlog -----------------------------------------------------------------

def tlog_records(data):
    """(offset, end, packet) of each well-framed record (no CRC check)."""
    out, i = [], 0
    while i + 9 <= len(data):
        stx = data[i + 8]
        if stx == 0xFE and i + 10 <= len(data):
            n = 8 + data[i + 9] + 8
        elif stx == 0xFD and i + 11 <= len(data):
            n = 8 + 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        else:
            i += 1
            continue
        if i + n > len(data):
            break
        out.append((i, i + n, data[i + 8:i + n]))
        i += n
    return out


def is_autopilot_heartbeat(packet):
    if packet[0] == 0xFE:
        return packet[5] == 0 and packet[4] == 1
    return packet[7:10] == b"\0\0\0" and packet[6] == 1


def tlog_seeds(name, data, chunks=3):
    """Cuts of whole records: the start and `chunks` middle pieces, each
    from an autopilot HEARTBEAT on; as .tlog and as link bytes."""
    recs = tlog_records(data)
    if not recs:
        return
    starts = [0] + [len(recs) * (k + 1) // (chunks + 1) for k in range(chunks)]
    for k, s in enumerate(starts):
        while s < len(recs) and not is_autopilot_heartbeat(recs[s][2]):
            s += 1
        if s >= len(recs):
            continue
        e = s
        while e < len(recs) and recs[e][1] - recs[s][0] < CHUNK:
            e += 1
        write("tlog", f"{name}.{k}.tlog", data[recs[s][0]:recs[e - 1][1]])
        write("mavlink_pipeline", f"{name}.{k}.mav",
              b"".join(r[2] for r in recs[s:e]))


# --- DataFlash .bin --------------------------------------------------------

def df_records(data):
    """(type, offset, length) of each record, framed by the FMT records."""
    lengths = {FMT_TYPE: FMT_LEN}
    names = {}
    out, i = [], 0
    while i + 3 <= len(data):
        if data[i:i + 2] != DF_HEAD or data[i + 2] not in lengths:
            i += 1
            continue
        t, n = data[i + 2], lengths[data[i + 2]]
        if i + n > len(data):
            break
        if t == FMT_TYPE:
            ft, fl = data[i + 3], data[i + 4]
            lengths[ft] = fl
            names[ft] = data[i + 5:i + 9].rstrip(b"\0").decode("ascii", "replace")
        out.append((t, i, n))
        i += n
    return out, names


WANTED = {"ATT", "IMU", "IMU2", "IMU3", "RCOU", "RATE", "EV", "ARM", "MOT"}


def bin_seeds(name, data, chunks=3):
    write("dataflash_binary", f"{name}.head", data[:CHUNK])
    recs, names = df_records(data)
    fmts = {data[o + 3]: data[o:o + n] for t, o, n in recs if t == FMT_TYPE}
    body = [r for r in recs if r[0] != FMT_TYPE]
    for k in range(chunks):
        mid = len(data) * (k + 1) // (chunks + 1)
        write("dataflash_binary", f"{name}.mid{k}", data[mid:mid + CHUNK // 2])
        # Distilled: the FMTs of the wanted types + their records from here on.
        at = next((j for j, r in enumerate(body) if r[1] >= mid), None)
        if at is None:
            continue
        picked, size = [], 0
        for t, o, n in body[at:]:
            if names.get(t) in WANTED:
                picked.append(data[o:o + n])
                size += n
                if size > CHUNK:
                    break
        types = sorted({p[2] for p in picked})
        head = b"".join(fmts[t] for t in types if t in fmts)
        write("dataflash_binary", f"{name}.distilled{k}", head + b"".join(picked))


# --- DataFlash text .log ---------------------------------------------------

def text_seeds(name, data, chunks=3):
    lines = data.split(b"\n")
    fmts = [l for l in lines if l.lstrip().startswith(b"FMT,")]
    wanted = [l for l in lines
              if l.split(b",")[0].strip().decode("ascii", "replace") in WANTED]
    write("dataflash_text", f"{name}.head", data[:CHUNK])
    for k in range(chunks):
        mid = len(wanted) * (k + 1) // (chunks + 1)
        picked, size = [], 0
        for l in wanted[mid:]:
            picked.append(l)
            size += len(l) + 1
            if size > CHUNK:
                break
        used = {l.split(b",")[0].strip() for l in picked}
        head = [f for f in fmts if len(f.split(b",")) > 3 and f.split(b",")[3].strip() in used]
        write("dataflash_text", f"{name}.distilled{k}", b"\n".join(head + picked) + b"\n")


# --- simulator, model, config ----------------------------------------------

def sim_seeds(uavdiag):
    runs = [
        ("hover", ["--profile", "hover", "--no-takeoff", "--duration", "1.2"]),
        ("takeoff", ["--profile", "manual", "--duration", "1.5", "--seed", "3"]),
        ("fault", ["--profile", "hover", "--no-takeoff", "--duration", "1.2",
                   "--fault", "roll_rate:bias@0.2+0.5"]),
        ("reboot", ["--profile", "hover", "--no-takeoff", "--duration", "2",
                    "--reboot-at", "0.8"]),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in runs:
            path = os.path.join(tmp, name + ".tlog")
            subprocess.run([uavdiag, "sim", "--speed", "0", "--tlog", path] + args,
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            data = open(path, "rb").read()
            write("tlog", f"sim-{name}.tlog", data[:2 * CHUNK])
            recs = tlog_records(data)
            raw, size = [], 0
            for r in recs:
                raw.append(r[2])
                size += len(r[2])
                if size > 2 * CHUNK:
                    break
            write("mavlink_pipeline", f"sim-{name}.mav", b"".join(raw))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uavdiag", default=os.path.join(ROOT, "target", "release", "uavdiag"))
    ap.add_argument("--tiny-model", help="a small weights file for the weights corpus")
    ap.add_argument("targets", nargs="*", default=TARGETS)
    a = ap.parse_args()
    for t in a.targets:
        shutil.rmtree(os.path.join(CORPUS, t), ignore_errors=True)
    real = sorted(glob.glob(os.path.join(REAL, "*")))
    if not real:
        sys.exit(f"no real logs in {REAL}")
    for path in real:
        name = os.path.splitext(os.path.basename(path))[0][:40]
        data = open(path, "rb").read()
        if path.endswith(".tlog") and "tlog" in a.targets + ["mavlink_pipeline"]:
            tlog_seeds(name, data)
        elif data.startswith(DF_HEAD) and "dataflash_binary" in a.targets:
            bin_seeds(name, data)
        elif path.endswith(".log") and "dataflash_text" in a.targets:
            text_seeds(name, data)
    if {"tlog", "mavlink_pipeline"} & set(a.targets):
        sim_seeds(a.uavdiag)
    if "weights" in a.targets:
        if not a.tiny_model:
            sys.exit("weights: pass --tiny-model (fuzz's seed_model binary writes one)")
        write("weights", "tiny.safetensors", open(a.tiny_model, "rb").read())
        shipped = open(os.path.join(ROOT, "models", "stdgcn.safetensors"), "rb").read()
        # The shipped model's header and the start of its tensors.
        (n,) = struct.unpack("<Q", shipped[:8])
        write("weights", "shipped-head.safetensors", shipped[:8 + n + 256])
    if "config" in a.targets:
        for path in glob.glob(os.path.join(ROOT, "config", "*.toml")):
            write("config", os.path.basename(path), open(path, "rb").read())
        write("config", "minimal.toml", b'[link]\nurl = "udpin:0.0.0.0:14550"\n')
        write("config", "signing.toml",
              b'[link]\nurl = "udpout:127.0.0.1:14550"\nreconnect_min_s = 0.5\n'
              b'reconnect_max_s = 5.0\n[link.signing]\nkey_file = "/etc/k"\n'
              b'timestamp_file = "/var/lib/ts"\n[telemetry]\nrate_hz = 10.0\n'
              b'[report]\nheartbeat_hz = 1.0\n')
    for t in a.targets:
        d = os.path.join(CORPUS, t)
        files = os.listdir(d) if os.path.isdir(d) else []
        size = sum(os.path.getsize(os.path.join(d, f)) for f in files)
        print(f"{t}: {len(files)} seeds, {size} bytes")


if __name__ == "__main__":
    main()
