#!/usr/bin/env python3
"""Independent reference for uavdiag's log import, computed with pymavlink.

    log_reference.py FILE [--rate HZ] [--max-gap S] [--max-jump S]

Prints JSON: message counts per type as pymavlink reads them, corrupt data
(tlog), NaN fields per type (DataFlash), the four streams uavdiag uses (PWM,
attitude, gyro, accel; default sources: SERVO_OUTPUT_RAW port 0, ATTITUDE,
RAW_IMU from component 1 / DataFlash RCOU, ATT, IMU instance 0) and the
fixed-tick series the rules of uavdiag's resampler give for them (see
src/telemetry/resample.rs): linear interpolation between bracketing
observations, a tick bracketed when every stream's bracket spans at most
max_gap, valid when it and the tick before it are bracketed, the clock
restarting when it goes back by more than max_gap or ahead by more than
max_jump, yaw unwrapped, angular accelerations the backward difference of the
rates. None of uavdiag's code is used: parsing is pymavlink's.
"""
import argparse
import bisect
import json
import math
import os

import numpy as np
from pymavlink import DFReader, mavutil

G = 9.80665
STREAMS = ("pwm", "attitude", "gyro", "accel")


def tlog_observations(path, counts, out):
    """pymavlink's view of a .tlog; yields (stream, t, values)."""
    m = mavutil.mavlink_connection(path, dialect="ardupilotmega", robust_parsing=True)
    bad, bad_bytes, end = 0, 0, 0
    first = last = None
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        end = m.f.tell()
        kind = msg.get_type()
        if kind == "BAD_DATA":
            bad += 1
            bad_bytes += 8 + len(msg.data)
            continue
        counts[kind] = counts.get(kind, 0) + 1
        ts = msg._timestamp
        first = ts if first is None else first
        last = ts
        if msg.get_srcComponent() != 1:
            continue
        if kind == "ATTITUDE":
            yield "attitude", msg.time_boot_ms / 1e3, [msg.roll, msg.pitch, msg.yaw]
        elif kind == "RAW_IMU":
            t = msg.time_usec / 1e6
            yield "gyro", t, [msg.xgyro / 1e3, msg.ygyro / 1e3, msg.zgyro / 1e3]
            yield "accel", t, [msg.xacc * G / 1e3, msg.yacc * G / 1e3, msg.zacc * G / 1e3]
        elif kind == "SERVO_OUTPUT_RAW" and msg.port == 0:
            pwm = [msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw]
            yield "pwm", msg.time_usec / 1e6, pwm
    out["bad_data"] = bad
    # What pymavlink did not read at the end is a truncated record.
    out["trailing_bytes"] = os.path.getsize(path) - end
    out["corrupt_bytes"] = bad_bytes + out["trailing_bytes"]
    out["first_time_s"], out["last_time_s"] = first, last


RCOU_NAMES = [tuple(f"{p}{i}" for i in range(1, 5)) for p in ("C", "Ch", "Chan")]


def dataflash_observations(path, counts, out):
    """pymavlink's DFReader view of a .bin or text .log."""
    if path.endswith(".bin"):
        r = DFReader.DFReader_binary(path)
    else:
        r = DFReader.DFReader_text(path)
    nan = {}
    while True:
        msg = r.recv_msg()
        if msg is None:
            break
        kind = msg.get_type()
        counts[kind] = counts.get(kind, 0) + 1
        for col in msg.get_fieldnames():
            v = getattr(msg, col, None)
            if isinstance(v, float) and not math.isfinite(v):
                nan[kind] = nan.get(kind, 0) + 1
        cols = msg.get_fieldnames()
        if "TimeUS" in cols:
            t = msg.TimeUS / 1e6
        elif "TimeMS" in cols:
            t = msg.TimeMS / 1e3
        else:
            continue
        if kind == "ATT":
            r_, p_, y_ = (math.radians(getattr(msg, c)) for c in ("Roll", "Pitch", "Yaw"))
            y_ = y_ - 2 * math.pi * math.floor((y_ + math.pi) / (2 * math.pi))
            yield "attitude", t, [r_, p_, y_]
        elif kind == "IMU" and getattr(msg, "I", 0) == 0:
            yield "gyro", t, [msg.GyrX, msg.GyrY, msg.GyrZ]
            yield "accel", t, [msg.AccX, msg.AccY, msg.AccZ]
        elif kind == "RCOU":
            # Copter 3.4+ C1.., 3.3-dev/3.3 Ch1.., 3.1 Chan1..
            names = next((n for n in RCOU_NAMES if n[0] in cols), None)
            if names is not None:
                yield "pwm", t, [getattr(msg, c) for c in names]
    out["non_finite"] = nan


def split_runs(observations, max_gap, max_jump):
    """Accepted observations per stream, split into clock runs."""
    runs, now = [], None
    stats = {s: {"accepted": 0, "intervals": 0, "span_s": 0.0, "out_of_order": 0, "duplicates": 0}
             for s in STREAMS}
    times = []
    for stream, t, values in observations:
        if not (math.isfinite(t) and all(math.isfinite(v) for v in values)):
            continue
        if now is None or t < now - max_gap or t > now + max_jump:
            runs.append({s: ([], []) for s in STREAMS})
            now = None
        ts, vs = runs[-1][stream]
        st = stats[stream]
        if ts and t == ts[-1]:
            st["duplicates"] += 1
            continue
        if ts and t < ts[-1]:
            st["out_of_order"] += 1
            continue
        if ts:
            st["intervals"] += 1
            st["span_s"] += t - ts[-1]
        st["accepted"] += 1
        ts.append(t)
        vs.append(list(values))
        times.append(t)
        now = t if now is None else max(now, t)
    return runs, stats, times


def resample(run, rate, max_gap):
    """Ticks of one clock run: (t, bracketed, 16 values)."""
    if any(not run[s][0] for s in STREAMS):
        return []
    ts = {s: np.array(run[s][0]) for s in STREAMS}
    vs = {s: np.array(run[s][1], dtype=float) for s in STREAMS}
    vs["attitude"][:, 2] = np.unwrap(vs["attitude"][:, 2])
    now = max(ts[s][-1] for s in STREAMS)
    k = math.ceil(max(ts[s][0] for s in STREAMS) * rate - 1e-6)
    ticks, prev = [], None
    while True:
        t = k / rate
        sample, bracketed = {}, True
        for s in STREAMS:
            times, values = ts[s], vs[s]
            j = bisect.bisect_left(times, t)
            if j < len(times) and times[j] == t:
                sample[s] = values[j]
            elif j < len(times) and j > 0:
                w = (t - times[j - 1]) / (times[j] - times[j - 1])
                sample[s] = values[j - 1] + w * (values[j] - values[j - 1])
                bracketed &= bool(times[j] - times[j - 1] <= max_gap)
            elif j == len(times) and now - times[-1] > max_gap:
                sample[s] = values[-1]
                bracketed = False
            else:
                return ticks
        rates = sample["gyro"]
        acc = [0.0, 0.0, 0.0] if prev is None else list((rates - prev[2]) * rate)
        row = list(sample["pwm"]) + list(sample["attitude"]) + list(rates) + acc + list(sample["accel"])
        valid = bracketed and prev is not None and prev[1]
        ticks.append((t, valid, row))
        prev = (t, bracketed, rates)
        k += 1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--max-gap", type=float, default=0.5)
    ap.add_argument("--max-jump", type=float, default=10.0)
    a = ap.parse_args()
    out, counts = {}, {}
    with open(a.file, "rb") as f:
        head = f.read(2)
    if head == b"\xa3\x95":
        out["format"] = "bin"
        obs = list(dataflash_observations(a.file, counts, out))
    elif a.file.endswith(".log"):
        out["format"] = "log"
        obs = list(dataflash_observations(a.file, counts, out))
    else:
        out["format"] = "tlog"
        obs = list(tlog_observations(a.file, counts, out))
    out["messages"] = counts
    runs, stats, times = split_runs(obs, a.max_gap, a.max_jump)
    if out["format"] != "tlog" and times:
        out["first_time_s"], out["last_time_s"] = min(times), max(times)
    out["streams"] = stats
    out["segments"], out["valid"], out["samples"] = [], [], []
    for run in runs:
        ticks = resample(run, a.rate, a.max_gap)
        if ticks:
            out["segments"].append({"t0_s": ticks[0][0], "len": len(ticks)})
        for _, valid, row in ticks:
            out["valid"].append(valid)
            out["samples"].append([float(x) for x in row])
    print(json.dumps(out))


if __name__ == "__main__":
    main()
