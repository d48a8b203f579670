#!/usr/bin/env python3
"""Per group (PWM: SERVO_OUTPUT_RAW / RCOU; attitude: ATTITUDE / ATT; IMU:
RAW_IMU / IMU instance 0), how a log's messages arrived, read with pymavlink
alone: an independent check of what `uavdiag inspect` prints as `timing`
(src/telemetry/timing.rs, whose docs define the figures).

Times are the vehicle's: time_boot_ms / time_usec in a .tlog (autopilot
component 1 only), TimeUS (or TimeMS) in a DataFlash log. Only the armed
stretches count: from the autopilot's HEARTBEATs in a .tlog, from EV (10
armed, 11 disarmed) and ARM records in a DataFlash log, whose state before
its first event is the opposite of that event. An interval that goes back
in time or ahead by more than 10 s separates two runs.

Figures: rate (intervals > 0 over their total length), period (their
median), jitter (standard deviation of the intervals in (0, 2 periods], ms
and % of the period), drops (share of intervals over 2 periods), duplicates
(share of zero intervals), repeats (share of intervals > 0 after which every
value is the previous one) and isolated repeats (those whose neighbouring
intervals are not repeats).

usage: /work/runs/venv/bin/python scripts/stream_timing.py LOG [...]
"""

import statistics
import sys

from pymavlink import mavutil

GROUPS = {"pwm": ("SERVO_OUTPUT_RAW", "RCOU"), "attitude": ("ATTITUDE", "ATT"), "imu": ("RAW_IMU", "IMU")}
MAX_JUMP_S = 10.0


def arrivals(path):
    """(group, time, values, armed) in log order, armed None when unknown."""
    tlog = path.endswith(".tlog")
    conn = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    names = [n for g in GROUPS.values() for n in g] + ["HEARTBEAT", "EV", "ARM"]
    armed, first = None, None
    out = []
    while True:
        msg = conn.recv_match(type=names)
        if msg is None:
            break
        kind, d = msg.get_type(), msg.to_dict()
        if tlog and msg.get_srcComponent() != 1:
            continue
        if kind == "HEARTBEAT":
            if d["autopilot"] != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
                armed = bool(d["base_mode"] & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            continue
        if kind in ("EV", "ARM"):
            if kind == "EV" and d["Id"] not in (10, 11):
                continue
            armed = d["Id"] == 10 if kind == "EV" else d["ArmState"] != 0
            first = armed if first is None else first
            continue
        if tlog:
            t = d["time_boot_ms"] * 1e-3 if "time_boot_ms" in d else d["time_usec"] * 1e-6
            if kind == "SERVO_OUTPUT_RAW":
                if d["port"] != 0:
                    continue
                values = tuple(d[f"servo{i}_raw"] for i in range(1, 5))
            elif kind == "ATTITUDE":
                values = (d["roll"], d["pitch"], d["yaw"])
            else:
                values = (d["xgyro"], d["ygyro"], d["zgyro"])
        else:
            if kind == "IMU" and d.get("I", 0) != 0:
                continue
            t = d["TimeUS"] * 1e-6 if "TimeUS" in d else d["TimeMS"] * 1e-3
            if kind == "RCOU":
                keys = [k for k in d if k != "TimeUS" and k != "TimeMS" and k.startswith("C")][:4]
                values = tuple(d[k] for k in keys)
            elif kind == "ATT":
                values = (d["Roll"], d["Pitch"], d["Yaw"])
            else:
                values = (d["GyrX"], d["GyrY"], d["GyrZ"])
        group = next(g for g, n in GROUPS.items() if kind in n)
        out.append((group, t, values, armed))
    before_first = None if first is None else not first
    return [(g, t, v, before_first if a is None else a) for g, t, v, a in out]


def timing(obs):
    # Intervals within runs: (dt, repeat, counts, run_break_before).
    iv = []
    broken = False
    for (t0, v0, a0), (t1, v1, a1) in zip(obs, obs[1:]):
        dt = t1 - t0
        if not 0.0 <= dt <= MAX_JUMP_S:
            broken = True
            continue
        iv.append((dt, dt > 0 and v0 == v1, a0 is not False and a1 is not False, broken))
        broken = False
    n = len(iv)

    def isolated(i):
        before = i > 0 and not iv[i][3] and iv[i - 1][1]
        after = i + 1 < n and not iv[i + 1][3] and iv[i + 1][1]
        return iv[i][1] and not before and not after

    kept = [i for i in range(n) if iv[i][2]]
    positive = sorted(iv[i][0] for i in kept if iv[i][0] > 0)
    if len(kept) < 20 or not positive:
        return None
    period = statistics.median(positive)
    within = [dt for dt in positive if dt <= 2 * period]
    jitter = statistics.pstdev(within)
    share = lambda k: 100.0 * k / len(kept)
    return (
        f"{len(kept):7d} intervals {len(positive) / sum(positive):6.2f} Hz  period {period * 1e3:.1f} ms  "
        f"jitter {jitter * 1e3:.2f} ms ({100 * jitter / period:.1f} %)  "
        f"drops {share(len(positive) - len(within)):.2f} %  duplicates {share(len(kept) - len(positive)):.2f} %  "
        f"repeats {share(sum(1 for i in kept if iv[i][1])):.2f} % (isolated {share(sum(1 for i in kept if isolated(i))):.2f} %)"
    )


def main():
    for path in sys.argv[1:]:
        print(f"== {path}")
        obs = arrivals(path)
        for group in GROUPS:
            figures = timing([(t, v, a) for g, t, v, a in obs if g == group])
            print(f"  {group:<9}", figures or "too few intervals")


if __name__ == "__main__":
    main()
