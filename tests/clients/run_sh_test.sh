#!/usr/bin/env bash
# ctest: scripts/run.sh on an existing build (PIGSTREAM_BUILD_DIR skips deps and build)
#  1. --seconds 8: prints where to watch, streams frames (summary lines, >= 300 kinematics
#     frames recorded), stops by itself with exit 0 and leaves no process behind;
#  2. SIGINT while streaming: exit 0, every child gone.
#   run_sh_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1
src=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "FAIL: $*"; echo "--- stdout"; cat "$work/out" 2>/dev/null; echo "--- stderr"; cat "$work/err" 2>/dev/null; exit 1; }
children_gone() {
  local pid
  pid=$(sed -n 's/.*server pid \([0-9]*\).*/\1/p' "$work/out")
  [ -n "$pid" ] || fail "no server pid printed"
  ! kill -0 "$pid" 2>/dev/null || fail "pigstream-server $pid still running"
  ! pgrep -f "ports-file $(sed -n 's/.*log \(.*\)\/server.log.*/\1/p' "$work/out")/ports.json" >/dev/null ||
    fail "a replay or record process is still running"
}

# 1. bounded run
rc=0
PIGSTREAM_BUILD_DIR=$build timeout 90 "$src/scripts/run.sh" --seconds 8 --free-ports >"$work/out" 2>"$work/err" || rc=$?
[ $rc -eq 0 ] || fail "run.sh --seconds 8 exited $rc"
grep -q "web display:  http://127.0.0.1:[0-9]*/" "$work/out" || fail "no web display URL"
grep -q "subscribers:  tcp 127.0.0.1:[0-9]*" "$work/out" || fail "no subscriber port"
grep -q "calibration locked" "$work/err" || fail "no calibration lock"
lines=$(grep -c "kinematics frames (.*/s)" "$work/err" || true)
[ "$lines" -ge 5 ] || fail "only $lines summary lines in 8 s"
frames=$(sed -n 's/.*recorded \([0-9]*\) kinematics frames.*/\1/p' "$work/err")
[ -n "$frames" ] && [ "$frames" -ge 300 ] || fail "recorded ${frames:-no} kinematics frames"
grep -q "stopped cleanly" "$work/err" || fail "no clean stop"
children_gone
echo "bounded run: $frames kinematics frames, $lines summary lines"

# 2. SIGINT (as Ctrl-C sends it). A background job of a non-interactive shell starts with
# SIGINT ignored, which a script cannot trap: restore the default disposition first.
PIGSTREAM_BUILD_DIR=$build /usr/bin/python3 -c 'import os, signal, sys
signal.signal(signal.SIGINT, signal.SIG_DFL)
os.execv("/bin/bash", ["bash"] + sys.argv[1:])' "$src/scripts/run.sh" --free-ports >"$work/out" 2>"$work/err" &
pid=$!
for _ in $(seq 200); do grep -q "calibration locked" "$work/err" 2>/dev/null && break; sleep 0.1; done
grep -q "calibration locked" "$work/err" || { kill -KILL $pid; fail "never locked"; }
kill -INT $pid
for _ in $(seq 300); do kill -0 $pid 2>/dev/null || break; sleep 0.1; done
kill -0 $pid 2>/dev/null && { kill -KILL $pid; fail "run.sh still running 30 s after SIGINT"; }
rc=0
wait $pid || rc=$?
[ $rc -eq 0 ] || fail "run.sh exited $rc after SIGINT"
children_gone
echo "SIGINT: clean stop"
