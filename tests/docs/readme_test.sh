#!/usr/bin/env bash
# Runs the README's commands as a user would: every ```sh block, in order, from a source
# root whose build/ is the build under test and whose ../shared is the reference data's
# parent. Also checks that each Quick-start (```bash) command is what CI runs.
#   readme_test.sh SOURCE_DIR BUILD_DIR REFDATA_DIR
set -euo pipefail
src=$1 build=$2 refdata=$3
readme="$src/README.md"

# Quick start: each command must be run by .ci/run or have a test that runs it.
while IFS= read -r cmd; do
  [ -n "$cmd" ] || continue
  if ! grep -rqF -- "${cmd#./}" "$src/.ci/run" "$src/tests" --include='*' 2>/dev/null; then
    echo "README command not exercised by .ci/run or any test: $cmd" >&2
    exit 1
  fi
done < <(awk '/^```bash$/{on=1;next} /^```$/{on=0} on' "$readme")

if [ ! -d "$refdata" ] || [ ! -x /usr/bin/python3 ]; then
  if [ "${CI:-}" = true ]; then echo "reference data missing at $refdata (required under CI)" >&2; exit 1; fi
  echo "SKIP: reference data not found at $refdata (set PIGSTREAM_REFDATA)"; exit 0
fi

work=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
mkdir -p "$work/root/src"
ln -s "$(cd "$refdata/.." && pwd)" "$work/root/shared"
ln -s "$build" "$work/root/src/build"
for d in clients scripts; do ln -s "$src/$d" "$work/root/src/$d"; done

n=0
while IFS= read -r -d '' block; do
  n=$((n + 1))
  printf '%s\n' "$block" > "$work/block$n.sh"
  echo "== README block $n"
  cat "$work/block$n.sh"
  if ! (cd "$work/root/src" && PIGSTREAM_REFDATA="$(cd "$refdata" && pwd)" timeout 300 bash -euo pipefail -m "$work/block$n.sh"); then
    echo "README block $n failed" >&2
    exit 1
  fi
done < <(awk '/^```sh$/{on=1;buf="";next} /^```$/{if(on){printf "%s%c", buf, 0}; on=0; next} on{buf=buf $0 "\n"}' "$readme")
[ "$n" -gt 0 ] || { echo "no runnable README blocks found" >&2; exit 1; }
echo "README: $n blocks ran"
