#!/usr/bin/env bash
# Acceptance against Vicon Nexus (issue 3): blanks the Nexus outputs from copies of a
# static and a trial C3D (c3d_blank.py --markers-only), runs pigstream-process on them and
# checks the output with pigcheck.py at 0.001 mm / 0.001 deg, every output required,
# no frame missing.
#   nexus_acceptance.sh BIN_DIR REFDATA STATIC TRIAL VSK [pigstream-process options...]
# STATIC, TRIAL and VSK are relative to REFDATA ($PIGSTREAM_REFDATA wins when set); the
# tools are taken from $PIGSTREAM_TOOLS, else REFDATA/../tools. Exit 77 (skip) when the
# reference data, the tools or /usr/bin/python3 with numpy are absent; under CI=true that
# is a failure instead.
set -euo pipefail
bin=$1
refdata=${PIGSTREAM_REFDATA:-$2}
static_rel=$3
trial_rel=$4
vsk_rel=$5
shift 5
tools=${PIGSTREAM_TOOLS:-$refdata/../tools}

# shellcheck source=../support/skip.sh
. "$(dirname "$0")/../support/skip.sh"
for f in "$refdata/$static_rel" "$refdata/$trial_rel" "$refdata/$vsk_rel"; do
  [ -f "$f" ] || skip "reference file $f not found (set PIGSTREAM_REFDATA)"
done
for t in c3d_blank.py pigcheck.py; do
  [ -f "$tools/$t" ] || skip "$tools/$t not found (set PIGSTREAM_TOOLS)"
done
[ -x /usr/bin/python3 ] && /usr/bin/python3 -c 'import numpy' 2>/dev/null ||
  skip "/usr/bin/python3 with numpy is needed"
[ -x "$bin/pigstream-process" ] || { echo "FAIL: $bin/pigstream-process not built" >&2; exit 1; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
/usr/bin/python3 "$tools/c3d_blank.py" --markers-only "$refdata/$static_rel" "$work/static.c3d" >/dev/null
if [ "$static_rel" = "$trial_rel" ]; then
  trial="$work/static.c3d"
else
  /usr/bin/python3 "$tools/c3d_blank.py" --markers-only "$refdata/$trial_rel" "$work/trial.c3d" >/dev/null
  trial="$work/trial.c3d"
fi
"$bin/pigstream-process" --static "$work/static.c3d" --trial "$trial" --vsk "$refdata/$vsk_rel" \
  "$@" --out "$work/out.jsonl"
head -c 400 "$work/out.jsonl"
echo
/usr/bin/python3 "$tools/pigcheck.py" --ref "$refdata/$trial_rel" --out "$work/out.jsonl" \
  --tol-mm 0.001 --tol-deg 0.001 --require joints,segments,angles --max-missing 0 --exact-angles
