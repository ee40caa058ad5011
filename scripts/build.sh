#!/usr/bin/env bash
# Configures and builds pigstream: the one build step shared by scripts/test.sh,
# scripts/run.sh and docker/Dockerfile.
#   scripts/build.sh BUILD_DIR [extra cmake -D options...] [-- targets...]
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:?usage: scripts/build.sh BUILD_DIR [cmake options] [-- targets]}
shift
opts=()
targets=()
while [ $# -gt 0 ]; do
  if [ "$1" = -- ]; then shift; targets=("$@"); break; fi
  opts+=("$1"); shift
done
have_release=0
for o in "${opts[@]+"${opts[@]}"}"; do case "$o" in -DCMAKE_BUILD_TYPE=*) have_release=1 ;; esac; done
[ $have_release = 1 ] || opts+=(-DCMAKE_BUILD_TYPE=Release)
# ccache (when installed) shares results between checkouts in different folders.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$PWD}" CCACHE_NOHASHDIR="${CCACHE_NOHASHDIR:-1}"
cmake -S . -B "$dir" -G Ninja "${opts[@]}" >/dev/null
if [ ${#targets[@]} -gt 0 ]; then
  cmake --build "$dir" -j "${PIGSTREAM_JOBS:-$(nproc)}" --target "${targets[@]}"
else
  cmake --build "$dir" -j "${PIGSTREAM_JOBS:-$(nproc)}"
fi
