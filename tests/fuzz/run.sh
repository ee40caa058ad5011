#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz, docs/fuzzing.md) with clang in their own build
# directory and runs each for a bounded time, N at once; exit 1 if any target finds a crash,
# a leak, a sanitizer report or a broken property (the input is kept in DIR/fuzz-artifacts).
#   tests/fuzz/run.sh [--seconds S] [--jobs N] [--build DIR] [--only "markers c3d ..."]
#                     [--keep-corpus] [--nice]
# Defaults: 10 s per target, 2 at once (about a minute for the ten), build-fuzz/, a fresh
# corpus per run. Seeds: tests/fuzz/seeds/<target>/ plus those pigstream-fuzz-seeds makes
# from PIGSTREAM_REFDATA (default ../shared/refdata). Without clang++-14 the targets are
# skipped with a message, an error under CI=true (scripts/deps.sh test installs it).
set -euo pipefail
cd "$(dirname "$0")/../.."

seconds=10
jobs=2
dir=build-fuzz
only=""
keep=0
nice_cmd=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift ;;
    --jobs) jobs="$2"; shift ;;
    --build) dir="$2"; shift ;;
    --only) only="$2"; shift ;;
    --keep-corpus) keep=1 ;;
    --nice) nice_cmd=(nice -n 19) ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "fuzz: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done

in_ci() { [ "${CI:-}" = true ]; }
cxx=${PIGSTREAM_FUZZ_CXX:-clang++-14}
if ! command -v "$cxx" >/dev/null 2>&1; then
  msg="fuzz: $cxx not found: the fuzz targets are not built or run (scripts/deps.sh test installs clang-14 and libclang-rt-14-dev)"
  if in_ci; then echo "$msg" >&2; exit 1; fi
  echo "$msg: skipped" >&2
  exit 0
fi

start=$(date +%s)
# Only core, protocol and the fuzz targets are built (PIGSTREAM_FUZZ=ON); Debug keeps asserts.
"${nice_cmd[@]}" ./scripts/build.sh "$dir" -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_COMPILER="$cxx" \
  -DPIGSTREAM_FUZZ=ON -DPIGSTREAM_BUILD_TESTS=OFF -- fuzz
echo "== fuzz: built in $(( $(date +%s) - start )) s"

refdata=${PIGSTREAM_REFDATA:-../shared/refdata}
seeds="$dir/fuzz-seeds"
rm -rf "$seeds"
mkdir -p "$seeds"
if [ -d "$refdata" ]; then
  "$dir/bin/pigstream-fuzz-seeds" "$refdata" "$seeds"
elif in_ci; then
  echo "fuzz: reference data not found at $refdata (set PIGSTREAM_REFDATA); required under CI=true" >&2
  exit 1
else
  echo "fuzz: reference data not found at $refdata (set PIGSTREAM_REFDATA): only the committed seeds are used" >&2
fi

targets=()
for bin in "$dir"/bin/fuzz_*; do
  t=${bin##*/fuzz_}
  if [ -z "$only" ] || [[ " $only " == *" $t "* ]]; then targets+=("$t"); fi
done
[ ${#targets[@]} -gt 0 ] || { echo "fuzz: no targets built in $dir/bin" >&2; exit 1; }

logs="$dir/fuzz-logs"
artifacts="$dir/fuzz-artifacts"
mkdir -p "$logs" "$artifacts"
run_one() {
  local t=$1 corpus="$dir/fuzz-corpus/$1"
  [ "$keep" = 1 ] || rm -rf "$corpus"
  mkdir -p "$corpus" "$seeds/$t" tests/fuzz/seeds/"$t"
  local rc=0
  "${nice_cmd[@]}" "$dir/bin/fuzz_$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$artifacts/$t-" \
    "$corpus" tests/fuzz/seeds/"$t" "$seeds/$t" >"$logs/$t.log" 2>&1 || rc=$?
  echo "$rc" >"$logs/$t.rc"
}
echo "== fuzz: ${#targets[@]} targets, ${seconds} s each, $jobs at once"
for t in "${targets[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  run_one "$t" &
done
wait

failed=0
for t in "${targets[@]}"; do
  rc=$(cat "$logs/$t.rc")
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$logs/$t.log" | tail -1)
  done_line=$(grep -E '^#[0-9]+[[:space:]]+DONE' "$logs/$t.log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\) ft: \([0-9]*\) corp: \([0-9]*\)\/\([^ ]*\).*/cov \1 ft \2 corpus \3 (\4)/p' <<<"$done_line")
  if [ "$rc" = 0 ]; then
    printf 'fuzz: %-15s ok    %10s execs  %s\n' "$t" "${execs:-?}" "${cov:-?}"
  else
    failed=1
    printf 'fuzz: %-15s FAILED (exit %s), log %s\n' "$t" "$rc" "$logs/$t.log"
    grep -E 'ERROR|SUMMARY|property broken|Test unit written|runtime error' "$logs/$t.log" | head -8 | sed 's/^/    /'
  fi
done
echo "== fuzz: done in $(( $(date +%s) - start )) s"
exit $failed
