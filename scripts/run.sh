#!/usr/bin/env bash
# The main job (interfaces.md): install, build, start the server, feed it, show where to
# watch. Until the server and clients exist it only builds, and says so.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/deps.sh build
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)"
echo "run.sh: built build/bin; the server and clients are not there yet, so nothing was started." >&2
