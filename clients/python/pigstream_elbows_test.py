#!/usr/bin/env python3
"""End-to-end test of pigstream_elbows.py: the real pigstream-server fed by the real
pigstream-replay (the synthetic subject); the example must print the elbow angles.

    pigstream_elbows_test.py --bin-dir build/bin [unittest options]

Exits 77 (ctest: skipped) when the programs are not built, except under CI=true.
"""
import argparse
import os
import re
import signal
import subprocess
import sys
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tests", "web"))
sys.path.insert(0, HERE)
import live_stack  # noqa: E402
import pigstream_elbows  # noqa: E402

EXAMPLE = os.path.join(HERE, "pigstream_elbows.py")
LINE = re.compile(r"^(?P<subject>\S+) frame=(?P<frame>-?\d+)( time=\S+)? "
                  r"LElbow=(?P<left>null|-?\d+\.\d\d) RElbow=(?P<right>null|-?\d+\.\d\d)$")
BIN_DIR = None
STACK = None


def setUpModule():
    global STACK
    STACK = live_stack.LiveStack(BIN_DIR, log_dir=os.environ.get("PIGSTREAM_TEST_LOGS"))
    STACK.start_server()
    STACK.start_replay()


def tearDownModule():
    if STACK:
        STACK.close()


def example(*args):
    return [sys.executable, EXAMPLE, "--port", str(STACK.ports["subscribe_tcp"]), *args]


class FormattingTest(unittest.TestCase):
    def test_null_and_malformed_elbows_print_null(self):
        line = pigstream_elbows.format_frame({"type": "kinematics", "subject": "S01", "frame": 7,
                                              "angles": {"LElbowAngles": None,
                                                         "RElbowAngles": ["x", 0, 0]}})
        self.assertEqual(line, "S01 frame=7 LElbow=null RElbow=null")

    def test_flexion_is_the_x_component(self):
        line = pigstream_elbows.format_frame({"subject": "S01", "frame": 8, "time": 0.5,
                                              "angles": {"LElbowAngles": [12.345, 0, 0],
                                                         "RElbowAngles": [-3, 0, 0]}})
        self.assertEqual(line, "S01 frame=8 time=0.5000 LElbow=12.35 RElbow=-3.00")


class LiveTest(unittest.TestCase):
    def test_prints_elbow_angles_for_n_frames_then_exits_zero(self):
        done = subprocess.run(example("--frames", "40"), capture_output=True, text=True,
                              timeout=60)
        STACK.check_replay()
        self.assertEqual(done.returncode, 0, done.stderr)
        lines = done.stdout.splitlines()
        self.assertEqual(len(lines), 40, done.stdout)
        parsed = [LINE.match(line) for line in lines]
        self.assertTrue(all(parsed), f"unexpected line in:\n{done.stdout}")
        numeric = [m for m in parsed if m["left"] != "null" and m["right"] != "null"]
        self.assertGreater(len(numeric), 0, "no frame carried both elbow angles")
        for m in numeric:
            self.assertLess(abs(float(m["left"])), 180.0)
            self.assertLess(abs(float(m["right"])), 180.0)
        frames = [int(m["frame"]) for m in parsed if m["subject"] == parsed[0]["subject"]]
        self.assertGreater(len(set(frames)), 1, "the frame number never changed")

    def test_rate_gives_that_many_lines_a_second_and_ctrl_c_exits_cleanly(self):
        proc = subprocess.Popen(example("--rate", "5"), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        first = proc.stdout.readline()  # blocks until frames stream
        start = time.monotonic()
        time.sleep(3.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
        elapsed = time.monotonic() - start
        self.assertEqual(proc.returncode, 0, err)
        self.assertNotIn("Traceback", err)
        lines = out.splitlines()
        self.assertTrue(LINE.match(first.strip()), first)
        # 5 a second (one subject streams; the server's limit, not halved by a second one
        # here), give or take the edges.
        self.assertLessEqual(len(lines), 5 * elapsed + 2, out)
        self.assertGreaterEqual(len(lines), 5 * elapsed - 3, out)

    def test_frames_exits_one_when_the_stream_ends_first(self):
        start = time.monotonic()
        done = subprocess.run(example("--subject", "nobody", "--frames", "5", "--idle-timeout",
                                      "1"), capture_output=True, text=True, timeout=30)
        self.assertEqual(done.returncode, 1, done.stderr)
        self.assertLess(time.monotonic() - start, 15)
        self.assertIn("the stream ended after 0 of 5 frames", done.stderr)
        self.assertEqual(done.stdout, "")


class ErrorTest(unittest.TestCase):
    def test_bad_numbers_exit_two_with_one_error_line(self):
        for args in (["--rate", "inf"], ["--rate", "0"], ["--frames", "-3"], ["--port", "0"],
                     ["--idle-timeout", "nan"], ["--connect-timeout", "-1"], ["--bogus"]):
            done = subprocess.run([sys.executable, EXAMPLE, *args], capture_output=True,
                                  text=True, timeout=30)
            self.assertEqual(done.returncode, 2, args)
            self.assertEqual(len(done.stderr.splitlines()), 1, done.stderr)
            self.assertTrue(done.stderr.startswith("pigstream_elbows: error: "), done.stderr)

    def test_version(self):
        done = subprocess.run([sys.executable, EXAMPLE, "--version"], capture_output=True,
                              text=True, timeout=30)
        self.assertEqual(done.returncode, 0)
        self.assertEqual(done.stdout, "pigstream_elbows 0.1.0\n")

    def test_unreachable_server_is_one_clear_error_line(self):
        done = subprocess.run([sys.executable, EXAMPLE, "--port", "1"], capture_output=True,
                              text=True, timeout=30)
        self.assertEqual(done.returncode, 1)
        self.assertIn("cannot connect to 127.0.0.1:1", done.stderr)
        self.assertEqual(len(done.stderr.strip().splitlines()), 1, done.stderr)


def main():
    global BIN_DIR
    parser = argparse.ArgumentParser()
    parser.add_argument("--bin-dir", required=True)
    args, rest = parser.parse_known_args()
    BIN_DIR = args.bin_dir
    program = unittest.main(argv=[sys.argv[0], "-v", *rest], exit=False)
    sys.exit(0 if program.result.wasSuccessful() else 1)


if __name__ == "__main__":
    main()
