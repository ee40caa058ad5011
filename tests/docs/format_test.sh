#!/usr/bin/env bash
# The tree is formatted as .clang-format says (scripts/format.sh's check).
set -euo pipefail
cd "$1"
if ! command -v clang-format >/dev/null 2>&1; then
  if [ "${CI:-}" = true ]; then echo "clang-format missing (scripts/deps.sh installs it)" >&2; exit 1; fi
  echo "SKIP: clang-format not installed"; exit 0
fi
[ -d .git ] || { echo "SKIP: not a git checkout"; exit 0; }
./scripts/format.sh
