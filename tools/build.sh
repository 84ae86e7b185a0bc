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
  if [ "$preset" = native-debug ]; then
    # The sanitizer build serves the tests only: the suite, the CLI and what the CLI tests read (the
    # default model, the written GLBs, the real-scan and model measures), not the benchmarks (a sanitized timing
    # means nothing, and compiling them cost CI minutes).
    cmake --build --preset "$preset" --target rmorph_tests rmorph rmorph_default_model rmorph_written_glbs \
      rmorph_measure_real rmorph_measure_model
  else
    cmake --build --preset "$preset"
  fi
done
bash tools/assemble-web.sh
