#!/usr/bin/env bash
# Installs what rmorph needs on Debian 12 (bookworm) and nothing that is already there: the Debian
# packages below with apt, and the page's and tests' npm packages (package-lock.json) with `npm ci`.
# Idempotent; safe to run before every build. Uses sudo when not run as root.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

packages=(
  build-essential cmake make git ca-certificates
  libeigen3-dev libtinygltf-dev nlohmann-json3-dev libstb-dev libdraco-dev draco
  libcli11-dev catch2 libtinyobjloader-dev libbenchmark-dev libhdf5-dev libmeshoptimizer-dev
  emscripten
  clang-14 libclang-rt-14-dev
  chromium
)
# Benchmark-only peers, opt-in (`tools/setup.sh --bench` or RMORPH_SETUP_BENCH=1): OpenCV for
# tools/bench/bench_flow.cpp. The default setup does not install them.
bench=${RMORPH_SETUP_BENCH:-0}
for arg in "$@"; do
  case "$arg" in
    --bench) bench=1 ;;
    *) echo "usage: tools/setup.sh [--bench]" >&2; exit 2 ;;
  esac
done
if [ "$bench" = 1 ]; then packages+=(libopencv-dev); fi
# node and npm: Debian's own, unless the machine already has them (e.g. from NodeSource, whose nodejs
# conflicts with Debian's npm package).
command -v node >/dev/null 2>&1 || packages+=(nodejs)
command -v npm >/dev/null 2>&1 || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "rmorph setup: installing ${missing[*]}"
  sudo=""
  if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

cd "$root"
stamp=node_modules/.rmorph-lock
if [ ! -f "$stamp" ] || ! cmp -s package-lock.json "$stamp"; then
  echo "rmorph setup: npm ci"
  npm ci --no-audit --no-fund
  cp package-lock.json "$stamp"
fi
