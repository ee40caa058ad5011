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
                                [--frames N [--idle-timeout S]] [--version]

Bad arguments exit 2 with one line "pigstream_elbows: error: ..."; a server that cannot be
reached, an error answer, or (with --frames) a stream that ends first exit 1.
"""
import argparse
import json
import math
import os
import signal
import socket
import sys
import time

ELBOWS = ("LElbowAngles", "RElbowAngles")
PROGRAM = "pigstream_elbows"
VERSION = "0.1.0"  # the project's version (core/include/pigstream/core/version.hpp)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        """One line, exit 2, as every pigstream program."""
        print(f"{PROGRAM}: error: {message}", file=sys.stderr)
        sys.exit(2)


def parse_args(argv):
    p = _Parser(prog=PROGRAM, description="Print a pigstream server's elbow angles live.")
    p.add_argument("--version", action="version", version=f"{PROGRAM} {VERSION}")
    p.add_argument("--host", default="127.0.0.1", help="server address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=9872, help="subscriber TCP port (default 9872)")
    p.add_argument("--subject", action="append", default=[],
                   help="only this subject (repeatable; default: every subject)")
    p.add_argument("--rate", type=float, default=None,
                   help="at most this many frames per second per subject (the server's limit)")
    p.add_argument("--frames", type=int, default=None,
                   help="exit after printing this many frames")
    p.add_argument("--idle-timeout", type=float, default=10.0,
                   help="with --frames: exit 1 when no frame arrives for this many seconds "
                        "(default 10)")
    p.add_argument("--connect-timeout", type=float, default=5.0, help="seconds (default 5)")
    args = p.parse_args(argv)

    def in_range(name, value, lo, hi):
        if value is not None and not (math.isfinite(value) and lo <= value <= hi):
            p.error(f"--{name}: expected a number from {lo:g} to {hi:g}, got {value!r}")

    in_range("rate", args.rate, 0.001, 100000)
    in_range("frames", args.frames, 1, 10**12)
    in_range("idle-timeout", args.idle_timeout, 0.01, 86400)
    in_range("connect-timeout", args.connect_timeout, 0.01, 86400)
    in_range("port", args.port, 1, 65535)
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
    """Turns server messages into output lines; counts what it printed and skipped.

    The server applies the subscription (subjects, outputs, --rate) once it has read the
    subscribe message and answered "subscribed"; what arrives before that answer is a
    default subscription's stream (every subject, unthrottled) and is not printed.
    """

    def __init__(self, subjects=(), out=sys.stdout, err=sys.stderr):
        self.subjects = set(subjects)
        self.answered = False
        self.printed = 0
        self.skipped = 0
        self.dropped_total = 0
        self.out = out
        self.err = err

    def handle(self, msg):
        """Returns False when the server refused the subscription."""
        kind = msg.get("type")
        if kind in ("kinematics", "calibration") and (
                not self.answered
                or (self.subjects and msg.get("subject") not in self.subjects)):
            self.skipped += 1
            return True
        if kind == "kinematics":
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
            self.answered = True
            print("subscribed", file=self.err, flush=True)
        elif kind == "error":
            print(f"server error: {msg.get('error')}", file=self.err, flush=True)
            return False
        return True  # other types are skipped, as the protocol asks


def run(args):
    try:
        sock = socket.create_connection((args.host, args.port), timeout=args.connect_timeout)
    except OSError as e:
        print(f"{PROGRAM}: error: cannot connect to {args.host}:{args.port}: {e.strerror or e}",
              file=sys.stderr)
        return 1
    # With --frames, a stream that ends first must not leave us waiting forever.
    sock.settimeout(args.idle_timeout if args.frames else None)
    printer = Printer(args.subject)
    last_frame = time.monotonic()
    with sock, sock.makefile("rb") as stream:
        sock.sendall((json.dumps(subscribe_message(args)) + "\n").encode())
        while True:
            try:
                raw = stream.readline()
            except socket.timeout:
                raw = None  # nothing at all for idle_timeout seconds
            if raw == b"":
                break
            if raw is None or (args.frames and time.monotonic() - last_frame >= args.idle_timeout):
                print(f"{PROGRAM}: error: no frame for {args.idle_timeout:g} s; the stream "
                      f"ended after {printer.printed} of {args.frames} frames", file=sys.stderr)
                return 1
            try:
                msg = json.loads(raw)
            except ValueError:
                print(f"{PROGRAM}: skipped an unreadable line ({len(raw)} bytes)",
                      file=sys.stderr)
                continue
            if not isinstance(msg, dict):
                continue
            printed = printer.printed
            if not printer.handle(msg):
                return 1
            if printer.printed > printed:
                last_frame = time.monotonic()
            if args.frames and printer.printed >= args.frames:
                return 0
    print(f"{PROGRAM}: the server closed the connection", file=sys.stderr)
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
