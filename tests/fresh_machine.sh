#!/usr/bin/env bash
# The README's two commands on a bare Debian 12, as a new user runs them: makes a
# `debootstrap --variant=minbase bookworm` root, clones this checkout's HEAD into it with
# the reference data's folder (../shared) beside it, and runs, as root inside the chroot:
#   1. ./scripts/run.sh --seconds 15 --free-ports   installs only what the main job needs
#      (no test tools: no GoogleTest, no Chromium), builds, streams, stops by itself;
#   2. ./scripts/run.sh --free-ports, stopped with SIGINT as Ctrl-C does: exit 0;
#   3. ./scripts/test.sh                            installs the test tools, whole suite.
# Not part of the ctest suite: it needs the package registry, root and about 20-40 minutes
# (docs/testing.md says when to run it). Exit status: 0 when every step did what it should.
#
#   tests/fresh_machine.sh [--no-sanitize] [--keep] [--root DIR] [--mirror URL]
#     --no-sanitize  step 3 runs ./scripts/test.sh --no-sanitize (Release suite only)
#     --keep         leave the root in place (for a look inside; remove it by hand)
#     --root DIR     where to make the root (default: a new folder under /var/tmp)
#     --mirror URL   the Debian mirror (default: http://deb.debian.org/debian)
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)

test_args=()
keep=0
root=""
mirror=http://deb.debian.org/debian
while [ $# -gt 0 ]; do
  case "$1" in
    --no-sanitize) test_args+=(--no-sanitize) ;;
    --keep) keep=1 ;;
    --root) root=${2:?--root needs a folder}; shift ;;
    --mirror) mirror=${2:?--mirror needs a URL}; shift ;;
    -h|--help) sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "fresh_machine.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done

say() { echo "fresh_machine: $*" >&2; }
fail() { say "FAIL: $*"; exit 1; }

[ "$(id -u)" -eq 0 ] || fail "needs root (debootstrap, chroot, mounts)"
if ! command -v debootstrap >/dev/null; then
  say "installing debootstrap"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap >/dev/null ||
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap >/dev/null; }
fi
[ -d "$src/../shared" ] || fail "no ../shared beside the checkout (the reference data's folder)"
if [ -n "$(git -C "$src" status --porcelain --untracked-files=no)" ]; then
  say "note: uncommitted changes are not tested (the root gets a clone of HEAD)"
fi

[ -n "$root" ] || root=$(mktemp -d /var/tmp/pigstream-fresh.XXXXXX)
mkdir -p "$root"
mounted=()
cleanup() {
  local i
  for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do umount -l "${mounted[$i]}" 2>/dev/null || true; done
  if [ $keep = 0 ]; then rm -rf --one-file-system "$root"; else say "root kept at $root"; fi
}
trap cleanup EXIT

start=$(date +%s)
say "debootstrap --variant=minbase bookworm $root ($mirror)"
debootstrap --variant=minbase bookworm "$root" "$mirror" >"$root.debootstrap.log" 2>&1 ||
  { tail -20 "$root.debootstrap.log" >&2; fail "debootstrap failed"; }
rm -f "$root.debootstrap.log"

# A machine of this workplace: the same package sources and apt settings as this one,
# and a resolver. Nothing else of the host goes in.
if [ -f /etc/apt/sources.list.d/debian.sources ]; then
  cp /etc/apt/sources.list.d/debian.sources "$root/etc/apt/sources.list.d/"
  : >"$root/etc/apt/sources.list"
fi
for f in /etc/apt/apt.conf.d/99*; do [ -f "$f" ] && cp "$f" "$root/etc/apt/apt.conf.d/"; done
cp /etc/resolv.conf "$root/etc/resolv.conf"

for m in proc sys dev dev/pts; do
  mkdir -p "$root/$m"
  case $m in
    proc) mount -t proc proc "$root/proc" ;;
    sys) mount -t sysfs sys "$root/sys" ;;
    dev) mount --bind /dev "$root/dev" ;;
    dev/pts) mount --bind /dev/pts "$root/dev/pts" ;;
  esac
  mounted+=("$root/$m")
done
mkdir -p "$root/dev/shm"
mount -t tmpfs -o size=1g tmpfs "$root/dev/shm" && mounted+=("$root/dev/shm")

# The checkout as a clone of HEAD (cloned here: the bare root has no git), shared/ beside it.
mkdir -p "$root/work"
git clone --quiet --no-hardlinks "$src" "$root/work/main"
cp -a "$src/../shared" "$root/work/shared"

in_root() { chroot "$root" /usr/bin/env -i HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
  LANG=C.UTF-8 TERM=dumb bash -c "cd /work/main && $1"; }
log=$root/work

say "1. ./scripts/run.sh --seconds 15 --free-ports (bare machine: install, build, stream)"
rc=0
in_root "./scripts/run.sh --seconds 15 --free-ports" >"$log/run1.out" 2>"$log/run1.err" || rc=$?
if [ $rc -ne 0 ]; then tail -40 "$log/run1.err" >&2; fail "run.sh exited $rc"; fi
grep -q "web display:  http://127.0.0.1:[0-9]*/" "$log/run1.out" || fail "run.sh printed no display URL"
grep -q "calibration locked" "$log/run1.err" || fail "run.sh: no calibration lock"
summaries=$(grep -c "kinematics frames (.*/s)" "$log/run1.err" || true)
[ "$summaries" -ge 5 ] || fail "run.sh: only $summaries summary lines in 15 s"
grep -q "stopped cleanly" "$log/run1.err" || fail "run.sh did not stop cleanly"
for p in chromium libgtest-dev libgmock-dev libbenchmark-dev python3 clang-format nats-server clang-14; do
  if chroot "$root" dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null | grep -q '^installed$'; then
    fail "run.sh installed $p, which the main job does not need"
  fi
done
say "   ok: $summaries summary lines, no test tools installed ($(($(date +%s) - start)) s so far)"

say "2. ./scripts/run.sh --free-ports, then SIGINT"
rc=0
# perl (Essential in Debian) restores SIGINT's default disposition, which a background
# job of a non-interactive shell would otherwise inherit as ignored.
in_root "timeout --preserve-status -s INT -k 20 40 perl -e '\$SIG{INT} = \"DEFAULT\"; exec @ARGV' ./scripts/run.sh --free-ports" \
  >"$log/run2.out" 2>"$log/run2.err" || rc=$?
if [ $rc -ne 0 ]; then tail -40 "$log/run2.err" >&2; fail "run.sh exited $rc on SIGINT"; fi
grep -q "calibration locked" "$log/run2.err" || fail "run.sh (2): no calibration lock"
grep -q "stopping (signal)" "$log/run2.err" || fail "run.sh (2) was not stopped by the signal"
say "   ok: stopped on SIGINT with exit 0"

say "3. ./scripts/test.sh ${test_args[*]+"${test_args[*]}"}"
rc=0
in_root "./scripts/test.sh ${test_args[*]+"${test_args[*]}"}" >"$log/test.out" 2>&1 || rc=$?
if [ $rc -ne 0 ]; then
  grep -E "tests passed|tests failed|Failed|\*\*\*|Error" "$log/test.out" | tail -40 >&2 || true
  tail -20 "$log/test.out" >&2
  fail "test.sh exited $rc"
fi
grep -q "test.sh: all suites passed" "$log/test.out" || fail "test.sh did not report all suites passed"
grep -E "tests passed" "$log/test.out" | sed 's/^/fresh_machine:    /' >&2
say "PASS: both README commands on a bare Debian 12 in $(($(date +%s) - start)) s"
