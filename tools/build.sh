#!/usr/bin/env bash
# Builds everything the page and the tests need: the native CLI and the default model (native-release),
# the wasm modules and the wasm test suite (wasm-release), and the static site in build/web.
# Usage: tools/build.sh [native-debug]   (the optional argument also builds the sanitizer preset)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
export NODE_PATH=/usr/share/nodejs EMSCRIPTEN=/usr/share/emscripten   # TOOLCHAIN.md traps 3 and 5

presets=(native-release wasm-release "$@")
for preset in "${presets[@]}"; do
  echo "== rmorph build: $preset"
  [ -f "build/$preset/CMakeCache.txt" ] || cmake --preset "$preset"
  cmake --build --preset "$preset"
done
bash tools/assemble-web.sh
