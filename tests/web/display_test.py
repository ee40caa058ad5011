#!/usr/bin/env python3
"""Real-browser test of the web display: the real pigstream-server, two real
pigstream-replay processes (the synthetic subject as S01 and S02) and headless Chromium
driven over the DevTools protocol (cdp.py). Asserts from the page's window.pigstreamStatus
that frames arrive, the figure moves, the plots have data, the first streaming subject is
shown without a click, the viewer can switch subjects and rotate the view; saves a
screenshot.

    display_test.py --bin-dir build/bin --out build/tests/web [--chromium PATH]

Exits 77 (ctest: skipped) when Chromium or the programs are missing, except under CI=true.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cdp  # noqa: E402
import live_stack  # noqa: E402

STATUS = "window.pigstreamStatus"

# Runs store.js and figure.js on a kinematics message with null, malformed and non-finite
# values, drawing onto an offscreen canvas.
NULL_FRAME_CHECK = """(async () => {
  const store = await import('/store.js');
  const fig = await import('/figure.js');
  const axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  const msg = {type: 'kinematics', subject: 'X', frame: 1, time: 0,
    joints: {LSJC: [100, 150, 1400], RSJC: null, LEJC: [1, 2], REJC: [1, 'a', 3],
             LWJC: [NaN, 0, 0]},
    segments: {Thorax: {origin: [0, 0, 1450], axes}, Head: {origin: [50, 0, 1650], axes},
               LHumerus: {origin: [0, 0, 0], axes: [[1, 0, 0], null, [0, 0, 1]]},
               RHand: null, LHand: 'x'},
    angles: {LElbowAngles: [12.5, null, 'x'], RElbowAngles: null}};
  const k = store.parseKinematics(msg);
  const cam = new fig.Camera();
  cam.width = 400; cam.height = 300; cam.target = [0, 0, 1400]; cam.update();
  const ctx = new OffscreenCanvas(400, 300).getContext('2d');
  fig.drawLab(ctx, cam);
  const drawn = fig.drawFigure(ctx, cam, k);
  const ring = new store.Ring(4);
  ring.push(0, msg.angles);
  const ch = (name, c) => store.ANGLE_NAMES.indexOf(name) * 3 + c;
  const v = (x) => (Number.isNaN(x) ? null : x);
  return {count: drawn.count, drawn: Object.keys(drawn.lab),
          ring: [v(ring.value(0, ch('LElbowAngles', 0))), v(ring.value(0, ch('LElbowAngles', 1))),
                 v(ring.value(0, ch('LElbowAngles', 2))), v(ring.value(0, ch('RElbowAngles', 0)))]};
})()"""

# plots.js: a rotation crossing ±180° is unwrapped in the plot; the panels name the
# component and what a positive value means (docs/angles.md).
UNWRAP_CHECK = """(async () => {
  const plots = await import('/plots.js');
  let prev = NaN;
  const out = [];
  for (const v of [178, -179, -175, 179, 10]) { prev = plots.unwrapDeg(prev, v); out.push(prev); }
  const host = document.createElement('div');
  const panel = new plots.PlotPanel(host, 'Shoulder.2');
  return {unwrapped: out, label: panel.select.selectedOptions[0].textContent,
          sign: panel.sign.textContent};
})()"""


# An upper-body pose (tests/core/pose.hpp's, mm, Z up): a one-frame static of it locks with
# the few_frames warning.
POSE = {"C7": [-100, 0, 1500], "T10": [-100, 0, 1300], "CLAV": [0, 0, 1500],
        "STRN": [0, 0, 1300], "RBAK": [-100, -60, 1400], "LFHD": [50, 80, 1700],
        "RFHD": [50, -80, 1700], "LBHD": [-100, 70, 1720], "RBHD": [-100, -70, 1720],
        "LSHO": [-7, 95, 1500], "LELB": [-7, 100.8, 1154.4], "LWRA": [243, 100.8, 1179.4],
        "LWRB": [243, 100.8, 1129.4], "LFIN": [333, 100.8, 1144.4]}
for _m in ("SHO", "ELB", "WRA", "WRB", "FIN"):
    _x, _y, _z = POSE["L" + _m]
    POSE["R" + _m] = [_x, -_y, _z]


def write_pose_jsonl(path, subject, frames):
    with open(path, "w") as f:
        for n in frames:
            f.write(json.dumps({"v": 1, "type": "markers", "subject": subject, "frame": n,
                                "time": n / 100.0, "markers": POSE}) + "\n")


class Failure(AssertionError):
    pass


def check(condition, message):
    if not condition:
        raise Failure(message)
    print(f"ok: {message}", flush=True)


def status(browser):
    return browser.evaluate(STATUS) or {}


def moved_mm(lab_a, lab_b):
    """Largest displacement of a point drawn in both samples (mm)."""
    common = set(lab_a) & set(lab_b)
    return max((math.dist(lab_a[n], lab_b[n]) for n in common), default=0.0)


def drag(browser, x0, y0, dx, dy, steps=8):
    browser.send("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x0, "y": y0})
    browser.send("Input.dispatchMouseEvent", {"type": "mousePressed", "x": x0, "y": y0,
                                              "button": "left", "buttons": 1, "clickCount": 1})
    for i in range(1, steps + 1):
        browser.send("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x0 + dx * i / steps,
                                                  "y": y0 + dy * i / steps, "button": "left",
                                                  "buttons": 1})
    browser.send("Input.dispatchMouseEvent", {"type": "mouseReleased", "x": x0 + dx,
                                              "y": y0 + dy, "button": "left", "buttons": 0,
                                              "clickCount": 1})


def touch_drag(browser, starts, ends, steps=8):
    """Touches at starts, moves each point linearly to ends, lifts."""
    def points(f):
        return [{"x": a[0] + (b[0] - a[0]) * f, "y": a[1] + (b[1] - a[1]) * f, "id": i + 1}
                for i, (a, b) in enumerate(zip(starts, ends))]
    browser.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": points(0)})
    for i in range(1, steps + 1):
        browser.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": points(i / steps)})
    browser.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
    time.sleep(0.2)


def double_click(browser, x, y):
    for count in (1, 2):
        for kind in ("mousePressed", "mouseReleased"):
            browser.send("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y,
                                                      "button": "left", "clickCount": count})


def run(args):
    os.makedirs(args.out, exist_ok=True)
    stack = live_stack.LiveStack(args.bin_dir, log_dir=args.out)
    browser = None
    try:
        ports = stack.start_server()
        url = f"http://127.0.0.1:{ports['http']}/"
        browser = cdp.Browser(args.chromium, width=1280, height=800,
                              log_path=os.path.join(args.out, "chromium.log"))
        browser.open_page(url)
        browser.wait_for(f"{STATUS} && {STATUS}.connected", timeout=20)
        idle = status(browser)
        check(idle["displayFrames"] > 0, f"page draws and connected to {idle['url']} "
              "before any subject streamed")
        check(idle["frames"] == 0 and idle["figure"] is None,
              "no subject yet: no frames, no figure drawn")

        # The page's own modules, in this browser, on a frame full of nulls and bad values.
        gaps = browser.evaluate(NULL_FRAME_CHECK)
        check(gaps["count"] == 3 and sorted(gaps["drawn"]) == ["HEDO", "LSJC", "TRXO"],
              f"a frame of nulls draws only the points it has ({gaps['drawn']})")
        check(gaps["ring"] == [12.5, None, None, None],
              f"null angles are gaps in the plot buffer ({gaps['ring']})")
        unwrap = browser.evaluate(UNWRAP_CHECK)
        check(unwrap["unwrapped"] == [178, 181, 185, 179, 10],
              f"steps across ±180° are unwrapped in the plot ({unwrap['unwrapped']})")
        check(unwrap["label"] == "Shoulder rotation (z)" and unwrap["sign"] == "+ internal",
              f"panels carry the clinical name and sign ({unwrap['label']}, {unwrap['sign']})")

        stack.start_replay(["--subject", "S01"], name="replay-S01")
        browser.wait_for(f"{STATUS}.frames > 0 && {STATUS}.figure !== null", timeout=30)
        stack.check_replay()
        first = status(browser)
        check(first["subject"] == "S01", f"the first subject that streams is shown (got {first['subject']})")
        time.sleep(1.0)
        b = status(browser)
        check(b["frames"] > first["frames"], f"frames keep arriving ({first['frames']} -> {b['frames']})")
        check(b["lastFrame"] != first["lastFrame"],
              f"frame number advances ({first['lastFrame']} -> {b['lastFrame']})")
        check(b["rateHz"] > 10, f"computed incoming rate {b['rateHz']:.1f} Hz")
        check(b["figure"]["count"] >= 8, f"{b['figure']['count']} figure points drawn")
        check(all(0 <= v <= 1280 for v in b["figure"]["bbox"][0::2]) and
              all(0 <= v <= 800 for v in b["figure"]["bbox"][1::2]),
              f"figure inside the canvas, bbox {b['figure']['bbox']}")
        # The synthetic subject stands still for its calibration, then moves once locked.
        check(first["state"] == "calibrating", f"state shown while calibrating ({first['state']})")
        # No progression before the lock: the server sends the Head angles as null, so
        # their panel has nothing to draw while the elbow panel does.
        cal = browser.wait_for(f"{STATUS}.plot.points[0] > 0 && {STATUS}", timeout=5)
        if cal["state"] == "calibrating":
            check(cal["plot"]["panels"][3] == "Head.2" and cal["plot"]["points"][3] == 0 and
                  cal["progression"] is None,
                  f"null Head angles from the server draw nothing ({cal['plot']['points']} points)")
        browser.wait_for(f"{STATUS}.state === 'tracking'", timeout=30)
        stack.check_replay()
        a = status(browser)
        check(a["progression"] in ("+X", "-X", "+Y", "-Y"), f"tracking, progression {a['progression']}")
        time.sleep(1.5)
        b = status(browser)
        moved = moved_mm(a["figure"]["lab"], b["figure"]["lab"])
        check(moved > 1.0, f"the figure moves: a drawn joint moved {moved:.1f} mm in 1.5 s")
        check(a["figure"]["screen"] != b["figure"]["screen"], "its drawn screen positions change")
        check(b["plot"]["samples"] > a["plot"]["samples"] or b["plot"]["samples"] >= 8192,
              f"plot buffer grows ({a['plot']['samples']} -> {b['plot']['samples']} samples)")
        check(b["plot"]["points"][0] > 0, f"elbow plot draws {b['plot']['points'][0]} points")
        check(b["latencyUs"] is not None, f"latency shown ({b['latencyUs']} µs)")
        check(b["state"] in ("uncalibrated", "calibrating", "tracking"), f"state {b['state']}")

        # Rotating by mouse drag changes the view.
        before = status(browser)["camera"]
        drag(browser, 400, 400, 160, 40)
        after = status(browser)["camera"]
        check(abs(after["yaw"] - before["yaw"]) > 0.5, f"drag rotates the view "
              f"(yaw {before['yaw']:.2f} -> {after['yaw']:.2f})")
        # Touch: one finger rotates, two fingers pinch-zoom.
        browser.send("Emulation.setTouchEmulationEnabled", {"enabled": True, "maxTouchPoints": 2})
        touch_drag(browser, [(400, 400)], [(560, 400)])
        touched = status(browser)["camera"]
        check(abs(touched["yaw"] - after["yaw"]) > 0.5,
              f"a one-finger drag rotates (yaw {after['yaw']:.2f} -> {touched['yaw']:.2f})")
        touch_drag(browser, [(350, 400), (450, 400)], [(270, 400), (530, 400)])
        pinched = status(browser)["camera"]
        check(pinched["distance"] < touched["distance"] * 0.8,
              f"spreading two fingers zooms in ({touched['distance']:.0f} -> {pinched['distance']:.0f} mm)")
        double_click(browser, 400, 400)
        time.sleep(0.3)
        reset = status(browser)["camera"]
        check(reset["distance"] == before["distance"] and abs(reset["pitch"] - before["pitch"]) < 1e-9,
              f"double-click resets the view (distance {reset['distance']:.0f}, pitch {reset['pitch']:.2f})")

        # The plot control: another angle chosen in a panel is plotted.
        browser.evaluate("(() => { const s = document.querySelector('#plots select');"
                         " s.value = 'Wrist.0'; s.dispatchEvent(new Event('change')); })()")
        time.sleep(0.3)
        plot = status(browser)["plot"]
        check(plot["panels"][0] == "Wrist.0" and plot["points"][0] > 0,
              f"first panel switched to wrist flexion ({plot['points'][0]} points)")
        browser.evaluate("(() => { const s = document.querySelector('#plots select');"
                         " s.value = 'Elbow.0'; s.dispatchEvent(new Event('change')); })()")

        # A second subject: it appears in the selector; the view stays until switched.
        stack.start_replay(["--subject", "S02"], name="replay-S02")
        browser.wait_for(f"{STATUS}.subjects.includes('S02')", timeout=30)
        check(status(browser)["subject"] == "S01", "a second subject does not steal the view")
        browser.evaluate("(() => { const s = document.getElementById('subject');"
                         " s.value = 'S02'; s.dispatchEvent(new Event('change')); })()")
        browser.wait_for(f"{STATUS}.subject === 'S02' && {STATUS}.figure !== null", timeout=10)
        time.sleep(0.5)
        c = status(browser)
        check(c["subject"] == "S02" and c["subjectFrames"] > 0,
              f"switched to S02 ({c['subjectFrames']} frames)")

        # A one-frame static locks and the display shows its quality warnings.
        static = os.path.join(args.out, "one-frame-static.jsonl")
        trial = os.path.join(args.out, "pose-trial.jsonl")
        write_pose_jsonl(static, "S03", [1])
        write_pose_jsonl(trial, "S03", range(2, 40))
        replay = subprocess.run(
            [stack.replay_bin, trial, "--static", static, "--subject", "S03", "--max",
             "--measure", "ShoulderOffset=50", "--measure", "ElbowWidth=66",
             "--measure", "WristWidth=46", "--measure", "HandThickness=26",
             "--host", "127.0.0.1", "--port", str(ports["ingest_udp"]),
             "--http-port", str(ports["http"])],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, timeout=60)
        check(replay.returncode == 0 and "few_frames" in replay.stderr,
              "a one-frame static locks; pigstream-replay prints its few_frames warning")
        browser.wait_for(f"{STATUS}.subjects.includes('S03')", timeout=20)
        browser.evaluate("(() => { const s = document.getElementById('subject');"
                         " s.value = 'S03'; s.dispatchEvent(new Event('change')); })()")
        browser.wait_for(f"{STATUS}.subject === 'S03' && "
                         f"{STATUS}.calibrationWarnings.includes('few_frames')", timeout=10)
        shown_warnings = browser.wait_for(
            "(() => { const l = document.getElementById('calwarnings');"
            " return l.hidden ? '' : l.textContent; })()", timeout=10)
        check("few_frames" in shown_warnings and "static frame" in shown_warnings,
              f"the display shows the lock's warnings ({shown_warnings[:80]!r})")
        browser.evaluate("(() => { const s = document.getElementById('subject');"
                         " s.value = 'S02'; s.dispatchEvent(new Event('change')); })()")
        browser.wait_for(f"{STATUS}.subject === 'S02' && {STATUS}.state === 'tracking'",
                         timeout=30)
        check(status(browser)["calibrationWarnings"] == [] and browser.evaluate(
            "document.getElementById('calwarnings').hidden"),
              "a still synthetic static has no warnings, and none are shown")

        # A server restart on the same ports: the page reconnects by itself and the
        # replays' frames (UDP, same port) show again. Only once S02 is locked: a restart
        # during its calibration would (rightly) make its replay's lock fail.
        browser.wait_for(f"{STATUS}.subject === 'S02' && {STATUS}.state === 'tracking'", timeout=30)
        stack.check_replay()
        before = status(browser)
        check(stack.stop_server() == 0, "server stopped cleanly (SIGINT, exit 0)")
        browser.wait_for(f"!{STATUS}.connected", timeout=10)
        time.sleep(1.0)
        stack.start_server(ports=ports, name="server-restarted")
        browser.wait_for(f"{STATUS}.connected && {STATUS}.connects >= 2 && "
                         f"{STATUS}.frames > {before['frames'] + 50}", timeout=30)
        again = status(browser)
        check(again["reconnects"] > before["reconnects"],
              f"reconnected after a server restart ({again['connects']} connections, "
              f"{again['reconnects']} retries)")

        # Back to S01 for the screenshot, after its plots have filled for a while.
        browser.evaluate("(() => { const s = document.getElementById('subject');"
                         " s.value = 'S01'; s.dispatchEvent(new Event('change')); })()")
        time.sleep(3)
        stack.check_replay()
        errors = browser.console_errors()
        check(not errors, f"no page errors ({errors[:3]})")
        shot = os.path.join(args.out, "display.png")
        browser.screenshot(shot)
        final = status(browser)
        with open(os.path.join(args.out, "status.json"), "w") as f:
            json.dump(final, f, indent=1)
        check(os.path.getsize(shot) > 10000, f"screenshot saved to {shot}")

        # A fresh page follows the first subject that streams; when that one goes silent
        # it moves on to one still streaming (the viewer has not chosen).
        browser.reload()
        shown = browser.wait_for(f"{STATUS} && {STATUS}.figure !== null && {STATUS}.subject",
                                 timeout=20)
        other = "S02" if shown == "S01" else "S01"
        stack.stop_replay(f"replay-{shown}")
        browser.wait_for(f"{STATUS}.subject === '{other}'", timeout=15)
        check(True, f"after {shown} went silent the view moved to {other}")
        errors = browser.console_errors()
        check(not errors, f"still no page errors ({errors[:3]})")
        return 0
    except (Failure, cdp.CdpError, RuntimeError) as e:
        print(f"FAIL: {e}", flush=True)
        if browser:
            try:
                browser.screenshot(os.path.join(args.out, "display-failed.png"))
                print("status:", json.dumps(status(browser))[:2000])
            except (cdp.CdpError, OSError):
                pass
        for name in ("server", "server-restarted", "replay-S01", "replay-S02"):
            print(f"--- {name} log (tail) ---\n{stack.tail(name)}")
        return 1
    finally:
        if browser:
            browser.close()
        stack.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin-dir", required=True)
    parser.add_argument("--out", required=True, help="directory for the screenshot and logs")
    parser.add_argument("--chromium", default=os.environ.get("PIGSTREAM_CHROMIUM", "/usr/bin/chromium"))
    args = parser.parse_args()
    if not os.access(args.chromium, os.X_OK):
        live_stack.skip_or_fail(f"{args.chromium} not found (Debian package chromium)")
    sys.exit(run(args))


if __name__ == "__main__":
    main()
