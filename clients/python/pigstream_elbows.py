#!/usr/bin/env python3
"""Prints the elbow angles streamed by a pigstream server, live.

A minimal subscriber using only the Python standard library: it connects to the server's
TCP subscriber port (9872 by default), sends a subscribe message asking for the elbow
angles only, and prints one line per kinematics frame on stdout:

    S01 frame=695 time=5.7917 LElbow=23.41 RElbow=45.12

(flexion in degrees, Nexus's ElbowAngles x; "null" when the server could not compute it
this frame). Calibration, drop and error messages are reported on stderr. Ctrl-C (or
SIGTERM) stops it cleanly with exit status 0.

    python3 pigstream_elbows.py [--host H] [--port P] [--subject NAME]... [--rate HZ]
                                [--frames N]
"""
import argparse
import json
import os
import signal
import socket
import sys
import time

ELBOWS = ("LElbowAngles", "RElbowAngles")


def parse_args(argv):
    p = argparse.ArgumentParser(description="Print a pigstream server's elbow angles live.")
    p.add_argument("--host", default="127.0.0.1", help="server address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=9872, help="subscriber TCP port (default 9872)")
    p.add_argument("--subject", action="append", default=[],
                   help="only this subject (repeatable; default: every subject)")
    p.add_argument("--rate", type=float, default=None,
                   help="print at most this many frames per second per subject")
    p.add_argument("--frames", type=int, default=None,
                   help="exit after printing this many frames")
    p.add_argument("--connect-timeout", type=float, default=5.0, help="seconds (default 5)")
    args = p.parse_args(argv)
    if args.rate is not None and not args.rate > 0:
        p.error("--rate must be a positive number of frames per second")
    if args.frames is not None and args.frames < 1:
        p.error("--frames must be at least 1")
    if not 0 < args.port < 65536:
        p.error("--port must be 1..65535")
    return args


def subscribe_message(args):
    msg = {"type": "subscribe", "parts": ["angles"], "outputs": list(ELBOWS)}
    if args.subject:
        msg["subjects"] = args.subject
    if args.rate:
        msg["max_rate_hz"] = args.rate
    return msg


def flexion(angles, name):
    """The x component of an angle output, or None when it is null or malformed."""
    v = angles.get(name) if isinstance(angles, dict) else None
    if isinstance(v, list) and len(v) == 3 and isinstance(v[0], (int, float)) \
            and not isinstance(v[0], bool):
        return float(v[0])
    return None


def format_frame(msg):
    angles = msg.get("angles") or {}
    values = []
    for name in ELBOWS:
        x = flexion(angles, name)
        values.append(f"{name[:-6]}={'null' if x is None else f'{x:.2f}'}")
    time_text = f" time={msg['time']:.4f}" if isinstance(msg.get("time"), (int, float)) else ""
    return f"{msg.get('subject', '?')} frame={msg.get('frame', '?')}{time_text} {' '.join(values)}"


class Printer:
    """Turns server messages into output lines; counts what it printed and skipped."""

    def __init__(self, rate=None, subjects=(), out=sys.stdout, err=sys.stderr):
        self.min_interval = 1.0 / rate if rate else 0.0
        # Also filtered here: frames may arrive before the server has read the subscribe.
        self.subjects = set(subjects)
        self.last_print = {}
        self.printed = 0
        self.decimated = 0
        self.dropped_total = 0
        self.out = out
        self.err = err

    def handle(self, msg, now):
        """Returns False when the server refused the subscription."""
        kind = msg.get("type")
        if self.subjects and kind in ("kinematics", "calibration") \
                and msg.get("subject") not in self.subjects:
            return True
        if kind == "kinematics":
            subject = msg.get("subject")
            if now - self.last_print.get(subject, -1e18) < self.min_interval:
                self.decimated += 1
                return True
            self.last_print[subject] = now
            print(format_frame(msg), file=self.out, flush=True)
            self.printed += 1
        elif kind == "calibration":
            print(f"calibration: {msg.get('subject')} progression={json.dumps(msg.get('progression'))} "
                  f"head_offset_rad={json.dumps(msg.get('head_offset_rad'))}", file=self.err,
                  flush=True)
        elif kind == "dropped":
            self.dropped_total = msg.get("total", self.dropped_total)
            print(f"dropped: the server skipped {msg.get('count')} frames for us "
                  f"({msg.get('total')} in all)", file=self.err, flush=True)
        elif kind == "subscribed":
            print("subscribed", file=self.err, flush=True)
        elif kind == "error":
            print(f"server error: {msg.get('error')}", file=self.err, flush=True)
            return False
        return True  # other types are skipped, as the protocol asks


def run(args):
    try:
        sock = socket.create_connection((args.host, args.port), timeout=args.connect_timeout)
    except OSError as e:
        print(f"pigstream_elbows: cannot connect to {args.host}:{args.port}: {e.strerror or e}",
              file=sys.stderr)
        return 1
    sock.settimeout(None)
    printer = Printer(args.rate, args.subject)
    with sock, sock.makefile("rb") as stream:
        sock.sendall((json.dumps(subscribe_message(args)) + "\n").encode())
        for raw in stream:
            try:
                msg = json.loads(raw)
            except ValueError:
                print(f"pigstream_elbows: skipped an unreadable line ({len(raw)} bytes)",
                      file=sys.stderr)
                continue
            if not isinstance(msg, dict):
                continue
            if not printer.handle(msg, time.monotonic()):
                return 1
            if args.frames and printer.printed >= args.frames:
                return 0
    print("pigstream_elbows: the server closed the connection", file=sys.stderr)
    return 0 if args.frames is None else 1


def _terminate(_signum, _frame):
    raise KeyboardInterrupt  # SIGTERM stops it like Ctrl-C does


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return run(args)
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:  # stdout closed early (piped into head, say): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
