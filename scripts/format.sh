#!/usr/bin/env bash
# Checks (default) or applies (--fix) clang-format on our C++ sources.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=--dry-run
[ "${1:-}" = --fix ] && mode=-i
mapfile -t files < <(git ls-files '*.cpp' '*.hpp')
[ ${#files[@]} -eq 0 ] && exit 0
clang-format $mode --Werror "${files[@]}"
