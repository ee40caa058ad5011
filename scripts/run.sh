#!/usr/bin/env bash
# The main job (interfaces.md): installs what is missing, builds (Release, build/), starts
# pigstream-server on 127.0.0.1, feeds it the synthetic subject (or a C3D trial with its
# static): calibration, lock, live trial in a loop; prints where to watch and a summary
# line per second; Ctrl-C stops everything cleanly (exit 0).
#
#   ./scripts/run.sh [--seconds N] [--free-ports] [--speed X] [--transport udp|tcp]
#                    [TRIAL.c3d --static STATIC.c3d [other pigstream-replay options...]]
#
#   --seconds N    stop by itself after N seconds of streaming (for tests)
#   --free-ports   let the server take free ports instead of 9870-9873
#   PIGSTREAM_BUILD_DIR=DIR   use an existing build in DIR: skip the package and build steps
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=""
free_ports=0
replay_args=()
have_file=0
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds)
      [ $# -ge 2 ] || { echo "run.sh: --seconds needs a number" >&2; exit 2; }
      [[ "$2" =~ ^[0-9]+$ ]] && [ "$2" -gt 0 ] || { echo "run.sh: --seconds must be a positive integer, not '$2'" >&2; exit 2; }
      seconds=$2; shift ;;
    --free-ports) free_ports=1 ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) replay_args+=("$1") ;;  # a replay option (its value follows as a plain word)
    *)
      # The first plain word that is not an option's value is the trial file.
      prev=""
      [ ${#replay_args[@]} -gt 0 ] && prev=${replay_args[${#replay_args[@]}-1]}
      if [ $have_file = 0 ] && ! [[ "$prev" =~ ^--(static|speed|transport|subject|vsk|measure|marker-diameter|head-offset|progression|from|to|map|rate|loops|host|port|http-port)$ ]]; then
        [ -r "$1" ] || { echo "run.sh: cannot read '$1'" >&2; exit 2; }
        have_file=1
      fi
      replay_args+=("$1") ;;
  esac
  shift
done

if [ -n "${PIGSTREAM_BUILD_DIR:-}" ]; then
  build=$PIGSTREAM_BUILD_DIR
  echo "run.sh: using the existing build in $build (PIGSTREAM_BUILD_DIR)" >&2
else
  ./scripts/deps.sh build
  echo "run.sh: building (Release) in build/" >&2
  ./scripts/build.sh build -- pigstream-server pigstream-replay pigstream-record
  build=build
fi
bin=$build/bin
for p in pigstream-server pigstream-replay pigstream-record; do
  [ -x "$bin/$p" ] || { echo "run.sh: $bin/$p is missing (build failed?)" >&2; exit 1; }
done

work=$(mktemp -d "${TMPDIR:-/tmp}/pigstream-run.XXXXXX")
server_pid="" replay_pid="" record_pid=""
stopping=0
cleanup() {
  [ $stopping = 1 ] && return
  stopping=1
  # Feeder first, then the subscriber (it writes its final summary), then the server.
  for pid in $replay_pid $record_pid $server_pid; do
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
  rm -rf "$work"
}
on_signal() {
  echo >&2
  echo "run.sh: stopping (signal)" >&2
  cleanup
  exit 0
}
trap on_signal INT TERM
trap cleanup EXIT

ports=(--ingest-udp 9870 --ingest-tcp 9871 --subscribe-tcp 9872 --http 9873)
[ $free_ports = 1 ] && ports=(--ingest-udp 0 --ingest-tcp 0 --subscribe-tcp 0 --http 0)
"$bin/pigstream-server" --bind 127.0.0.1 "${ports[@]}" --ports-file "$work/ports.json" 2>"$work/server.log" &
server_pid=$!
for _ in $(seq 150); do
  [ -s "$work/ports.json" ] && break
  if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "run.sh: pigstream-server did not start:" >&2
    cat "$work/server.log" >&2
    [ $free_ports = 0 ] && echo "run.sh: (ports 9870-9873 busy? try --free-ports)" >&2
    exit 1
  fi
  sleep 0.1
done
[ -s "$work/ports.json" ] || { echo "run.sh: pigstream-server wrote no ports file in 15 s" >&2; cat "$work/server.log" >&2; exit 1; }
port_of() { sed -n "s/.*\"$1\":\([0-9]*\).*/\1/p" "$work/ports.json"; }
http=$(port_of http)
sub=$(port_of subscribe_tcp)

echo "pigstream is running (server pid $server_pid, log $work/server.log)"
echo "  web display:  http://127.0.0.1:$http/"
echo "  subscribers:  tcp 127.0.0.1:$sub (JSON lines), ws://127.0.0.1:$http/ws"
echo "  control API:  http://127.0.0.1:$http/api/subjects   metrics: http://127.0.0.1:$http/metrics"
if [ $have_file = 1 ]; then
  echo "  feeding:      ${replay_args[*]} (calibration, lock, trial in a loop)"
else
  echo "  feeding:      the synthetic subject (calibration, lock, trial in a loop)"
fi
echo "Ctrl-C stops."

# The summary: a subscriber that logs a line per second (and discards the frames).
"$bin/pigstream-record" --ports-file "$work/ports.json" --summary-every 1 --out /dev/null \
  2> >(sed -u 's/^/  /' >&2) &
record_pid=$!

if [ $have_file = 1 ]; then
  "$bin/pigstream-replay" "${replay_args[@]}" --loop --ports-file "$work/ports.json" 2> >(sed -u 's/^/  /' >&2) &
else
  "$bin/pigstream-replay" --synthetic "${replay_args[@]}" --loop --ports-file "$work/ports.json" \
    2> >(sed -u 's/^/  /' >&2) &
fi
replay_pid=$!

start=$(date +%s)
while true; do
  sleep 0.5
  if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "run.sh: pigstream-server exited; its log:" >&2
    tail -20 "$work/server.log" >&2
    exit 1
  fi
  if ! kill -0 "$replay_pid" 2>/dev/null; then
    rc=0
    wait "$replay_pid" || rc=$?
    if [ $rc -ne 0 ]; then
      echo "run.sh: pigstream-replay failed (exit $rc)" >&2
      exit 1
    fi
    echo "run.sh: the replay ended" >&2
    break
  fi
  if [ -n "$seconds" ] && [ $(( $(date +%s) - start )) -ge "$seconds" ]; then
    echo "run.sh: $seconds s elapsed, stopping" >&2
    break
  fi
done
cleanup
echo "run.sh: stopped cleanly" >&2
exit 0
