#!/usr/bin/env bash
# Results as C3D (issue 16), against an independent reader and against Nexus:
#  1. pigstream-process --out-c3d on a Nexus trial, in each processor format (intel, dec,
#     mips); pigcheck.py reads the C3D back as the reference and the JSON Lines of the same
#     run as the output: every output must agree at 0.001 mm / 0.001 deg (float32 storage).
#  2. nexus_dump writes Nexus's own outputs of the trial as JSON Lines (read with pigstream's
#     reader); pigcheck.py with pigstream's C3D as the reference and that as the output must
#     pass at 0.001 on every output: pigstream's C3D holds what Nexus computed.
#   c3d_results_acceptance.sh BIN_DIR TESTS_DIR REFDATA STATIC TRIAL VSK
# Exit 77 (skip) when the reference data, pigcheck.py or /usr/bin/python3 with numpy are
# absent; under CI=true that is a failure instead.
set -euo pipefail
bin=$1
tests=$2
refdata=${PIGSTREAM_REFDATA:-$3}
static=$refdata/$4
trial=$refdata/$5
vsk=$refdata/$6
tools=${PIGSTREAM_TOOLS:-$refdata/../tools}

# shellcheck source=../support/skip.sh
. "$(dirname "$0")/../support/skip.sh"
for f in "$static" "$trial" "$vsk"; do
  [ -f "$f" ] || skip "reference file $f not found (set PIGSTREAM_REFDATA)"
done
[ -f "$tools/pigcheck.py" ] || skip "$tools/pigcheck.py not found (set PIGSTREAM_TOOLS)"
[ -x /usr/bin/python3 ] && /usr/bin/python3 -c 'import numpy' 2>/dev/null ||
  skip "/usr/bin/python3 with numpy is needed"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
check=(--tol-mm 0.001 --tol-deg 0.001 --exact-angles --require joints,segments,angles
       --max-missing 0 --max-extra 0)
for format in intel dec mips; do
  echo "== $format: pigcheck reads pigstream's C3D to the values of its JSON Lines"
  "$bin/pigstream-process" --static "$static" --trial "$trial" --vsk "$vsk" \
    --out "$work/ours.jsonl" --out-c3d "$work/ours.$format.c3d" --c3d-format "$format"
  /usr/bin/python3 "$tools/pigcheck.py" --ref "$work/ours.$format.c3d" --out "$work/ours.jsonl" \
    "${check[@]}" | tail -1
done
echo "== Nexus's outputs (nexus_dump) against pigstream's C3D"
"$tests/nexus_dump" "$trial" > "$work/nexus.jsonl"
/usr/bin/python3 "$tools/pigcheck.py" --ref "$work/ours.intel.c3d" --out "$work/nexus.jsonl" \
  "${check[@]}"
