"""A minimal Chrome DevTools Protocol client over --remote-debugging-pipe.

Standard library only: Chromium reads NUL-terminated JSON commands from fd 3 and writes
NUL-terminated JSON replies and events to fd 4. One Browser owns one Chromium process and
its fresh profile directory; not thread-safe (one caller at a time).
"""
import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time


class CdpError(RuntimeError):
    pass


CHROMIUM_FLAGS = [
    "--headless", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-extensions", "--disable-default-apps", "--mute-audio",
    "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
    "--disable-backgrounding-occluded-windows", "--remote-debugging-pipe",
]


class Browser:
    def __init__(self, executable="/usr/bin/chromium", width=1280, height=800, log_path=None):
        self.profile = tempfile.mkdtemp(prefix="pigstream-chromium-")
        to_child_r, self._to_child_w = os.pipe()
        self._from_child_r, from_child_w = os.pipe()
        # --no-sandbox: required as root, and in containers without user namespaces; the
        # browser only loads the local test page.
        args = [executable, *CHROMIUM_FLAGS, "--no-sandbox", f"--user-data-dir={self.profile}",
                f"--window-size={width},{height}", "about:blank"]
        log = open(log_path, "wb") if log_path else subprocess.DEVNULL

        def wire_fds():
            # Copy first: a pipe end may already sit on 3 or 4, and dup2 onto itself would
            # keep its close-on-exec flag.
            read_end, write_end = os.dup(to_child_r), os.dup(from_child_w)
            os.dup2(read_end, 3)
            os.dup2(write_end, 4)

        # os.pipe() descriptors are close-on-exec; the dup2 copies on 3 and 4 are not, so
        # only they reach Chromium (close_fds would close them after preexec_fn runs).
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                     close_fds=False, preexec_fn=wire_fds)
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._next_id = 0
        self._events = []
        self.session = None
        self.target_id = None  # the tab open_page opened last

    # -- transport -------------------------------------------------------------------
    def _read_message(self, deadline):
        while b"\0" not in self._buf:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CdpError("timed out waiting for Chromium")
            ready, _, _ = select.select([self._from_child_r], [], [], remaining)
            if not ready:
                continue
            chunk = os.read(self._from_child_r, 1 << 20)
            if not chunk:
                raise CdpError(f"Chromium closed the DevTools pipe (exit {self.proc.poll()})")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method, params=None, session=True, timeout=30.0):
        """Sends one command and returns its result (raises CdpError on a protocol error)."""
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        os.write(self._to_child_w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise CdpError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self._events.append(reply)

    # -- page helpers ----------------------------------------------------------------
    def open_page(self, url, timeout=30.0):
        """Opens url in a new tab and attaches to it; later page commands go to that tab.
        The tab opened before is closed (a page left open keeps its WebSocket and its
        drawing loop, and would count in every later measurement of Chromium's CPU)."""
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)
        attached = self.send("Target.attachToTarget",
                             {"targetId": target["targetId"], "flatten": True}, session=False)
        if self.target_id:
            self.send("Target.closeTarget", {"targetId": self.target_id}, session=False)
        self.target_id = target["targetId"]
        self.session = attached["sessionId"]
        self.send("Page.enable")
        self.send("Runtime.enable")
        self.send("Page.navigate", {"url": url}, timeout=timeout)

    def evaluate(self, expression, timeout=30.0):
        """Evaluates a JavaScript expression in the page and returns its JSON value."""
        result = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                                "awaitPromise": True}, timeout=timeout)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            raise CdpError(f"page exception: {text}")
        return result.get("result", {}).get("value")

    def wait_for(self, expression, timeout=20.0, interval=0.1):
        """Polls expression until it is truthy; returns its value or raises CdpError. An
        exception in the page (say, during a navigation) counts as not yet."""
        deadline = time.monotonic() + timeout
        while True:
            error = None
            try:
                value = self.evaluate(expression)
            except CdpError as e:
                if not str(e).startswith("page exception"):
                    raise
                value, error = None, e
            if value:
                return value
            if time.monotonic() > deadline:
                last = f"last error {error}" if error else f"last value {value!r}"
                raise CdpError(f"timed out waiting for: {expression} ({last})")
            time.sleep(interval)

    def reload(self, timeout=30.0):
        """Reloads the page and returns once the new document has loaded."""
        self.evaluate("window.__cdpBeforeReload = true")
        self.send("Page.reload", {"ignoreCache": True})
        self.wait_for("!window.__cdpBeforeReload && document.readyState === 'complete'",
                      timeout=timeout)

    def pages(self):
        """The number of open tabs (page targets)."""
        infos = self.send("Target.getTargets", session=False)["targetInfos"]
        return sum(1 for t in infos if t.get("type") == "page")

    def console_errors(self):
        """Exceptions and console errors the page reported so far (texts)."""
        out = []
        for event in self._events:
            if event.get("method") == "Runtime.exceptionThrown":
                d = event["params"]["exceptionDetails"]
                out.append(d.get("exception", {}).get("description") or d.get("text", ""))
            elif event.get("method") == "Runtime.consoleAPICalled" and \
                    event["params"].get("type") == "error":
                out.append(" ".join(str(a.get("value", a.get("description", "")))
                                    for a in event["params"].get("args", [])))
        return out

    def screenshot(self, path, clip=None):
        """Saves a PNG of the page; clip = (x, y, width, height, scale) for a detail."""
        params = {"format": "png"}
        if clip:
            x, y, w, h, scale = clip
            params["clip"] = {"x": x, "y": y, "width": w, "height": h, "scale": scale}
        data = self.send("Page.captureScreenshot", params)["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))

    def close(self):
        try:
            if self.proc.poll() is None:
                try:
                    self.send("Browser.close", session=False, timeout=5.0)
                except (CdpError, OSError):
                    pass
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
        finally:
            for fd in (self._to_child_w, self._from_child_r):
                try:
                    os.close(fd)
                except OSError:
                    pass
            shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
