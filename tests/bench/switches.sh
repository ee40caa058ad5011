#!/usr/bin/env bash
# switches.sh server|relay SUBS [SECONDS] -- how often the target is switched out per frame
# while the outside probe drives it (docs/benchmarks.md, "Frame-thread nice and batched
# backlog writes"). Starts pigstream-server (BIN_DIR, default build/bin; SERVER_ARGS are
# added) or the outside floor relay, runs ../shared/tools/latency's probe at 1000 Hz with
# SUBS TCP subscribers, and over 3 s of its steady state reads every thread's voluntary and
# involuntary context switches and CPU ticks from /proc; prints them per frame, then the
# probe's latency. A measurement, not a test: the numbers depend on the machine.
set -euo pipefail
kind=${1:?server|relay} subs=${2:?subscribers} secs=${3:-6}
(( secs >= 6 )) || { echo "switches.sh: SECONDS must be >= 6 (1.5 s warm-up + 3 s read + margin)" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
latency=$(cd "$here/../../../shared/tools/latency" && pwd)
bin=${BIN_DIR:-$here/../../build/bin}
tools=$("$latency/build.sh" "${TMPDIR:-/tmp}/pigstream-latency")
frames=$tools/movement.jsonl
[[ -s $frames ]] || /usr/bin/python3 "$latency/make-frames.py" \
    "$here/../../../shared/refdata/cadop-pyCGM/Test_Files/Movement_trial.c3d" -o "$frames" >/dev/null
work=$(mktemp -d)
trap 'kill "$pid" 2>/dev/null || true; rm -rf "$work"' EXIT
if [[ $kind == relay ]]; then
    "$tools/floor-relay" --udp 0 --sub 0 --ports-file "$work/ports.json" --seconds $((secs + 20)) \
        --quiet >/dev/null 2>&1 &
else
    # shellcheck disable=SC2086
    "$bin/pigstream-server" --bind 127.0.0.1 --ingest-udp 0 --ingest-tcp 0 --subscribe-tcp 0 \
        --http 0 --ports-file "$work/ports.json" --log-level warn ${SERVER_ARGS:-} >/dev/null 2>&1 &
fi
pid=$!
for _ in $(seq 100); do [[ -s $work/ports.json ]] && break; sleep 0.05; done
"$tools/latency-probe" --ports-file "$work/ports.json" --subs "$subs" --rate 1000 --seconds "$secs" \
    --frames-file "$frames" --json >"$work/probe.json" 2>/dev/null &
probe=$!
snapshot() {  # tid name voluntary involuntary cpu-ticks, one line per thread
    for t in /proc/$pid/task/*; do
        echo "$(basename "$t") $(tr ' ' _ <"$t/comm") $(awk '/^voluntary_ctxt/ {v=$2} /^nonvoluntary_ctxt/ {n=$2} END {print v, n}' "$t/status") $(awk '{print $14 + $15}' "$t/stat")"
    done | sort
}
sleep 1.5
snapshot >"$work/a"
sleep 3
snapshot >"$work/b"
hz=$(getconf CLK_TCK)
join "$work/a" "$work/b" | awk -v hz="$hz" '{printf "thread %s %s: voluntary %.3f involuntary %.3f per frame, CPU %.1f us per frame\n", $1, $2, ($7 - $3) / 3000, ($8 - $4) / 3000, ($9 - $5) * 1e6 / hz / 3000}'
wait "$probe"
/usr/bin/python3 - "$work/probe.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
l, k, s = d["latency_us"], d["latency_kernel_rx_us"], d["send_late_us"]
print("probe: p50 %.1f p99 %.1f us; kernel receipt p50 %.1f p99 %.1f us; sender late max %.0f us; missing %d"
      % (l["p50"], l["p99"], k["p50"], k["p99"], s["max"], d["loss"]["missing"]))
PY
