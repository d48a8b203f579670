#!/usr/bin/env python3
"""MAVLink 2 signing against `uavdiag run`, with pymavlink's signing (not ours).

Over UDP on 127.0.0.1 (the daemon listens with udpin on --port) it plays:

- a stock vehicle (system --sysid, component 1) that does not sign: its
  HEARTBEAT must still be read (the daemon's accept_unsigned_telemetry);
- a ground station (system 255, component 190) with the key (--key-hex),
  signing with pymavlink (link id 1), that asks for ONBOARD_COMPUTER_STATUS
  (MAV_CMD_REQUEST_MESSAGE) and must be answered;
- the same ground station without signing: must not be answered;
- a replay: the bytes of the first signed request, sent again: must not be
  answered;
- a stranger signing with another key: must not be answered;
- the signed ground station again, whose answer carries the daemon's own
  counters of what it refused (st_rf_*).

Every byte the daemon sends is parsed by pymavlink with the key and no
unsigned message allowed (an unsigned or badly signed one is an error), so
the daemon's signatures are checked too. Prints a JSON summary as the last
line of stdout; exit status 0 when everything held, else 1 with the failures
on stderr. Every wait is bounded.
"""

import argparse
import json
import socket
import struct
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

GCS = (255, 190)
EPOCH_2015 = 1420070400
REQUEST_MESSAGE = 512
ONBOARD_COMPUTER_STATUS_ID = 390


def now_timestamp():
    return int((time.time() - EPOCH_2015) * 100_000)


class Writer:
    """pymavlink writes frames here; the last one is kept (to replay it)."""

    def __init__(self, sock, dest):
        self.sock, self.dest, self.last = sock, dest, b""

    def write(self, buf):
        self.last = bytes(buf)
        self.sock.sendto(buf, self.dest)


def signed(mav, key, link_id):
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = now_timestamp()
    return mav


class Peer:
    def __init__(self, args):
        self.args = args
        self.key = bytes.fromhex(args.key_hex)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.writer = Writer(self.sock, ("127.0.0.1", args.port))
        self.vehicle = mavlink2.MAVLink(self.writer, srcSystem=args.sysid, srcComponent=1)
        self.gcs = signed(mavlink2.MAVLink(self.writer, *GCS), self.key, 1)
        self.plain = mavlink2.MAVLink(self.writer, *GCS)
        self.stranger = signed(mavlink2.MAVLink(self.writer, *GCS), bytes(range(32, 64)), 2)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = False
        self.parser.signing.secret_key = self.key
        self.parser.signing.allow_unsigned_callback = lambda mav, msg_id: False
        self.errors = []
        self.received = []  # (monotonic time, message)
        self.link_ids = set()
        self.max_timestamp = 0
        self.next_heartbeat = 0.0

    def fail(self, what):
        self.errors.append(what)

    def heartbeat_if_due(self):
        now = time.monotonic()
        if now >= self.next_heartbeat:
            self.vehicle.heartbeat_send(
                mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mavlink2.MAV_STATE_STANDBY)
            self.next_heartbeat = now + 0.25

    def pump(self, until, stop=None):
        """Reads what the daemon sends until `until` or until stop(msg) holds."""
        while True:
            self.heartbeat_if_due()
            left = until - time.monotonic()
            if left <= 0:
                return False
            self.sock.settimeout(min(max(left, 0.001), 0.1))
            try:
                data, _ = self.sock.recvfrom(65536)
            except socket.timeout:
                continue
            for b in data:
                try:
                    m = self.parser.parse_char(bytes([b]))
                except mavlink2.MAVError as e:
                    self.fail(f"pymavlink refuses what uavdiag sent: {e}")
                    continue
                if m is None:
                    continue
                buf = m.get_msgbuf()
                if not m.get_signed():
                    self.fail(f"{m.get_type()} from uavdiag is not signed")
                else:
                    self.link_ids.add(m.get_link_id())
                    lo, hi = struct.unpack("<IH", bytes(buf[-12:-6]))
                    self.max_timestamp = max(self.max_timestamp, lo + (hi << 32))
                self.received.append((time.monotonic(), m))
                if stop is not None and stop(m):
                    return True

    def request(self, mav):
        mav.command_long_send(self.args.sysid, self.args.compid, REQUEST_MESSAGE, 0,
                              ONBOARD_COMPUTER_STATUS_ID, 0, 0, 0, 0, 0, 0)
        return self.writer.last

    def answered(self, wait_s):
        """Whether a COMMAND_ACK for REQUEST_MESSAGE arrives within wait_s."""
        return self.pump(time.monotonic() + wait_s,
                         lambda m: m.get_type() == "COMMAND_ACK" and m.command == REQUEST_MESSAGE)

    def burst(self, wait_s):
        """The NAMED_VALUE_INTs of a reply burst (up to st_uptime)."""
        start = len(self.received)
        self.pump(time.monotonic() + wait_s,
                  lambda m: m.get_type() == "NAMED_VALUE_INT" and m.name == "st_uptime")
        return {m.name: m.value for _, m in self.received[start:] if m.get_type() == "NAMED_VALUE_INT"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--key-hex", required=True)
    ap.add_argument("--sysid", type=int, default=42)
    ap.add_argument("--compid", type=int, default=191)
    ap.add_argument("--link-id", type=int, required=True, help="the daemon's link id")
    ap.add_argument("--quiet-s", type=float, default=1.5, help="how long a refusal is waited for")
    args = ap.parse_args()
    p = Peer(args)
    s = {}

    # The vehicle's unsigned HEARTBEATs make the daemon learn its system id;
    # it then speaks (signed) to us.
    s["daemon_heard"] = p.pump(time.monotonic() + 15,
                               lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == args.sysid)
    if not s["daemon_heard"]:
        p.fail("no HEARTBEAT from uavdiag within 15 s")

    first = p.request(p.gcs)
    s["signed_answered"] = p.answered(3.0)
    p.burst(2.0)
    p.request(p.plain)
    s["unsigned_answered"] = p.answered(args.quiet_s)
    p.writer.write(first)
    s["replay_answered"] = p.answered(args.quiet_s)
    p.request(p.stranger)
    s["bad_signature_answered"] = p.answered(args.quiet_s)
    p.request(p.gcs)
    s["signed_again_answered"] = p.answered(3.0)
    s["counters"] = p.burst(3.0)

    s["statustexts"] = [m.text for _, m in p.received if m.get_type() == "STATUSTEXT"]
    s["daemon_messages"] = len(p.received)
    s["daemon_link_ids"] = sorted(p.link_ids)
    s["max_daemon_timestamp"] = p.max_timestamp
    s["errors"] = p.errors

    want = {"signed_answered": True, "unsigned_answered": False, "replay_answered": False,
            "bad_signature_answered": False, "signed_again_answered": True}
    for k, v in want.items():
        if s[k] != v:
            p.fail(f"{k} is {s[k]}, expected {v}")
    if s["daemon_link_ids"] != [args.link_id]:
        p.fail(f"uavdiag signed with link ids {s['daemon_link_ids']}, expected [{args.link_id}]")
    for e in p.errors:
        print(e, file=sys.stderr)
    print(json.dumps(s))
    return 1 if p.errors else 0


if __name__ == "__main__":
    sys.exit(main())
