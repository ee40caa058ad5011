#!/usr/bin/env python3
"""A bridge and stopwatch for a pigstream site on NATS (docs/scaling.md, "Measured takeover").

Publishes one subject's marker frames to pigstream.<subject>.markers (NATS's text protocol,
Python's standard library only), finds which server serves the subject (GET /api/subjects
on every server), calibrates it there (the first frames as the static, a forced lock),
streams the trial at --rate, runs the holder's --kill command after --kill-after seconds,
and reports on stderr and as one JSON line on stdout when the other server's kinematics
came: `takeover_s` from the start of the kill command (an upper bound: it includes the
command's own latency, `kill_command_s`), `gap_s` from the killed server's last frame (a
lower bound); how many frames were lost, and who serves the subject afterwards in which
state. Used by docker/site_check.sh (the compose site) and natively with two
pigstream-server processes (the command in docs/scaling.md).

  site_probe.py --nats 127.0.0.1:4222 --markers FILE.jsonl --subject S \
      --server A=http://127.0.0.1:9973 --server B=http://127.0.0.1:10073 \
      --kill A='docker kill site-a' --kill B='docker kill site-b'

FILE.jsonl: marker lines (`pigstream-record --parts markers` of `pigstream-replay
--synthetic`): the static, then the trial, whose frame numbers start again (other lines are
skipped). Frames are renumbered 1, 2, ... as published; the trial loops.
Exit status: 0 when the subject was taken over by another server and served calibrated.
"""

import argparse
import json
import socket
import subprocess
import sys
import threading
import time
import urllib.request


def log(*args):
    print("site_probe:", *args, file=sys.stderr, flush=True)


def token(name):
    """protocol/nats_subjects.hpp's escaping: bytes outside [A-Za-z0-9-] as _XX."""
    out = []
    for b in name.encode():
        c = chr(b)
        out.append(c if c.isascii() and (c.isalnum() or c == "-") else "_%02X" % b)
    return "".join(out)


class Nats:
    """One NATS connection: PUB, and the MSGs of one SUB kept with their arrival times."""

    def __init__(self, hostport, subscribe):
        host, port = hostport.rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=10)
        self.file = self.sock.makefile("rb")
        self.lock = threading.Lock()
        self.msgs = []  # (arrival, subject, payload)
        info = self.file.readline()
        if not info.startswith(b"INFO"):
            raise RuntimeError("not a NATS server: %r" % info[:80])
        self._send(b'CONNECT {"verbose":false,"pedantic":false,"name":"site_probe"}\r\n')
        self._send(b"SUB %s 1\r\n" % subscribe.encode())
        self._send(b"PING\r\n")
        self.sock.settimeout(None)
        threading.Thread(target=self._read, daemon=True).start()

    def _send(self, data):
        with self.lock:
            self.sock.sendall(data)

    def publish(self, subject, payload):
        self._send(b"PUB %s %d\r\n%s\r\n" % (subject.encode(), len(payload), payload))

    def _read(self):
        while True:
            line = self.file.readline()
            if not line:
                return
            if line.startswith(b"PING"):
                self._send(b"PONG\r\n")
            elif line.startswith(b"MSG"):
                parts = line.split()
                payload = self.file.read(int(parts[-1]) + 2)[:-2]
                with self.lock:
                    self.msgs.append((time.monotonic(), parts[1].decode(), payload))
            elif line.startswith(b"-ERR"):
                log("NATS:", line.decode().strip())

    def messages(self):
        with self.lock:
            return list(self.msgs)


def http(base, method="GET", path="/", body=None):
    req = urllib.request.Request(base + path, method=method,
                                 data=None if body is None else body.encode())
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read() or b"null")


def holder_of(servers, subject):
    """{server id given: (holder it lists, state)} from every server's GET /api/subjects."""
    seen = {}
    for sid, base in servers.items():
        try:
            for s in http(base, path="/api/subjects")["subjects"]:
                if s["name"] == subject:
                    seen[sid] = (s.get("server", ""), s["state"])
        except OSError:
            seen[sid] = ("(unreachable)", "")
    return seen


def wait_for(pred, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise SystemExit("site_probe: timed out waiting for " + what)


def load_frames(path):
    frames = []
    for line in open(path, encoding="utf-8"):
        try:
            j = json.loads(line)
        except ValueError:
            continue
        if j.get("type") == "markers":
            frames.append(j)
    split = next((i for i in range(1, len(frames)) if frames[i]["frame"] <= frames[i - 1]["frame"]),
                 None)
    if split is None:
        raise SystemExit("site_probe: %s: no static then trial (frame numbers never restart)" % path)
    return frames[:split], frames[split:]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nats", required=True, help="HOST:PORT")
    ap.add_argument("--markers", required=True)
    ap.add_argument("--subject", default="SITE1")
    ap.add_argument("--server", action="append", required=True, help="ID=http://HOST:PORT")
    ap.add_argument("--kill", action="append", default=[], help="ID=shell command")
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--kill-after", type=float, default=3.0, help="seconds of trial before the kill")
    ap.add_argument("--run", type=float, default=12.0, help="seconds of trial after the kill")
    a = ap.parse_args()
    servers = dict(s.split("=", 1) for s in a.server)
    kills = dict(k.split("=", 1) for k in a.kill)
    static, trial = load_frames(a.markers)
    tok = token(a.subject)
    nats = Nats(a.nats, "pigstream.%s.kinematics" % tok)
    number = [0]

    def publish(frame):
        number[0] += 1
        frame = dict(frame, subject=a.subject, frame=number[0], time=number[0] / a.rate)
        nats.publish("pigstream.%s.markers" % tok, json.dumps(frame, separators=(",", ":")).encode())
        return number[0]

    # The first frame makes the servers claim the subject: all must name the same holder.
    publish(static[0])
    holder = wait_for(lambda: (lambda seen: len(seen) == len(servers) and
                               len({h for h, _ in seen.values()}) == 1 and
                               next(iter(seen.values()))[0])(holder_of(servers, a.subject)),
                      20, "every server to list one holder of " + a.subject)
    log("holder of %s: %s (listed by %s)" % (a.subject, holder, ", ".join(servers)))
    if holder not in servers or holder not in kills:
        raise SystemExit("site_probe: holder %r is not one of --server/--kill" % holder)
    base = servers[holder]
    api = "/api/subjects/" + a.subject
    http(base, "POST", api + "/calibration/start")
    for f in static[1:]:
        publish(f)
        time.sleep(1 / a.rate)
    wait_for(lambda: http(base, path=api)["counters"]["frames_processed"] >= len(static) - 1, 10,
             "the static to be processed")
    http(base, "POST", api + "/calibration/lock", '{"force":true}')
    time.sleep(1.0)  # the lock reaches the site's calibration bucket (~50 ms)

    t0 = time.monotonic()
    first_trial = number[0] + 1
    killed_at = None
    killer = None
    kill_s = None
    last_before_kill = None
    i = 0
    while True:
        now = time.monotonic()
        if killed_at is None and now - t0 >= a.kill_after:
            # The clock starts when the command starts (frames go on meanwhile): the takeover
            # includes the command's own latency (`docker kill`: the CLI and the engine).
            log("killing %s: %s" % (holder, kills[holder]))
            killer = subprocess.Popen(kills[holder], shell=True)
            killed_at = time.monotonic()
            last_before_kill = number[0]
        if kill_s is None and killed_at is not None and killer.poll() is not None:
            kill_s = time.monotonic() - killed_at
        if killed_at is not None and now - killed_at >= a.run:
            break
        publish(trial[i % len(trial)])
        i += 1
        time.sleep(max(0.0, t0 + i / a.rate - time.monotonic()))
    time.sleep(1.0)

    frames = [(t, json.loads(p)["frame"]) for t, _, p in nats.messages()]
    got = {f for _, f in frames}
    # The killed server's last frame is the one before the first gap after the kill began;
    # the taker's first is the one after it.
    ordered = sorted(frames, key=lambda x: x[1])
    gap = next((i for i in range(1, len(ordered)) if ordered[i][1] >= last_before_kill and
                ordered[i][1] != ordered[i - 1][1] + 1), None)
    first_after = ordered[gap] if gap is not None else None
    last_of_killed = ordered[gap - 1] if gap is not None else None
    lost = sum(1 for f in range(first_trial, max(got) + 1) if f not in got) if got else None
    survivors = {sid: b for sid, b in servers.items() if sid != holder}
    seen = holder_of(survivors, a.subject)
    result = {
        "subject": a.subject,
        "killed": holder,
        "taken_by": sorted({h for h, _ in seen.values()}),
        "state_after": sorted({s for _, s in seen.values()}),
        "takeover_s": round(first_after[0] - killed_at, 3) if first_after else None,
        "gap_s": round(first_after[0] - last_of_killed[0], 3) if first_after else None,
        "frames_lost": lost,
        "kill_command_s": None if kill_s is None else round(kill_s, 3),
        "frames_published": number[0],
    }
    log("takeover: %s" % json.dumps(result))
    print(json.dumps(result), flush=True)
    ok = (first_after is not None and result["taken_by"] and holder not in result["taken_by"] and
          result["state_after"] == ["tracking"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
