#!/usr/bin/env bash
# Brings docker/compose.yaml's site up and checks a takeover on it (docs/scaling.md,
# "Measured takeover"): builds the images (Debian packages only), makes marker frames with
# the image's own pigstream-replay --synthetic, starts NATS and pigstream-a/-b (--profile
# site), publishes the frames to NATS from the host (127.0.0.1:4222) with
# docker/site_probe.py, `docker kill`s the server that serves the subject, measures when the
# other one's kinematics arrive, restarts the killed one and checks it rejoins; then the
# single-server default service once. Prints the figures with the date and load.
#   docker/site_check.sh   (SITE_RUNS=3 takeovers; SITE_KEEP=1 leaves it up; SITE_BUILD=0
#                           uses the images already built instead of building them)
# Manual, not in CI: CI has no Docker engine. Without a reachable engine it says so and
# exits 0. Needs python3 on the host, and `docker compose` or docker-compose (v1).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! docker info >/dev/null 2>&1; then
  echo "site_check: no Docker engine reachable: nothing checked (a manual check, not run in CI)"
  exit 0
fi
if docker compose version >/dev/null 2>&1; then
  compose=(docker compose)
elif command -v docker-compose >/dev/null; then
  compose=(docker-compose)
else
  echo "site_check: neither 'docker compose' nor docker-compose is installed" >&2
  exit 1
fi
project=${SITE_PROJECT:-pigstream-site}
dc=("${compose[@]}" -p "$project" -f docker/compose.yaml --profile site)
runs=${SITE_RUNS:-3}
work=$(mktemp -d)
cleanup() {
  if [ "${SITE_KEEP:-0}" != 1 ]; then "${dc[@]}" down -v >/dev/null 2>&1 || true; fi
  rm -rf "$work"
}
trap cleanup EXIT
say() { echo "site_check: $*" >&2; }

# The builds run with the host's network, so that they reach the Debian mirror on an engine
# without a default bridge too; the classic builder unless DOCKER_BUILDKIT says otherwise.
export DOCKER_BUILDKIT=${DOCKER_BUILDKIT:-0}
if [ "${SITE_BUILD:-1}" = 1 ]; then
  say "building the images (pigstream: a full build of the programs; slow the first time)"
  docker build --network host -q -f docker/nats.Dockerfile -t pigstream-nats docker >/dev/null
  docker build --network host -q -f docker/Dockerfile -t pigstream . >/dev/null
else
  say "SITE_BUILD=0: using the images pigstream and pigstream-nats as they are"
fi

say "marker frames: pigstream-replay --synthetic into a server inside the image"
docker run --rm --network none --entrypoint bash pigstream -c '
  pigstream-server 2>/dev/null &
  pigstream-record --parts markers --subject SYN --out /tmp/m.jsonl 2>/dev/null &
  rec=$!
  pigstream-replay --synthetic --subject SYN --connect-timeout 10 >/dev/null 2>&1
  sleep 1; kill -INT $rec; wait $rec; cat /tmp/m.jsonl' >"$work/markers.jsonl"
say "$(grep -c '"type":"markers"' "$work/markers.jsonl") marker frames"

say "starting the site: nats, pigstream-a, pigstream-b"
"${dc[@]}" up -d nats pigstream-a pigstream-b >&2
healthy() { curl -fsS "http://127.0.0.1:$1/health" >/dev/null 2>&1; }
wait_healthy() {
  for _ in $(seq 100); do healthy "$1" && return 0; sleep 0.2; done
  say "the server on 127.0.0.1:$1 did not answer /health"
  "${dc[@]}" logs >&2
  return 1
}
wait_healthy 9973
wait_healthy 10073
ids=$("${dc[@]}" ps -q nats pigstream-a pigstream-b | tr '\n' ' ')
say "up: $ids"

fail=0
for run in $(seq "$runs"); do
  subject="SITE$run"
  kill_a="docker kill $("${dc[@]}" ps -q pigstream-a) >/dev/null"
  kill_b="docker kill $("${dc[@]}" ps -q pigstream-b) >/dev/null"
  if ! result=$(python3 docker/site_probe.py --nats 127.0.0.1:4222 --markers "$work/markers.jsonl" \
    --subject "$subject" --server pigstream-a=http://127.0.0.1:9973 \
    --server pigstream-b=http://127.0.0.1:10073 --kill "pigstream-a=$kill_a" \
    --kill "pigstream-b=$kill_b"); then
    fail=1
  fi
  echo "run $run: $result (load: $(cut -d' ' -f1-3 /proc/loadavg))"
  killed=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["killed"])' "$result")
  say "restarting $killed"
  "${dc[@]}" up -d "$killed" >&2
  port=9973
  [ "$killed" = pigstream-b ] && port=10073
  wait_healthy $port
  # It rejoins the site: it lists the subject with the server that took it over.
  for _ in $(seq 50); do
    listed=$(curl -fsS "http://127.0.0.1:$port/api/subjects" || true)
    case "$listed" in *"\"name\":\"$subject\""*) break ;; esac
    sleep 0.2
  done
  echo "run $run: $killed restarted; its GET /api/subjects: $listed"
done

say "the default single-server service"
"${dc[@]}" up -d pigstream >&2
wait_healthy 9873
echo "default service: /health $(curl -fsS http://127.0.0.1:9873/health)"
echo "date $(date -u '+%Y-%m-%d %H:%M UTC'); $(uptime)"
exit $fail
