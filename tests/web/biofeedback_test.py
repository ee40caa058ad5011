#!/usr/bin/env python3
"""Real-browser test of the display's biofeedback (issue 15): the real pigstream-server,
marker frames streamed by this script over TCP ingest (a pose whose left elbow flexes and
extends), headless Chromium over the DevTools protocol (cdp.py). Asserts that a target
entered through the page's therapist panel reaches the control API, that frames in and
out of the band flip the cue (the server's verdicts), that the band is shaded and the
cues-only mode shows; saves screenshots. Then measures, without asserting any timing,
the page at 100 Hz and at 1000 Hz at its default display rate (and at 1000 Hz with every
frame, ?rate=full): frames
drawn per second, Chromium's CPU, plot vertices per panel, the plot buffer.

    biofeedback_test.py --bin-dir build/bin --out build/tests/web [--chromium PATH]

Exits 77 (ctest: skipped) when Chromium or the programs are missing, except under CI=true.
"""
import argparse
import json
import math
import os
import socket
import sys
import threading
import time
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cdp  # noqa: E402
import live_stack  # noqa: E402
from display_test import POSE, Failure, check, status  # noqa: E402

STATUS = "window.pigstreamStatus"
MEASURE = {"LShoulderOffset": 50, "RShoulderOffset": 50, "LElbowWidth": 66, "RElbowWidth": 66,
           "LWristWidth": 46, "RWristWidth": 46, "LHandThickness": 26, "RHandThickness": 26}
FOREARM = ("LWRA", "LWRB", "LFIN")


def api(port, method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=data, method=method,
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.loads(r.read() or b"{}")
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"{}")


def pose_at(t, amplitude_deg=35.0, hz=0.5):
    """POSE with the left forearm turned about the lateral axis through LELB."""
    a = math.radians(amplitude_deg * math.sin(2 * math.pi * hz * t))
    ex, _, ez = POSE["LELB"]
    markers = dict(POSE)
    for m in FOREARM:
        x, y, z = POSE[m]
        dx, dz = x - ex, z - ez
        markers[m] = [ex + dx * math.cos(a) + dz * math.sin(a), y,
                      ez - dx * math.sin(a) + dz * math.cos(a)]
    return markers


class Streamer:
    """Sends frames of S01 over TCP ingest at rate_hz (in 10 ms batches) on a thread:
    pose(t, n) of frame n (the n-th sent) at time t, without the markers drop(n) names."""

    def __init__(self, port, rate_hz, first_frame, pose=lambda t, n: pose_at(t),
                 drop=lambda n: ()):
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.pose = pose
        self.drop = drop
        self.rate_hz = rate_hz
        self.frame = first_frame
        self.stop_flag = False
        self.sent = 0
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        start = time.monotonic()
        t0 = self.frame / self.rate_hz
        while not self.stop_flag:
            due = int((time.monotonic() - start) * self.rate_hz)
            lines = []
            while self.sent < due:
                t = t0 + self.sent / self.rate_hz
                markers = self.pose(t, self.sent)
                for m in self.drop(self.sent):
                    markers.pop(m, None)
                lines.append(json.dumps({"type": "markers", "subject": "S01",
                                         "frame": self.frame, "time": t,
                                         "markers": markers}, separators=(",", ":")))
                self.frame += 1
                self.sent += 1
            if lines:
                self.sock.sendall(("\n".join(lines) + "\n").encode())
            time.sleep(0.01)

    def stop(self):
        self.stop_flag = True
        self.thread.join()
        self.sock.close()
        return self.frame


def elbow_now(port):
    """S01's LElbowAngles.x in the next kinematics frame the server sends (a subscriber)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(b'{"type":"subscribe","subjects":["S01"]}\n')
        for line in s.makefile("r"):
            m = json.loads(line)
            if m.get("type") == "kinematics" and m["angles"].get("LElbowAngles"):
                return m["angles"]["LElbowAngles"][0]
    raise Failure("no kinematics frame from the subscriber port")


def chromium_cpu_s(root_pid):
    """User+system CPU seconds of Chromium and all its descendants so far, by process type
    ("browser", "renderer", "gpu-process", "utility", ...) and in total ("all")."""
    tick = os.sysconf("SC_CLK_TCK")
    children = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            children.setdefault(int(fields[1]), []).append((int(d), fields))
        except OSError:
            continue

    def kind(pid):
        # Chromium rewrites its children's command lines (one string, spaces between).
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                args = f.read().replace(b"\0", b" ").split()
        except OSError:
            return "gone"
        for a in args:
            if a.startswith(b"--type="):
                return a[len(b"--type="):].decode(errors="replace")
        return "browser"

    out = {"all": 0.0}

    def add(pid, fields):
        cpu = (int(fields[11]) + int(fields[12])) / tick
        out["all"] += cpu
        k = kind(pid)
        out[k] = out.get(k, 0.0) + cpu

    with open(f"/proc/{root_pid}/stat") as f:
        add(root_pid, f.read().rsplit(")", 1)[1].split())
    todo = [root_pid]
    while todo:
        pid = todo.pop()
        for child, fields in children.get(pid, []):
            add(child, fields)
            todo.append(child)
    return out


def page_metrics(browser):
    """The page's own main-thread time so far (s): CDP Performance.getMetrics."""
    m = {x["name"]: x["value"] for x in browser.send("Performance.getMetrics")["metrics"]}
    return {k: m.get(k, 0.0) for k in ("TaskDuration", "ScriptDuration", "LayoutDuration",
                                        "RecalcStyleDuration")}


def measure(browser, seconds):
    a = status(browser)
    m0 = page_metrics(browser)
    c0, t0 = chromium_cpu_s(browser.proc.pid), time.monotonic()
    time.sleep(seconds)
    b = status(browser)
    c1, t1 = chromium_cpu_s(browser.proc.pid), time.monotonic()
    m1 = page_metrics(browser)
    dt = t1 - t0
    return {"fps": (b["displayFrames"] - a["displayFrames"]) / dt,
            "cpu_cores": (c1["all"] - c0["all"]) / dt,
            "cpu_by_process": {k: round((c1[k] - c0.get(k, 0.0)) / dt, 3) for k in c1
                               if k != "all"},
            "page_main_thread": {k: round((m1[k] - m0[k]) / dt, 3) for k in m1},
            "pages": browser.pages(),
            "frames_per_s": (b["frames"] - a["frames"]) / dt,
            "vertices": b["plot"]["vertices"], "samples": b["plot"]["samples"],
            "capacity": b["plot"]["capacity"], "span_s": round(b["plot"]["spanS"], 2),
            "draw_ms": round(b["drawMs"] or 0, 2), "display_rate_hz": b.get("displayRateHz"),
            "load": os.getloadavg()[0]}


def spikes_reach_the_page(browser, http, ports, streamer, spikes=8, every=250):
    """On a page at its display rate (1 kHz stream, most frames never sent to it): single
    1 ms frames out of the band are each counted once by the page (the server's `left`)."""
    check(status(browser)["displayRateHz"] == 120, "the page is at its display rate")
    frame = streamer.stop()
    still = Streamer(ports["ingest_tcp"], 1000, frame + 1, pose=lambda t, n: pose_at(0))
    time.sleep(0.3)
    x0 = elbow_now(ports["subscribe_tcp"])
    api(http, "PUT", "/api/subjects/S01/targets",
        {"targets": [{"name": "elbow", "output": "LElbowAngles.x", "low": x0 - 10,
                      "high": x0 + 10}]})
    browser.wait_for(f"{STATUS}.cues.elbow === 'in'", timeout=10)
    leaves0 = status(browser)["cueLeaves"]
    frame = still.stop()
    # pose_at(t) at the sine's peak turns the forearm 35 degrees: out of the +-10 band.
    spiky = Streamer(ports["ingest_tcp"], 1000, frame + 1,
                     pose=lambda t, n: pose_at(0.5 if n % every == every // 2 and
                                               n < spikes * every else 0))
    deadline = time.monotonic() + 30
    while spiky.sent < (spikes + 1) * every and time.monotonic() < deadline:
        time.sleep(0.05)
    browser.wait_for(f"{STATUS}.cueLeaves - {leaves0} >= {spikes}", timeout=10)
    time.sleep(0.5)
    got = status(browser)["cueLeaves"] - leaves0
    drawn = status(browser)["frames"]
    check(got == spikes, f"{spikes} one-frame leaves at 1 kHz, each counted once by the page "
          f"at 120 Hz ({got} counted, {drawn} frames received in all)")
    api(http, "PUT", "/api/subjects/S01/targets",
        {"targets": [{"name": "elbow", "output": "LElbowAngles.x", "low": 80, "high": 100}]})
    return spiky


def run(args):
    os.makedirs(args.out, exist_ok=True)
    stack = live_stack.LiveStack(args.bin_dir, log_dir=args.out)
    browser = None
    streamer = None
    try:
        ports = stack.start_server(name="server-biofeedback")
        http = ports["http"]
        check(api(http, "PUT", "/api/subjects/S01/measurements", MEASURE)[0] == 200,
              "measurements set")
        check(api(http, "POST", "/api/subjects/S01/calibration/start")[0] == 200, "calibrating")
        with socket.create_connection(("127.0.0.1", ports["ingest_tcp"])) as s:
            s.sendall((json.dumps({"type": "markers", "subject": "S01", "frame": 1, "time": 0.0,
                                   "markers": POSE}) + "\n").encode())
        time.sleep(0.5)
        code, cal = api(http, "POST", "/api/subjects/S01/calibration/lock", {"force": True})
        check(code == 200, f"locked on one static frame ({code})")

        browser = cdp.Browser(args.chromium, width=1920, height=1080,
                              log_path=os.path.join(args.out, "chromium-biofeedback.log"))
        browser.open_page(f"http://127.0.0.1:{http}/?subject=S01&plots=Elbow.0,Shoulder.0")
        browser.wait_for(f"{STATUS} && {STATUS}.connected", timeout=20)
        streamer = Streamer(ports["ingest_tcp"], 100, 2)
        browser.wait_for(f"{STATUS}.subjectFrames > 20 && {STATUS}.state === 'tracking'", timeout=20)

        # The therapist panel: a target typed into the page reaches the API.
        browser.evaluate("""(() => {
          document.getElementById('targets-panel').open = true;
          const f = document.getElementById('target-form').elements;
          f.name.value = 'elbow'; f.output.value = 'LElbowAngles.x';
          f.low.value = '80'; f.high.value = '100'; f.hold.value = '0.5';
          document.getElementById('target-form').requestSubmit();
        })()""")
        browser.wait_for(f"{STATUS}.targets.includes('elbow')", timeout=10)
        code, t = api(http, "GET", "/api/subjects/S01/targets")
        check(code == 200 and t["targets"] == [{"name": "elbow", "output": "LElbowAngles.x",
                                                "low": 80, "high": 100, "hold_s": 0.5}],
              f"the target set in the page is the API's ({t})")

        # The band is shaded on the elbow flexion plot only (the target's component).
        browser.wait_for(f"{STATUS}.plot.bands[0] === 1 && {STATUS}.plot.bands[1] === 0",
                         timeout=10)
        check(True, "the band is shaded on the Elbow.0 panel, not on Shoulder.0")

        # Frames in and out of the band flip the cue (the server's verdicts).
        seen = set()
        deadline = time.monotonic() + 8
        while time.monotonic() < deadline and not {"in", "out"} <= seen:
            seen.add(status(browser)["cues"].get("elbow"))
            time.sleep(0.05)
        check({"in", "out"} <= seen, f"the cue flips between in and out of band ({seen})")
        browser.wait_for(f"{STATUS}.cueLeaves > 0", timeout=5)
        check(True, "leaving the band is counted (the sound cue's trigger)")
        tile = browser.evaluate("(() => { const t = document.querySelector('.cue');"
                                " const r = t.getBoundingClientRect();"
                                " const v = t.querySelector('.cue-value');"
                                " return {h: r.height, font: parseFloat(getComputedStyle(v).fontSize)}; })()")
        check(tile["font"] >= 40, f"the cue's value is large ({tile['font']} px)")
        # Wait for an out-of-band moment, then screenshot the whole page.
        browser.wait_for(f"{STATUS}.cues.elbow === 'out'", timeout=5)
        shot = os.path.join(args.out, "biofeedback.png")
        browser.screenshot(shot)
        check(os.path.getsize(shot) > 10000, f"screenshot saved to {shot}")

        browser.evaluate("document.getElementById('cuesonly').click()")
        browser.wait_for(f"{STATUS}.cuesOnly", timeout=5)
        big = browser.evaluate("parseFloat(getComputedStyle(document.querySelector('.cue-value')).fontSize)")
        check(big >= 150, f"cues-only mode: the value is {big:.0f} px high on a 1080-px screen")
        shot = os.path.join(args.out, "biofeedback-cues.png")
        browser.screenshot(shot)
        check(os.path.getsize(shot) > 5000, f"cues-only screenshot saved to {shot}")
        browser.evaluate("document.body.classList.remove('cues-only')")

        # Edit through the page: the form takes the target, a changed band replaces it.
        form = browser.evaluate("""(() => {
          document.querySelector('[data-edit="elbow"]').click();
          const f = document.getElementById('target-form').elements;
          const was = {name: f.name.value, output: f.output.value, low: f.low.value,
                       high: f.high.value, hold: f.hold.value};
          f.high.value = '110';
          document.getElementById('target-form').requestSubmit();
          return was;
        })()""")
        check(form == {"name": "elbow", "output": "LElbowAngles.x", "low": "80", "high": "100",
                       "hold": "0.5"}, f"edit fills the form with the target ({form})")
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            t = api(http, "GET", "/api/subjects/S01/targets")[1]["targets"]
            if t and t[0]["high"] == 110:
                break
            time.sleep(0.1)
        check(t == [{"name": "elbow", "output": "LElbowAngles.x", "low": 80, "high": 110,
                     "hold_s": 0.5}], f"the target edited in the page is the API's ({t})")

        # Remove through the page.
        browser.evaluate("document.querySelector('[data-remove=\"elbow\"]').click()")
        browser.wait_for(f"{STATUS}.targets.length === 0", timeout=10)
        check(api(http, "GET", "/api/subjects/S01/targets")[1]["targets"] == [],
              "the target removed in the page is gone from the API")

        # A cue whose value the server computed from a gap-filled marker says so: C7 missing
        # in 90 of every 100 frames, filled (a limit of 1 s) from the locked thorax shape.
        api(http, "PUT", "/api/subjects/S01/targets",
            {"targets": [{"name": "elbow", "output": "LElbowAngles.x", "low": 80, "high": 100}]})
        check(api(http, "PUT", "/api/subjects/S01/gaps", {"enabled": True, "max_gap_ms": 1000})[0]
              == 200, "gap filling on")
        frame = streamer.stop()
        streamer = Streamer(ports["ingest_tcp"], 100, frame + 1,
                            drop=lambda n: ("C7",) if n % 100 >= 10 else ())
        browser.wait_for(f"{STATUS}.filled.includes('C7') && {STATUS}.cueFilled.includes('elbow')",
                         timeout=20)
        check(True, "a cue whose value used a filled marker says so (filled.outputs)")
        check(api(http, "PUT", "/api/subjects/S01/gaps", {"enabled": False})[0] == 200,
              "gap filling off")
        frame = streamer.stop()
        streamer = Streamer(ports["ingest_tcp"], 100, frame + 1)
        errors = browser.console_errors()
        check(not errors, f"no page errors ({errors[:3]})")

        # Figures (not assertions): the page at 100 Hz and 1000 Hz at its default display rate,
        # and at 1000 Hz with every frame (?rate=full).
        api(http, "PUT", "/api/subjects/S01/targets",
            {"targets": [{"name": "elbow", "output": "LElbowAngles.x", "low": 80, "high": 100}]})
        figures = {}
        # Default: every frame, until a stream is faster than 180 Hz, then a 120 Hz display
        # rate; "full": every frame.
        rounds = []
        for label, rate, url_rate in (("100Hz", 100, None), ("1000Hz", 1000, None),
                                      ("1000Hz_full", 1000, "full")) * args.rounds:
            frame = streamer.stop()
            browser.open_page(f"http://127.0.0.1:{http}/?subject=S01&window=10"
                              + (f"&rate={url_rate}" if url_rate else ""))
            browser.wait_for(f"{STATUS} && {STATUS}.connected", timeout=20)
            browser.send("Performance.enable")
            streamer = Streamer(ports["ingest_tcp"], rate, frame + 1)
            time.sleep(args.fill_s)
            figures[label] = measure(browser, args.measure_s)
            rounds.append({"label": label, **figures[label]})
            print(f"figure {label}: {json.dumps(figures[label])}", flush=True)
            check(figures[label]["pages"] <= 2,
                  f"{label}: measured with one page open besides about:blank "
                  f"({figures[label]['pages']} tabs)")
            if label == "1000Hz" and len(rounds) == 2:
                streamer = spikes_reach_the_page(browser, http, ports, streamer)
        for label in ("1000Hz", "1000Hz_full"):
            check(figures[label]["span_s"] >= 9.5,
                  f"{label}: the 10 s window fills ({figures[label]['span_s']} s held, "
                  f"buffer {figures[label]['capacity']} samples)")
        check(figures["100Hz"]["display_rate_hz"] is None,
              "by default a 100 Hz stream is taken whole (no display rate)")
        check(figures["1000Hz"]["display_rate_hz"] == 120 and figures["1000Hz"]["frames_per_s"] < 200,
              f"by default a 1000 Hz stream reaches the page at a display rate "
              f"({figures['1000Hz']['frames_per_s']:.0f} frames/s)")
        check(figures["1000Hz_full"]["frames_per_s"] > 500,
              f"?rate=full: every frame ({figures['1000Hz_full']['frames_per_s']:.0f} frames/s)")
        with open(os.path.join(args.out, "biofeedback-figures.json"), "w") as f:
            json.dump({"date": time.strftime("%Y-%m-%d %H:%M"), "load": os.getloadavg(),
                       "figures": figures, "rounds": rounds}, f, indent=1)
        return 0
    except (Failure, cdp.CdpError, RuntimeError) as e:
        print(f"FAIL: {e}", flush=True)
        if browser:
            try:
                browser.screenshot(os.path.join(args.out, "biofeedback-failed.png"))
                print("status:", json.dumps(status(browser))[:2000])
            except (cdp.CdpError, OSError):
                pass
        print(f"--- server log (tail) ---\n{stack.tail('server-biofeedback')}")
        return 1
    finally:
        if streamer:
            streamer.stop()
        if browser:
            browser.close()
        stack.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin-dir", required=True)
    parser.add_argument("--out", required=True, help="directory for the screenshots and logs")
    parser.add_argument("--chromium", default=os.environ.get("PIGSTREAM_CHROMIUM", "/usr/bin/chromium"))
    parser.add_argument("--fill-s", type=float, default=10.5, help="streaming before a measurement")
    parser.add_argument("--measure-s", type=float, default=3.0, help="length of a measurement")
    parser.add_argument("--rounds", type=int, default=1,
                        help="measure the three cases this many times, alternating (A/B)")
    args = parser.parse_args()
    if not os.access(args.chromium, os.X_OK):
        live_stack.skip_or_fail(f"{args.chromium} not found (Debian package chromium)")
    sys.exit(run(args))


if __name__ == "__main__":
    main()
