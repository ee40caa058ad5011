#!/usr/bin/env bash
# Measures the takeover after SIGKILL natively, with the default lease (docs/scaling.md,
# "Measured takeover"): a real nats-server -js, two pigstream-server --nats (ids A and B,
# --nats-lease-ttl-ms as given, default the server's 3000), docker/site_probe.py as the
# bridge (100 frames/s on NATS) and stopwatch, RUNS times (the killed server is started
# again before the next run). A measurement, not a test: not run by ctest.
#   tests/nats/takeover_measure.sh BUILD_DIR [RUNS] [extra pigstream-server flags...]
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:?usage: tests/nats/takeover_measure.sh BUILD_DIR [RUNS] [server flags]}
runs=${2:-5}
shift $(($# >= 2 ? 2 : 1))
bin="$build/bin"
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

nats_port=$(free_port)
nats-server -js -a 127.0.0.1 -p "$nats_port" -sd "$work/js" -l "$work/nats.log" &
pids+=($!)

declare -A pid http
start() {  # start ID [flags...]
  local id=$1
  shift
  rm -f "$work/$id.ports" "$work/$id.log"
  "$bin/pigstream-server" --ingest-udp 0 --ingest-tcp 0 --subscribe-tcp 0 --http 0 \
    --ports-file "$work/$id.ports" --nats "nats://127.0.0.1:$nats_port" --nats-id "$id" "$@" \
    2>"$work/$id.log" &
  pid[$id]=$!
  pids+=($!)
  for _ in $(seq 100); do [ -s "$work/$id.ports" ] && break; sleep 0.1; done
  http[$id]=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["http"])' "$work/$id.ports")
  for _ in $(seq 100); do grep -q "JetStream ready" "$work/$id.log" && return 0; sleep 0.1; done
  echo "takeover_measure: server $id not ready" >&2
  cat "$work/$id.log" >&2
  exit 1
}
extra=("$@")
start_server() { start "$1" "${extra[@]+"${extra[@]}"}"; }

# Marker frames: the synthetic session recorded through a server without NATS.
"$bin/pigstream-server" --ingest-udp 0 --ingest-tcp 0 --subscribe-tcp 0 --http 0 \
  --ports-file "$work/syn.ports" 2>/dev/null &
syn=$!
pids+=($syn)
for _ in $(seq 100); do [ -s "$work/syn.ports" ] && break; sleep 0.1; done
"$bin/pigstream-record" --ports-file "$work/syn.ports" --parts markers --subject SYN \
  --out "$work/markers.jsonl" 2>/dev/null &
rec=$!
"$bin/pigstream-replay" --synthetic --subject SYN --ports-file "$work/syn.ports" >/dev/null 2>&1
sleep 1
kill -INT $rec
wait $rec || true
kill $syn

start_server A
start_server B
echo "takeover_measure: $(date -u '+%Y-%m-%d %H:%M UTC'), flags: ${extra[*]:-(defaults)}"
for run in $(seq "$runs"); do
  result=$(python3 docker/site_probe.py --nats "127.0.0.1:$nats_port" \
    --markers "$work/markers.jsonl" --subject "T$run" \
    --server "A=http://127.0.0.1:${http[A]}" --server "B=http://127.0.0.1:${http[B]}" \
    --kill "A=kill -KILL ${pid[A]}" --kill "B=kill -KILL ${pid[B]}")
  echo "run $run: $result (load: $(cut -d' ' -f1-3 /proc/loadavg))"
  killed=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["killed"])' "$result")
  start_server "$killed"
done
