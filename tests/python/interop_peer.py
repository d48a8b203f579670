#!/usr/bin/env python3
"""A MAVLink peer written with pymavlink (not by us) for `uavdiag run`.

It listens on TCP 127.0.0.1 (port 0: the kernel picks one, printed as
"PORT <n>" on the first line of stdout) for the daemon's `tcpout` link, and
on that one connection plays two parties:

- the vehicle (system --sysid, component 1): HEARTBEAT (armed), ATTITUDE,
  RAW_IMU and SERVO_OUTPUT_RAW of a hover, on its own boot clock, paced at
  --speed x real time; it answers the daemon's SET_MESSAGE_INTERVAL requests
  with COMMAND_ACK like an autopilot;
- a ground station (system 255, component 190): COMMAND_LONG
  MAV_CMD_REQUEST_MESSAGE for ONBOARD_COMPUTER_STATUS and HEARTBEAT
  addressed to the daemon, one for a message it does not serve and a
  command it does not support.

Every byte the daemon sends goes through pymavlink's strict parser (a bad
CRC, a bad length or an unknown message id is an error), and every message
is checked: MAVLink 2, the expected system/component ids, consecutive
sequence numbers, and the fields each kind must carry. Then the answers to
the ground station's requests and the diagnosis (--expect-fault) are
checked. Exit status 0 and a JSON summary on the last line of stdout when
all holds; otherwise the failures on stderr and exit status 1. Every wait is
bounded (--timeout for the whole run).
"""

import argparse
import json
import math
import signal
import socket
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

GCS = (255, 190)
AUTOPILOT_COMPONENT = 1
ONBOARD_COMPUTER_STATUS_ID = 390
PREFIX = "uavdiag: "
NAMED_INTS = {
    "diag_state", "diag_cls", "diag_var", "st_state", "st_fill", "st_len",
    "st_imu", "st_corrupt", "st_lost", "st_foreign", "st_nan", "st_gaps", "st_clkrst",
    "st_reconn", "st_dropped", "st_infer", "st_skipped", "st_inf_err", "st_signing",
    "st_sig_ok", "st_uns_ok", "st_rf_uns", "st_rf_bad", "st_rf_rep", "st_rf_cmd", "st_uptime",
}
NAMED_FLOATS = {
    "diag_conf", "diag_fill", "st_inf_ms", "st_inf_med", "st_inf_p99",
    "st_hz_att", "st_hz_imu", "st_hz_pwm",
}
# The daemon asks for ATTITUDE, SERVO_OUTPUT_RAW and RAW_IMU (the default IMU).
STREAMS = {30, 36, 27}


class Writer:
    """A file-like object that pymavlink's MAVLink.send writes frames to."""

    def __init__(self, sock):
        self.sock = sock

    def write(self, buf):
        self.sock.sendall(buf)


class Peer:
    def __init__(self, args, conn):
        self.args = args
        self.conn = conn
        self.writer = Writer(conn)
        self.vehicle = mavlink2.MAVLink(self.writer, srcSystem=args.sysid, srcComponent=AUTOPILOT_COMPONENT)
        self.gcs = mavlink2.MAVLink(self.writer, srcSystem=GCS[0], srcComponent=GCS[1])
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = False  # strict: CRC and length errors raise
        self.received = []  # (wall time, message)
        self.errors = []
        self.last_seq = None
        self.bytes = 0
        self.requests = []  # (wall time, label)
        self.set_interval = {}

    def fail(self, what):
        self.errors.append(what)

    # --- receiving ---------------------------------------------------------

    def pump(self, until):
        """Reads and checks everything the daemon sends until wall time `until`."""
        while True:
            left = until - time.monotonic()
            if left <= 0:
                return
            self.conn.settimeout(max(left, 0.001))
            try:
                data = self.conn.recv(65536)
            except socket.timeout:
                return
            if not data:
                self.fail("the daemon closed the connection")
                return
            self.bytes += len(data)
            try:
                msgs = self.parser.parse_buffer(data) or []
            except mavlink2.MAVError as e:
                self.fail(f"pymavlink cannot parse what uavdiag sent: {e}")
                msgs = []
            now = time.monotonic()
            for m in msgs:
                self.check(m)
                self.received.append((now, m))

    def check(self, m):
        t = m.get_type()
        if isinstance(m, (mavlink2.MAVLink_unknown, mavlink2.MAVLink_bad_data)):
            self.fail(f"unparseable message: {m}")
            return
        buf = m.get_msgbuf()
        if buf[0] != mavlink2.PROTOCOL_MARKER_V2:
            self.fail(f"{t} is not MAVLink 2 (magic 0x{buf[0]:02x})")
        ids = (m.get_srcSystem(), m.get_srcComponent())
        if ids != (self.args.sysid, self.args.compid):
            self.fail(f"{t} comes from {ids}, expected {(self.args.sysid, self.args.compid)}")
        seq = m.get_seq()
        if self.last_seq is not None and seq != (self.last_seq + 1) % 256:
            self.fail(f"{t}: sequence {seq} after {self.last_seq} (a frame lost or garbled)")
        self.last_seq = seq
        check = getattr(self, "check_" + t.lower(), None)
        if check is None:
            self.fail(f"unexpected message from uavdiag: {m}")
        else:
            check(m)

    def check_heartbeat(self, m):
        if m.type != mavlink2.MAV_TYPE_ONBOARD_CONTROLLER:
            self.fail(f"HEARTBEAT type {m.type}, expected MAV_TYPE_ONBOARD_CONTROLLER")
        if m.autopilot != mavlink2.MAV_AUTOPILOT_INVALID:
            self.fail(f"HEARTBEAT autopilot {m.autopilot}, expected MAV_AUTOPILOT_INVALID")
        if m.system_status not in (mavlink2.MAV_STATE_STANDBY, mavlink2.MAV_STATE_ACTIVE, mavlink2.MAV_STATE_CRITICAL):
            self.fail(f"HEARTBEAT system_status {m.system_status}")
        if m.mavlink_version != 3:
            self.fail(f"HEARTBEAT mavlink_version {m.mavlink_version}")

    def check_statustext(self, m):
        text = m.text
        if not text.startswith(PREFIX):
            self.fail(f"STATUSTEXT without the prefix: {text!r}")
        if len(text.encode()) > 50 or any(ord(c) < 32 for c in text):
            self.fail(f"STATUSTEXT too long or with control characters: {text!r}")
        if m.severity > mavlink2.MAV_SEVERITY_DEBUG:
            self.fail(f"STATUSTEXT severity {m.severity}")

    def check_named_value_int(self, m):
        if m.name not in NAMED_INTS:
            self.fail(f"NAMED_VALUE_INT with an unknown name {m.name!r}")

    def check_named_value_float(self, m):
        if m.name not in NAMED_FLOATS:
            self.fail(f"NAMED_VALUE_FLOAT with an unknown name {m.name!r}")
        elif not math.isfinite(m.value):
            self.fail(f"NAMED_VALUE_FLOAT {m.name} = {m.value}")

    def check_command_long(self, m):
        # The daemon asking the vehicle for its streams: answer as an autopilot.
        target = (m.target_system, m.target_component)
        if target != (self.args.sysid, AUTOPILOT_COMPONENT):
            self.fail(f"COMMAND_LONG to {target}, expected the autopilot")
        if m.command != mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.fail(f"COMMAND_LONG command {m.command}, expected MAV_CMD_SET_MESSAGE_INTERVAL")
            return
        self.set_interval[int(m.param1)] = m.param2
        self.vehicle.command_ack_send(m.command, mavlink2.MAV_RESULT_ACCEPTED)

    def check_command_ack(self, m):
        if m.command not in (mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM):
            self.fail(f"COMMAND_ACK for a command nobody sent: {m.command}")

    def check_onboard_computer_status(self, m):
        if m.uptime == 0:
            self.fail("ONBOARD_COMPUTER_STATUS uptime 0")
        if m.ram_total in (0, 0xFFFFFFFF) or m.ram_usage > m.ram_total:
            self.fail(f"ONBOARD_COMPUTER_STATUS RAM {m.ram_usage} of {m.ram_total} MiB")
        if m.time_usec < 1_600_000_000 * 10**6:
            self.fail(f"ONBOARD_COMPUTER_STATUS time_usec {m.time_usec} is not Unix time")
        if not any(c <= 100 for c in m.cpu_cores):
            self.fail(f"ONBOARD_COMPUTER_STATUS cpu_cores {m.cpu_cores}: no core load")

    # --- sending -------------------------------------------------------------

    def send_tick(self, t):
        """The vehicle's messages at vehicle time t (s since its boot)."""
        v = self.vehicle
        ms = int(round(t * 1000))
        roll = 0.05 * math.sin(0.7 * t)
        pitch = 0.04 * math.sin(0.5 * t + 1.0)
        yaw = 0.1 * t
        p = 0.05 * 0.7 * math.cos(0.7 * t)
        q = 0.04 * 0.5 * math.cos(0.5 * t + 1.0)
        r = 0.1
        v.attitude_send(ms, roll, pitch, yaw, p, q, r)
        v.raw_imu_send(
            ms * 1000,
            int(-1000 * math.sin(pitch) + 20 * math.sin(3.1 * t)),
            int(1000 * math.sin(roll)),
            int(-1000 + 15 * math.sin(2.3 * t)),
            int(1000 * p), int(1000 * q), int(1000 * r),
            200, 10, 400,
        )
        pwm = [int(1500 + 30 * math.sin(1.3 * t + k)) for k in range(4)]
        v.servo_output_raw_send((ms * 1000) & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0)

    def send_heartbeat(self):
        self.vehicle.heartbeat_send(
            mavlink2.MAV_TYPE_QUADROTOR,
            mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            5,  # LOITER
            mavlink2.MAV_STATE_ACTIVE,
        )

    def request(self, label, command, param1):
        self.requests.append((time.monotonic(), label))
        self.gcs.command_long_send(self.args.sysid, self.args.compid, command, 0, param1, 0, 0, 0, 0, 0, 0)


def run(args, conn):
    peer = Peer(args, conn)
    dt = 1.0 / args.vehicle_hz
    requests = {
        args.request_at: ("onboard", mavlink2.MAV_CMD_REQUEST_MESSAGE, ONBOARD_COMPUTER_STATUS_ID),
        args.request_at + 2.0: ("heartbeat", mavlink2.MAV_CMD_REQUEST_MESSAGE, 0),
        args.request_at + 4.0: ("denied", mavlink2.MAV_CMD_REQUEST_MESSAGE, 33),
        args.request_at + 6.0: ("unsupported", mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1),
    }
    pending = sorted(requests.items())
    start = time.monotonic()
    n = int(args.duration / dt)
    t_boot = 5.0  # the vehicle booted a while before the link came up
    for i in range(n + 1):
        t = t_boot + i * dt
        if i % int(round(args.vehicle_hz)) == 0:
            peer.send_heartbeat()
        peer.send_tick(t)
        while pending and i * dt >= pending[0][0]:
            _, (label, cmd, p1) = pending.pop(0)
            peer.request(label, cmd, p1)
        peer.pump(start + (i + 1) * dt / args.speed)
    end_of_flight = time.monotonic()
    # The vehicle falls silent: the daemon must say its telemetry is stale.
    deadline = end_of_flight + args.stale_wait
    while time.monotonic() < deadline and not any(
        m.get_type() == "STATUSTEXT" and "stale" in m.text and w > end_of_flight for w, m in peer.received
    ):
        peer.pump(min(deadline, time.monotonic() + 0.1))
    return peer, start, end_of_flight


def after(peer, t0, t1=float("inf")):
    return [m for w, m in peer.received if t0 <= w < t1]


def judge(peer, args, start, end_of_flight):
    fail = peer.fail
    by_type = {}
    for _, m in peer.received:
        by_type[m.get_type()] = by_type.get(m.get_type(), 0) + 1
    wall = end_of_flight - start
    hb = by_type.get("HEARTBEAT", 0)
    # 1 Hz, plus one per HEARTBEAT request.
    if not (0.6 * wall - 1 <= hb <= 1.5 * wall + 3):
        fail(f"{hb} HEARTBEATs in {wall:.1f} s (expected about 1 Hz)")
    for mid in STREAMS:
        want = 1e6 / (2 * args.rate_hz)
        got = peer.set_interval.get(mid)
        if got != want:
            fail(f"SET_MESSAGE_INTERVAL for message {mid}: {got} us, expected {want}")

    # The ground station's requests, each answered before the next one.
    req = peer.requests + [(float("inf"), "end")]
    answers = {}
    for (t0, label), (t1, _) in zip(req, req[1:]):
        answers[label] = after(peer, t0, t1)

    def acks(msgs):
        return [(m.command, m.result) for m in msgs if m.get_type() == "COMMAND_ACK"]

    def types(msgs):
        return [m.get_type() for m in msgs]

    RM, ACC = mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAV_RESULT_ACCEPTED
    a = answers.get("onboard", [])
    if acks(a) != [(RM, ACC)]:
        fail(f"request for ONBOARD_COMPUTER_STATUS: ACKs {acks(a)}")
    if "ONBOARD_COMPUTER_STATUS" not in types(a):
        fail(f"request for ONBOARD_COMPUTER_STATUS: no answer ({types(a)})")
    texts = [m.text for m in a if m.get_type() == "STATUSTEXT"]
    if not any(args.expect_fault in t for t in texts):
        fail(f"request for ONBOARD_COMPUTER_STATUS: the diagnosis {args.expect_fault!r} not told ({texts})")
    if not any(m.get_type() == "NAMED_VALUE_INT" and m.name == "st_uptime" for m in a):
        fail("request for ONBOARD_COMPUTER_STATUS: no st_uptime")
    a = answers.get("heartbeat", [])
    if acks(a) != [(RM, ACC)] or "HEARTBEAT" not in types(a):
        fail(f"request for HEARTBEAT: {acks(a)} {types(a)}")
    a = answers.get("denied", [])
    if acks(a) != [(RM, mavlink2.MAV_RESULT_DENIED)] or "STATUSTEXT" in types(a):
        fail(f"request for message 33: ACKs {acks(a)}, then {types(a)}")
    a = answers.get("unsupported", [])
    if acks(a) != [(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_RESULT_UNSUPPORTED)]:
        fail(f"ARM_DISARM to uavdiag: ACKs {acks(a)}")

    # The diagnosis: raised once, CRITICAL, on every channel.
    all_msgs = [m for _, m in peer.received]
    raised = [m for m in all_msgs if m.get_type() == "STATUSTEXT" and m.text == PREFIX + args.expect_fault + " 100%"]
    if not raised:
        fail(f"no STATUSTEXT {PREFIX + args.expect_fault!r} 100%")
    elif raised[0].severity != mavlink2.MAV_SEVERITY_CRITICAL:
        fail(f"the fault's STATUSTEXT has severity {raised[0].severity}, expected CRITICAL")
    if not any(m.get_type() == "HEARTBEAT" and m.system_status == mavlink2.MAV_STATE_CRITICAL for m in all_msgs):
        fail("no HEARTBEAT with system_status CRITICAL")
    named = [(m.name, m.value) for m in all_msgs if m.get_type().startswith("NAMED_VALUE")]
    if ("diag_cls", args.expect_class) not in named:
        fail(f"no NAMED_VALUE_INT diag_cls = {args.expect_class}")
    if not any(n == "diag_conf" and v > 0.99 for n, v in named):
        fail("no NAMED_VALUE_FLOAT diag_conf > 0.99")
    stale = [m.text for w, m in peer.received if m.get_type() == "STATUSTEXT" and "stale" in m.text and w > end_of_flight]
    if not stale:
        fail("no STATUSTEXT saying the telemetry is stale after the vehicle fell silent")
    return {
        "received": len(peer.received),
        "bytes": peer.bytes,
        "by_type": by_type,
        "statustexts": [m.text for m in all_msgs if m.get_type() == "STATUSTEXT"],
        "set_message_interval": {str(k): v for k, v in peer.set_interval.items()},
        "wall_s": round(wall, 2),
        "errors": peer.errors,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sysid", type=int, default=42, help="the vehicle's system id (uavdiag's, learnt)")
    ap.add_argument("--compid", type=int, default=191, help="uavdiag's component id, as configured")
    ap.add_argument("--rate-hz", type=float, default=10.0, help="uavdiag's telemetry.rate_hz")
    ap.add_argument("--vehicle-hz", type=float, default=20.0, help="telemetry rate on the vehicle clock")
    ap.add_argument("--speed", type=float, default=4.0, help="vehicle time per wall time")
    ap.add_argument("--duration", type=float, default=24.0, help="flight length, vehicle seconds")
    ap.add_argument("--request-at", type=float, default=14.0, help="first ground-station request, vehicle s")
    ap.add_argument("--expect-fault", default="DRIFT c1", help="the STATUSTEXT body the model must raise")
    ap.add_argument("--expect-class", type=int, default=3, help="its class index (diag_cls)")
    ap.add_argument("--stale-wait", type=float, default=3.0, help="wall seconds to wait for STALE")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall seconds for the whole run")
    args = ap.parse_args()

    signal.signal(signal.SIGALRM, lambda *_: (print("interop_peer: timed out", file=sys.stderr), sys.exit(2)))
    signal.alarm(int(math.ceil(args.timeout)))

    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    print(f"PORT {server.getsockname()[1]}", flush=True)
    server.settimeout(20.0)
    try:
        conn, _ = server.accept()
    except socket.timeout:
        print("interop_peer: uavdiag did not connect within 20 s", file=sys.stderr)
        return 1
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    peer, start, end = run(args, conn)
    summary = judge(peer, args, start, end)
    conn.close()
    if peer.errors:
        for e in peer.errors[:40]:
            print("interop_peer: " + e, file=sys.stderr)
        print(json.dumps(summary), flush=True)
        return 1
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
