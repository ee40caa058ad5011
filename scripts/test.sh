#!/usr/bin/env bash
# Installs what is missing, builds, and runs every test; the exit status is the verdict.
#   ./scripts/test.sh [--no-sanitize] [--no-fuzz] [--jobs N]
# Runs the suite twice: a Release build (build/) and an ASan+UBSan build at -O1
# (build-asan/), unless --no-sanitize or PIGSTREAM_NO_SANITIZE=1; then the libFuzzer
# targets for about a minute (tests/fuzz/run.sh: clang, build-fuzz/), unless --no-fuzz or
# PIGSTREAM_NO_FUZZ=1.
set -euo pipefail
cd "$(dirname "$0")/.."

sanitize=1
fuzz=1
jobs=$(nproc)
while [ $# -gt 0 ]; do
  case "$1" in
    --no-sanitize) sanitize=0 ;;
    --no-fuzz) fuzz=0 ;;
    --jobs) jobs="$2"; shift ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
[ "${PIGSTREAM_NO_SANITIZE:-0}" = 1 ] && sanitize=0
[ "${PIGSTREAM_NO_FUZZ:-0}" = 1 ] && fuzz=0

./scripts/deps.sh test

start=$(date +%s)
run_suite() {
  local dir=$1; shift
  echo "== build $dir ($*)"
  PIGSTREAM_JOBS=$jobs ./scripts/build.sh "$dir" "$@"
  echo "== test $dir"
  ctest --test-dir "$dir" --output-on-failure -j "$jobs" --timeout 600
}

# PIGSTREAM_BUILD_TESTS=ON: every test is configured; a missing test tool is an error.
run_suite build -DCMAKE_BUILD_TYPE=Release -DPIGSTREAM_BUILD_TESTS=ON
if [ "$sanitize" = 1 ]; then
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    run_suite build-asan -DCMAKE_BUILD_TYPE=Debug -DPIGSTREAM_SANITIZE=address,undefined -DPIGSTREAM_BUILD_TESTS=ON
fi
if [ "$fuzz" = 1 ]; then
  echo "== fuzz build-fuzz"
  ./tests/fuzz/run.sh --jobs "$jobs"
fi
echo "== test.sh: all suites passed in $(( $(date +%s) - start )) s"
