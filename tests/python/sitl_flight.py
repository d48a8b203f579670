#!/usr/bin/env python3
"""Flies ArduPilot Copter SITL through a short flight with one sensor fault,
as a ground station (system 255, component 190) written with pymavlink.

It connects to SITL's SERIAL0 (--connect, e.g. tcp:127.0.0.1:5760), waits
for the EKF and a 3D GPS fix, switches to GUIDED, arms, takes off, hovers,
then flies a square with SET_POSITION_TARGET_LOCAL_NED. It sets one SIM_
parameter (--fault NAME=VALUE, e.g. SIM_GYR1_BIAS_X=0.2) --fault-after
vehicle seconds after the watched component first diagnoses (diag_state
healthy or fault: a loaded machine can stretch its warm-up), or
--fault-latest seconds after arming at the latest; flies on for --fly-after
vehicle seconds and lands (LAND mode, waits for the disarm).

On the same connection it records what reaches a ground station: the
autopilot's STATUSTEXTs, and every message of the companion component
--watch-component (uavdiag: 191), which ArduPilot routes here from the link
uavdiag is on.

Stdout is JSON lines, one event each, all with the vehicle time
`time_boot_ms` (the latest the autopilot sent before the event):
  connected, ekf_gps_ready, guided, armed, takeoff_done, fault_set
  (name, value), autopilot_statustext (text, severity), watched_statustext,
  watched_state (system_status of its HEARTBEAT, on change),
  watched_named (diag_state/diag_cls/diag_var on change, with the message's
  own time_boot_ms), landed, and last `summary` (message counts, wall
  seconds, ok, errors). Exit status 0 when the flight went through, 1 when
  a step failed or timed out (errors say which). Every wait is bounded
  (--timeout, wall seconds, for the whole run).
"""

import argparse
import json
import sys
import time
from collections import Counter

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

AUTOPILOT = 1
GUIDED, LAND = 4, 9
# EKF_STATUS_REPORT flags needed before arming: attitude, horizontal and
# vertical velocity, absolute horizontal position, absolute altitude.
EKF_NEEDED = 0x01 | 0x02 | 0x04 | 0x08 | 0x10
# Streams this script needs on its own link (message id, interval us, vehicle time).
STREAMS = [
    (mav.MAVLINK_MSG_ID_ATTITUDE, 100_000),
    (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 200_000),
    (mav.MAVLINK_MSG_ID_GPS_RAW_INT, 500_000),
    (mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 500_000),
]
NAMED_TRACKED = ("diag_state", "diag_cls", "diag_var")


class Failed(Exception):
    pass


class Flight:
    def __init__(self, args):
        self.args = args
        self.deadline = time.monotonic() + args.timeout
        self.started = time.monotonic()
        self.now_ms = 0  # latest vehicle time_boot_ms from the autopilot
        self.armed = False
        self.mode = None
        self.rel_alt_m = 0.0
        self.gps_fix = 0
        self.ekf_flags = 0
        self.counts = Counter()  # autopilot message types
        self.watched = Counter()  # watched component's message types
        self.watched_status = None
        self.named = {}
        self.diagnosing_ms = None  # vehicle time the watched component first diagnosed
        self.param_echo = {}
        self.acks = {}
        self.conn = self.connect()

    def emit(self, event, **fields):
        fields = {"event": event, "time_boot_ms": self.now_ms, **fields}
        print(json.dumps(fields), flush=True)

    def left(self):
        return self.deadline - time.monotonic()

    def connect(self):
        last = None
        while self.left() > 0:
            try:
                return mavutil.mavlink_connection(
                    self.args.connect, source_system=255, source_component=190,
                    dialect="ardupilotmega", autoreconnect=False)
            except OSError as e:  # SITL not listening yet
                last = e
                time.sleep(0.2)
        raise Failed(f"cannot connect to {self.args.connect}: {last}")

    # -- receiving -----------------------------------------------------------

    def pump(self, wall_s):
        """Reads and books messages for at most wall_s seconds."""
        end = min(time.monotonic() + wall_s, self.deadline)
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.2))
            if m is not None:
                self.book(m)

    def book(self, m):
        t = m.get_type()
        if t == "BAD_DATA":
            return
        src, comp = m.get_srcSystem(), m.get_srcComponent()
        if comp == self.args.watch_component:
            self.book_watched(t, m)
            return
        if comp != AUTOPILOT:
            return
        self.counts[t] += 1
        tb = getattr(m, "time_boot_ms", None)
        if tb is not None and t != "NAMED_VALUE_INT" and t != "NAMED_VALUE_FLOAT":
            self.now_ms = max(self.now_ms, tb)
        if t == "HEARTBEAT":
            self.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = m.custom_mode
        elif t == "GLOBAL_POSITION_INT":
            self.rel_alt_m = m.relative_alt / 1000.0
        elif t == "GPS_RAW_INT":
            self.gps_fix = m.fix_type
        elif t == "EKF_STATUS_REPORT":
            self.ekf_flags = m.flags
        elif t == "STATUSTEXT":
            self.emit("autopilot_statustext", text=m.text, severity=m.severity)
        elif t == "PARAM_VALUE":
            self.param_echo[m.param_id] = m.param_value
        elif t == "COMMAND_ACK":
            self.acks[m.command] = m.result

    def book_watched(self, t, m):
        self.watched[t] += 1
        if t == "HEARTBEAT":
            if m.system_status != self.watched_status:
                self.watched_status = m.system_status
                self.emit("watched_state", system_status=m.system_status)
        elif t == "STATUSTEXT":
            self.emit("watched_statustext", text=m.text, severity=m.severity)
        elif t == "NAMED_VALUE_INT" and m.name in NAMED_TRACKED:
            if m.name == "diag_state" and m.value in (1, 2) and self.diagnosing_ms is None:
                self.diagnosing_ms = m.time_boot_ms
            if self.named.get(m.name) != m.value:
                self.named[m.name] = m.value
                self.emit("watched_named", name=m.name, value=m.value,
                          msg_time_boot_ms=m.time_boot_ms)

    def wait(self, what, cond, wall_s):
        end = min(time.monotonic() + wall_s, self.deadline)
        while not cond():
            if time.monotonic() >= end:
                raise Failed(f"timed out waiting for {what} (vehicle time {self.now_ms} ms)")
            self.pump(0.1)

    def fly_for(self, vehicle_s):
        """Pumps until vehicle_s seconds of vehicle time have passed."""
        until = self.now_ms + vehicle_s * 1000
        self.wait(f"{vehicle_s} s of vehicle time", lambda: self.now_ms >= until,
                  wall_s=vehicle_s * 3 + 30)

    # -- commanding ----------------------------------------------------------

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.acks.pop(cmd, None)
        self.conn.mav.command_long_send(self.args.sysid, AUTOPILOT, cmd, 0, *p)

    def command_acked(self, what, cmd, *params, wall_s=20):
        """Sends until ACCEPTED (refusals are retried: prearm checks pass late)."""
        end = time.monotonic() + wall_s
        last = None
        while time.monotonic() < end:
            self.command(cmd, *params)
            t_send = time.monotonic()
            while time.monotonic() - t_send < 1.5 and cmd not in self.acks:
                self.pump(0.1)
            last = self.acks.get(cmd)
            if last == mav.MAV_RESULT_ACCEPTED:
                return
            self.pump(0.5)
        raise Failed(f"{what}: not accepted (last result {last})")

    def set_mode(self, mode):
        self.command_acked(f"mode {mode}", mav.MAV_CMD_DO_SET_MODE,
                           mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        self.wait(f"mode {mode}", lambda: self.mode == mode, wall_s=10)

    def goto(self, north, east, up):
        mask = 0b0000_1111_1111_1000  # position only
        self.conn.mav.set_position_target_local_ned_send(
            0, self.args.sysid, AUTOPILOT, mav.MAV_FRAME_LOCAL_NED, mask,
            north, east, -up, 0, 0, 0, 0, 0, 0, 0, 0)

    def set_param(self, name, value):
        """PARAM_SET until the autopilot echoes the value; returns the vehicle
        time of the last message before the echo (the set took effect by then
        or within one stream interval after)."""
        end = time.monotonic() + 10
        while time.monotonic() < end:
            self.param_echo.pop(name, None)
            before = self.now_ms
            self.conn.mav.param_set_send(self.args.sysid, AUTOPILOT, name.encode(), value,
                                         mav.MAV_PARAM_TYPE_REAL32)
            t_send = time.monotonic()
            while time.monotonic() - t_send < 1.0 and name not in self.param_echo:
                self.pump(0.05)
            got = self.param_echo.get(name)
            if got is not None and abs(got - value) <= 1e-6 * max(1.0, abs(value)):
                return before
        raise Failed(f"PARAM_SET {name}={value}: no matching PARAM_VALUE")

    def fault_due_ms(self, armed_ms):
        latest = armed_ms + self.args.fault_latest * 1000
        if self.diagnosing_ms is None:
            return latest
        return min(latest, self.diagnosing_ms + self.args.fault_after * 1000)

    # -- the flight ----------------------------------------------------------

    def run(self):
        a = self.args
        self.wait("the autopilot's HEARTBEAT", lambda: self.counts["HEARTBEAT"] > 0, wall_s=30)
        self.emit("connected")
        for msg_id, interval_us in STREAMS:
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
            self.pump(0.1)
        self.wait("EKF and 3D GPS", lambda: self.gps_fix >= 3
                  and self.ekf_flags & EKF_NEEDED == EKF_NEEDED, wall_s=90)
        self.emit("ekf_gps_ready", gps_fix=self.gps_fix, ekf_flags=self.ekf_flags)
        self.set_mode(GUIDED)
        self.emit("guided")
        self.command_acked("arm", mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, wall_s=60)
        self.wait("armed", lambda: self.armed, wall_s=10)
        armed_ms = self.now_ms
        self.emit("armed")
        self.command_acked("takeoff", mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, a.alt, wall_s=10)
        self.wait("takeoff altitude", lambda: self.rel_alt_m >= 0.9 * a.alt, wall_s=60)
        self.emit("takeoff_done", rel_alt_m=round(self.rel_alt_m, 2))
        self.fly_for(2.0)
        square = [(a.side, 0), (a.side, a.side), (0, a.side), (0, 0)]
        leg = 0
        fault_ms = None
        while True:
            north, east = square[leg % len(square)]
            self.goto(north, east, a.alt)
            leg += 1
            leg_end = self.now_ms + a.leg * 1000
            while self.now_ms < leg_end:
                if fault_ms is None and self.now_ms >= self.fault_due_ms(armed_ms):
                    name, value = a.fault
                    fault_ms = self.set_param(name, value)
                    self.emit("fault_set", name=name, value=value, set_ms=fault_ms)
                if fault_ms is not None and self.now_ms >= fault_ms + a.fly_after * 1000:
                    break
                self.pump(0.1)
                if self.left() <= 0:
                    raise Failed("timed out flying the square")
            if fault_ms is not None and self.now_ms >= fault_ms + a.fly_after * 1000:
                break
        self.set_mode(LAND)
        self.wait("landed and disarmed", lambda: not self.armed, wall_s=90)
        self.emit("landed", rel_alt_m=round(self.rel_alt_m, 2))
        self.pump(a.linger)


def fault_arg(s):
    name, sep, value = s.partition("=")
    if not sep or not name.startswith("SIM_"):
        raise argparse.ArgumentTypeError(f"{s!r}: expected SIM_NAME=VALUE")
    return name, float(value)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--connect", required=True, help="pymavlink connection string to SERIAL0")
    p.add_argument("--sysid", type=int, default=1, help="the autopilot's system id")
    p.add_argument("--fault", type=fault_arg, required=True, help="SIM_NAME=VALUE")
    p.add_argument("--fault-after", type=float, default=20.0,
                   help="vehicle seconds from the first diagnosis to the fault")
    p.add_argument("--fault-latest", type=float, default=90.0,
                   help="vehicle seconds from arming to the fault at the latest")
    p.add_argument("--fly-after", type=float, default=20.0,
                   help="vehicle seconds flown after the fault before landing")
    p.add_argument("--alt", type=float, default=10.0, help="take-off altitude, m")
    p.add_argument("--side", type=float, default=20.0, help="side of the square flown, m")
    p.add_argument("--leg", type=float, default=6.0, help="vehicle seconds per leg")
    p.add_argument("--watch-component", type=int, default=191)
    p.add_argument("--linger", type=float, default=1.0,
                   help="wall seconds of listening after the landing")
    p.add_argument("--timeout", type=float, default=150.0, help="wall seconds for everything")
    args = p.parse_args()
    errors = []
    flight = None
    try:
        flight = Flight(args)
        flight.run()
    except Failed as e:
        errors.append(str(e))
    except Exception as e:  # a pymavlink or socket error: report it, do not hang
        errors.append(f"{type(e).__name__}: {e}")
    summary = {
        "event": "summary",
        "time_boot_ms": flight.now_ms if flight else 0,
        "wall_s": round(time.monotonic() - flight.started, 2) if flight else 0,
        "autopilot_counts": dict(flight.counts) if flight else {},
        "watched_counts": dict(flight.watched) if flight else {},
        "ok": not errors,
        "errors": errors,
    }
    print(json.dumps(summary), flush=True)
    sys.exit(0 if not errors else 1)


if __name__ == "__main__":
    main()
