#!/usr/bin/env bash
# Installs the Debian 12 packages pigstream needs to build and test (root, apt-get).
# Idempotent and quick when everything is present. Used by scripts/test.sh,
# scripts/run.sh and docker/Dockerfile (so the image's build steps are the tested ones).
#   scripts/deps.sh [build|test|runtime]
#     build:   what building the programs needs (scripts/run.sh, docker/Dockerfile)
#     test:    build + the test tools (scripts/test.sh; the default)
#     runtime: what the built programs need to run (the container's run stage)
# tests/fresh_machine.sh checks on a bare Debian 12 that these sets are enough.
set -euo pipefail

build_pkgs=(g++ cmake ninja-build ccache
  libboost-dev libboost-program-options-dev libeigen3-dev nlohmann-json3-dev
  libspdlog-dev libfmt-dev libnats-dev)
test_pkgs=(libgtest-dev libgmock-dev libbenchmark-dev python3 python3-numpy chromium
  curl procps clang-format git ca-certificates nats-server clang-14 libclang-rt-14-dev)
runtime_pkgs=(libspdlog1.10 libfmt9 libboost-program-options1.74.0 libnats3.4 ca-certificates)

case "${1:-test}" in
  build) want=("${build_pkgs[@]}") ;;
  test) want=("${build_pkgs[@]}" "${test_pkgs[@]}") ;;
  runtime) want=("${runtime_pkgs[@]}") ;;
  *) echo "deps.sh: unknown set '$1' (build|test|runtime)" >&2; exit 2 ;;
esac

missing=()
for p in "${want[@]}"; do
  if ! dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null | grep -q '^installed$'; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "deps.sh: installing ${missing[*]}" >&2
if [ "$(id -u)" -ne 0 ]; then
  echo "deps.sh: need root to install: ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
