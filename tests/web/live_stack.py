"""Starts the real pigstream-server (every port 0, --ports-file) and real
pigstream-replay processes feeding it, for the end-to-end tests of the web display and the Python
subscriber example. Standard library only. A LiveStack owns the processes and a
temporary directory; it stops them (SIGINT, then SIGKILL) on close. Not thread-safe.
"""
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time

SKIP = 77  # ctest SKIP_RETURN_CODE of these tests


def in_ci():
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def skip_or_fail(message):
    """Exits 77 (ctest: skipped) with message, or 1 under CI=true, where nothing may skip."""
    print(("FAIL (CI=true): " if in_ci() else "SKIP: ") + message, flush=True)
    raise SystemExit(1 if in_ci() else SKIP)


class LiveStack:
    def __init__(self, bin_dir, replay_args=("--synthetic", "--loop"), log_dir=None):
        self.bin_dir = bin_dir
        self.server_bin = os.path.join(bin_dir, "pigstream-server")
        self.replay_bin = os.path.join(bin_dir, "pigstream-replay")
        for program in (self.server_bin, self.replay_bin):
            if not os.access(program, os.X_OK):
                skip_or_fail(f"{program} is not built (build the server and clients first)")
        self.tmp = tempfile.mkdtemp(prefix="pigstream-live-")
        self.log_dir = log_dir or self.tmp
        os.makedirs(self.log_dir, exist_ok=True)
        self.replay_args = list(replay_args)
        self.server = None
        self.replays = {}  # log name -> process
        self.ports = None

    def log_path(self, name):
        return os.path.join(self.log_dir, f"{name}.log")

    def _spawn(self, args, name):
        """Starts args with stderr (the program's log) in <name>.log."""
        with open(self.log_path(name), "wb") as log:
            return subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=log)

    def start_server(self, ports=None, timeout=20.0, name="server"):
        """Starts the server on free ports, or on the given ones (a restart); returns them."""
        ports_file = os.path.join(self.tmp, "ports.json")
        if os.path.exists(ports_file):
            os.remove(ports_file)
        p = ports or {}
        args = [self.server_bin, "--bind", "127.0.0.1", "--ports-file", ports_file,
                "--state-dir", os.path.join(self.tmp, "state")]
        for key in ("ingest_udp", "ingest_tcp", "subscribe_tcp", "http"):
            args += ["--" + key.replace("_", "-"), str(p.get(key, 0))]
        self.server = self._spawn(args, name)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.server.poll() is not None:
                raise RuntimeError(f"pigstream-server exited with {self.server.returncode}:\n"
                                   + self.tail(name))
            try:
                with open(ports_file) as f:
                    self.ports = json.load(f)
                return self.ports
            except (OSError, ValueError):
                time.sleep(0.05)
        raise RuntimeError("pigstream-server wrote no --ports-file in time:\n" + self.tail(name))

    def start_replay(self, extra_args=(), name="replay"):
        """Starts a replay (replay_args + extra_args) logging to <name>.log."""
        args = [self.replay_bin, *self.replay_args, *extra_args, "--host", "127.0.0.1",
                "--port", str(self.ports["ingest_udp"]), "--http-port", str(self.ports["http"])]
        proc = self._spawn(args, name)
        self.replays[name] = proc
        return proc

    def check_replay(self):
        """Raises when a replay has stopped with an error status."""
        for name, proc in self.replays.items():
            if proc.poll() not in (None, 0):
                raise RuntimeError(f"pigstream-replay ({name}) exited with {proc.returncode}:\n"
                                   + self.tail(name))

    def tail(self, name, lines=20):
        try:
            with open(self.log_path(name), errors="replace") as f:
                return "".join(f.readlines()[-lines:])
        except OSError:
            return ""

    def stop_replay(self, name):
        """Stops one replay (SIGINT); returns its exit status."""
        return self._stop(self.replays.pop(name))

    def stop_server(self):
        """Stops the server (SIGINT); returns its exit status (None if it had to be killed)."""
        return self._stop(self.server)

    @staticmethod
    def _stop(proc):
        if proc is None or proc.poll() is not None:
            return proc.returncode if proc else None
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return None

    def close(self):
        """Stops the replays then the server; returns the server's exit status (None if killed)."""
        for proc in self.replays.values():
            self._stop(proc)
        status = self._stop(self.server)
        shutil.rmtree(self.tmp, ignore_errors=True)
        return status

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
