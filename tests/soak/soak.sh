#!/usr/bin/env bash
# Soak test of the real pigstream-server (docs/soak.md): several synthetic subjects at
# 1000 Hz, one bridge that disconnects and reconnects, TCP and WebSocket subscribers joining
# and leaving (some vanish with SIGKILL), and one idle subject that never streams. Samples the
# server's RSS, open fds and CPU from /proc every second, prints them, and fails on growth.
#   tests/soak/soak.sh [--seconds S] [--bin DIR] [--subjects N] [--series FILE] [--no-idle]
# Defaults: 30 s, build/bin, 3 streaming subjects + the reconnecting bridge + the idle
# subject (--no-idle leaves it out: subscribers then only reach subjects that stream).
# The rules (exit 1 when one breaks):
#   RSS:  the median of the last 10% of samples <= the median of the 10% after the warm-up
#         (the first max(5 s, 20%) of the run) x 1.10 + 4 MiB;
#   fds:  once every client has stopped (3 s to settle), back to the count before any client;
#   CPU:  the server's CPU time per frame taken in over the last 25% <= 2x that over the 25%
#         after the warm-up (a cost that grows with time, not the load of the machine);
#   flow: frames in >= 20% of what the bridges sent at 1000 Hz, and subscribers received
#         kinematics; the server answers /health at the end and never exited.
set -euo pipefail
cd "$(dirname "$0")/../.."

seconds=30
bin=build/bin
subjects=3
series=""
idle=1
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift ;;
    --bin) bin="$2"; shift ;;
    --subjects) subjects="$2"; shift ;;
    --series) series="$2"; shift ;;
    --no-idle) idle=0 ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    *) echo "soak: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
for p in pigstream-server pigstream-replay pigstream-record; do
  [ -x "$bin/$p" ] || { echo "soak: $bin/$p not built" >&2; exit 2; }
done
command -v curl >/dev/null || { echo "soak: curl not found (scripts/deps.sh test installs it)" >&2; exit 2; }

tmp=$(mktemp -d "${TMPDIR:-/tmp}/pigstream-soak.XXXXXX")
loops=()
server=""
cleanup() {
  for l in "${loops[@]+"${loops[@]}"}"; do kill -TERM "$l" 2>/dev/null || true; done
  for l in "${loops[@]+"${loops[@]}"}"; do wait "$l" 2>/dev/null || true; done
  if [ -n "$server" ]; then kill -TERM "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT

"$bin/pigstream-server" --bind 127.0.0.1 --ingest-udp 0 --ingest-tcp 0 --subscribe-tcp 0 --http 0 \
  --ports-file "$tmp/ports.json" --state-dir "$tmp/state" --log-level warn 2>"$tmp/server.log" &
server=$!
for _ in $(seq 100); do [ -s "$tmp/ports.json" ] && break; sleep 0.1; done
[ -s "$tmp/ports.json" ] || { echo "soak: the server wrote no ports file" >&2; cat "$tmp/server.log" >&2; exit 1; }
port() { sed -n "s/.*\"$1\":\([0-9]*\).*/\1/p" "$tmp/ports.json"; }
http=$(port http)
api="http://127.0.0.1:$http"

# --- sampling (/proc) --------------------------------------------------------------------
tck=$(getconf CLK_TCK)
cpu_ticks() { awk '{ print $14 + $15 }' "/proc/$server/stat"; }
rss_kb() { awk '/^VmRSS:/ { print $2 }' "/proc/$server/status"; }
fds() { find "/proc/$server/fd" -mindepth 1 -maxdepth 1 | wc -l; }
frames_in() {
  curl -fsS --max-time 2 "$api/metrics" 2>/dev/null |
    awk '/^pigstream_frames_in_total/ { s += $NF } END { printf "%d\n", s }'
}

sleep 0.5
fds_baseline=$(fds)
# The idle subject: created, configured, never streams (subscribers of "all" still see it).
if [ "$idle" = 1 ]; then
  curl -fsS -X PUT --data '{"LShoulderOffset":45}' "$api/api/subjects/soak_idle/measurements" >/dev/null ||
    { echo "soak: could not create the idle subject" >&2; exit 1; }
fi

# --- clients -------------------------------------------------------------------------------
replay=("$bin/pigstream-replay" --synthetic --speed 10 --loop --ports-file "$tmp/ports.json")
for i in $(seq 1 "$subjects"); do
  transport=udp
  [ $((i % 2)) = 0 ] && transport=tcp
  "${replay[@]}" --transport "$transport" --subject "soak$i" >/dev/null 2>"$tmp/replay$i.log" &
  loops+=($!)
done
# The reconnecting bridge: TCP, stopped every 3-6 s (SIGTERM or SIGKILL), started again.
(
  n=0
  child=""
  trap 'kill -KILL $child 2>/dev/null; exit 0' TERM
  while true; do
    "${replay[@]}" --transport tcp --subject soak_bridge >/dev/null 2>>"$tmp/bridge.log" &
    child=$!
    sleep $((3 + RANDOM % 4))
    if [ $((n % 2)) = 0 ]; then kill -TERM "$child"; else kill -KILL "$child"; fi
    wait "$child" 2>/dev/null || true
    n=$((n + 1))
    echo "$n" >"$tmp/bridge.restarts"
  done
) &
loops+=($!)
# Subscribers joining and leaving: TCP and WebSocket, each stays 0.3-1 s, then leaves with
# SIGTERM (a clean close) or, every third, vanishes with SIGKILL.
subscriber_loop() {
  local name=$1 n=0 child="" out="$tmp/sub_$1.jsonl"
  trap 'kill -KILL $child 2>/dev/null; exit 0' TERM
  while true; do
    local args=(--ports-file "$tmp/ports.json" --out "$out" --seconds 5 --connect-timeout 2)
    case "$name" in ws*) args+=(--ws "ws://127.0.0.1:$http/ws") ;; esac
    case $((n % 3)) in
      0) args+=(--parts angles) ;;
      1) args+=(--subject "soak1,soak_idle") ;;
      2) ;;
    esac
    rm -f "$out"
    "$bin/pigstream-record" "${args[@]}" 2>/dev/null &
    child=$!
    sleep "0.$((3 + RANDOM % 7))"
    if [ $((n % 3)) = 2 ]; then kill -KILL "$child" 2>/dev/null; else kill -TERM "$child" 2>/dev/null; fi
    wait "$child" 2>/dev/null || true
    n=$((n + 1))
    if [ -s "$out" ]; then echo "$n" >"$tmp/received.$name"; fi
    echo "$n" >"$tmp/sessions.$name"
  done
}
for name in tcp1 tcp2 ws1 ws2; do
  subscriber_loop "$name" &
  loops+=($!)
done

# --- the run -------------------------------------------------------------------------------
samples="$tmp/series.tsv"
printf 't_s\trss_kb\tfds\tcpu_pct\tframes_in\n' >"$samples"
start=$(date +%s.%N)
prev_ticks=$(cpu_ticks)
prev_t=$start
echo "soak: server pid $server, ${seconds} s, $subjects subjects + bridge at 1000 Hz, baseline fds $fds_baseline"
while true; do
  sleep 1
  kill -0 "$server" 2>/dev/null || { echo "soak: FAIL: the server exited" >&2; cat "$tmp/server.log" >&2; exit 1; }
  now=$(date +%s.%N)
  ticks=$(cpu_ticks)
  line=$(awk -v t="$now" -v s="$start" -v p="$prev_t" -v dt="$ticks" -v pt="$prev_ticks" -v hz="$tck" \
    -v rss="$(rss_kb)" -v f="$(fds)" -v fi="$(frames_in)" \
    'BEGIN { printf "%.1f\t%d\t%d\t%.1f\t%d", t - s, rss, f, 100 * (dt - pt) / hz / (t - p), fi }')
  printf '%s\t%s\n' "$line" "$ticks" >>"$samples.raw"
  printf '%s\n' "$line" >>"$samples"
  prev_ticks=$ticks
  prev_t=$now
  awk -F'\t' '{ printf "soak: t=%6.1fs rss=%6.1f MiB fds=%4d cpu=%5.1f%% frames_in=%d\n", $1, $2 / 1024, $3, $4, $5 }' <<<"$line"
  awk -v t="$now" -v s="$start" -v d="$seconds" 'BEGIN { exit !(t - s >= d) }' && break
done
elapsed=$(awk -v t="$(date +%s.%N)" -v s="$start" 'BEGIN { printf "%.1f", t - s }')

# Stop every client, let the server close their sessions, count fds again.
for l in "${loops[@]}"; do kill -TERM "$l" 2>/dev/null || true; done
for l in "${loops[@]}"; do wait "$l" 2>/dev/null || true; done
loops=()
sleep 3
fds_end=$(fds)
health=$(curl -fsS --max-time 5 "$api/health" || echo "no answer")
total_in=$(frames_in)
[ -n "$series" ] && cp "$samples" "$series"

# --- the verdict ---------------------------------------------------------------------------
fail=0
verdict() { echo "soak: $1"; case "$1" in FAIL*) fail=1 ;; esac; }
read -r n_samples warm rss_warm rss_end cpu_warm cpu_end < <(awk -F'\t' -v d="$seconds" -v tck="$tck" '
  function median(a, n,   i, j, t) {
    for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (a[j] < a[i]) { t = a[i]; a[i] = a[j]; a[j] = t }
    return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2
  }
  { t[NR] = $1; rss[NR] = $2; fi[NR] = $5; ticks[NR] = $6 }
  END {
    n = NR; warm = d * 0.2; if (warm < 5) warm = 5
    tail = d * 0.1; if (tail < 2) tail = 2
    quarter = (d - warm) / 4
    for (i = 1; i <= n; i++) {
      if (t[i] >= warm && t[i] < warm + tail) w[++nw] = rss[i]
      if (t[i] >= d - tail) e[++ne] = rss[i]
      if (t[i] >= warm && t[i] <= warm + quarter) { if (!a0) a0 = i; a1 = i }
      if (t[i] >= d - quarter) { if (!b0) b0 = i; b1 = i }
    }
    # A window needs two samples: under heavy load the sampler may see only one in it.
    if (a0 && a1 == a0 && a0 < n) a1 = a0 + 1
    if (b1 && b0 == b1 && b0 > 1) b0 = b1 - 1
    cw = (fi[a1] > fi[a0]) ? (ticks[a1] - ticks[a0]) / tck / (fi[a1] - fi[a0]) * 1e6 : -1
    ce = (fi[b1] > fi[b0]) ? (ticks[b1] - ticks[b0]) / tck / (fi[b1] - fi[b0]) * 1e6 : -1
    printf "%d %.1f %d %d %.2f %.2f\n", n, warm, nw ? median(w, nw) : 0, ne ? median(e, ne) : 0, cw, ce
  }' "$samples.raw")
awk -F'\t' 'NR > 1 { if (!min || $2 < min) min = $2; if ($2 > max) max = $2; c += $4; n++ }
  END { printf "soak: %d samples: rss %.1f..%.1f MiB, mean cpu %.1f%%\n", n, min / 1024, max / 1024, c / n }' "$samples"
rss_limit=$(( rss_warm * 110 / 100 + 4096 ))
msg="RSS after warm-up ${rss_warm} kB, at the end ${rss_end} kB (limit ${rss_limit} kB)"
if [ "$rss_end" -le "$rss_limit" ]; then verdict "ok: $msg"; else verdict "FAIL: $msg"; fi
msg="fds before the clients $fds_baseline, after they stopped $fds_end"
if [ "$fds_end" -le "$fds_baseline" ]; then verdict "ok: $msg"; else verdict "FAIL: $msg"; ls -l "/proc/$server/fd" >&2; fi
msg="CPU per frame in after warm-up ${cpu_warm} us, at the end ${cpu_end} us (limit 2x)"
if awk -v w="$cpu_warm" -v e="$cpu_end" 'BEGIN { exit !(w > 0 && e > 0 && e <= 2 * w) }'; then
  verdict "ok: $msg"
else
  verdict "FAIL: $msg"
fi
sent_rate=$(( (subjects + 1) * 1000 ))
msg="frames in $total_in in ${elapsed} s ($(awk -v f="$total_in" -v e="$elapsed" -v r="$sent_rate" 'BEGIN { printf "%.0f/s of %d/s sent", f / e, r }'))"
if awk -v f="$total_in" -v e="$elapsed" -v r="$sent_rate" 'BEGIN { exit !(f >= 0.2 * r * e) }'; then
  verdict "ok: $msg"
else
  verdict "FAIL: $msg"
fi
count() { cat "$tmp"/$1.$2* 2>/dev/null | awk '{ s += $1 } END { print s + 0 }'; }
msg="subscribers: tcp $(count sessions tcp) sessions, ws $(count sessions ws); bridge restarts $(cat "$tmp/bridge.restarts" 2>/dev/null || echo 0)"
if [ "$(count received tcp)" -gt 0 ] && [ "$(count received ws)" -gt 0 ]; then
  verdict "ok: $msg, both received data"
else
  verdict "FAIL: $msg, no data received over tcp or ws"
fi
case "$health" in *'"status":"ok"'*) verdict "ok: /health $health" ;; *) verdict "FAIL: /health: $health" ;; esac
if grep -qiE 'critical|\[error\]' "$tmp/server.log"; then
  echo "soak: server log errors:" && grep -iE 'critical|\[error\]' "$tmp/server.log" | sort | uniq -c | head -5
fi
exit $fail
