#!/usr/bin/env bash
# packaging/pigstream.service, run as systemd would run it: the unit names a non-root user
# (created by packaging/pigstream.sysusers), a state directory and a config file; its
# ExecStart line, with the install paths mapped into a scratch root (the built server for
# /usr/local/bin/pigstream-server, packaging/config.json with free ports for the config),
# starts the server, which keeps a locked calibration in the state directory across a
# restart and exits 0 on systemd's stop signal.
#   service_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
src=$1 build=$2
unit=$src/packaging/pigstream.service
fail() { echo "FAIL: $*" >&2; exit 1; }

key() { sed -n "s/^$1=//p" "$unit" | tail -n 1; }
user=$(key User)
[ -n "$user" ] && [ "$user" != root ] || fail "User= must name a non-root user, got '$user'"
grep -Eq "^u $user " "$src/packaging/pigstream.sysusers" || fail "pigstream.sysusers does not create $user"
[ "$(key StateDirectory)" = pigstream ] || fail "StateDirectory= must be pigstream"
[ "$(key KillSignal)" = SIGTERM ] || fail "KillSignal= must be SIGTERM"
exec_start=$(key ExecStart)
read -r -a argv <<< "$exec_start"
[ "${argv[0]}" = /usr/local/bin/pigstream-server ] || fail "ExecStart runs ${argv[0]}"
[[ " $exec_start " == *" --config /etc/pigstream/config.json "* ]] || fail "ExecStart has no --config"
[[ " $exec_start " == *" --state-dir /var/lib/pigstream "* ]] || fail "ExecStart has no --state-dir"

root=$(mktemp -d)
server_pid=
trap '[ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null; rm -rf "$root"' EXIT
# What systemd provides: the state and configuration directories.
mkdir -p "$root/var/lib/pigstream" "$root/etc/pigstream"
# The packaged config, on loopback and free ports for this test.
/usr/bin/python3 - "$src/packaging/config.json" "$root/etc/pigstream/config.json" "$root/ports.json" <<'PY'
import json, sys
cfg = json.load(open(sys.argv[1]))
cfg.update(bind="127.0.0.1", ingest_udp=0, ingest_tcp=0, subscribe_tcp=0, http=0, ports_file=sys.argv[3])
json.dump(cfg, open(sys.argv[2], "w"))
PY
mapped=()
for a in "${argv[@]}"; do
  case "$a" in
    /usr/local/bin/*) a=$build/bin/${a#/usr/local/bin/} ;;
    /etc/pigstream* | /var/lib/pigstream*) a=$root$a ;;
  esac
  mapped+=("$a")
done
echo "ExecStart as run: ${mapped[*]}"

start() {
  rm -f "$root/ports.json"
  "${mapped[@]}" 2>> "$root/server.log" &
  server_pid=$!
  for _ in $(seq 100); do [ -s "$root/ports.json" ] && return 0; sleep 0.1; done
  cat "$root/server.log" >&2
  fail "the server did not start"
}
stop() {
  kill -TERM "$server_pid"
  local rc=0
  wait "$server_pid" || rc=$?
  server_pid=
  [ "$rc" = 0 ] || { cat "$root/server.log" >&2; fail "SIGTERM: exit status $rc, not 0"; }
}
port() { /usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$root/ports.json" "$1"; }

start
http=$(port http)
/usr/bin/python3 -c "import urllib.request,sys; assert urllib.request.urlopen(sys.argv[1]).status == 200" \
  "http://127.0.0.1:$http/health" || fail "/health did not answer 200"
# A calibration locked through the service lands in its state directory...
"$build/bin/pigstream-replay" --synthetic --transport tcp --max --ports-file "$root/ports.json" \
  2> "$root/replay.log" || { cat "$root/replay.log" >&2; fail "replay failed"; }
[ -f "$root/var/lib/pigstream/synthetic.calibration.json" ] || { cat "$root/server.log" >&2; fail "no calibration in the state directory"; }
stop
# ... and is there again after a restart.
start
stop
grep -q "subject synthetic: calibration loaded from $root/var/lib/pigstream/" "$root/server.log" \
  || { cat "$root/server.log" >&2; fail "the restarted server did not load the calibration"; }

if command -v systemd-analyze > /dev/null; then
  sed "s|/usr/local/bin/pigstream-server|$build/bin/pigstream-server|" "$unit" > "$root/pigstream.service"
  out=$(systemd-analyze verify --man=no "$root/pigstream.service" 2>&1) || fail "systemd-analyze verify: $out"
  [ -z "$out" ] || fail "systemd-analyze verify: $out"
fi
echo "PASS: the unit's ExecStart runs the server with its config and state directory"
