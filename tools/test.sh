#!/usr/bin/env bash
# All of rmorph's tests: set up (apt, npm), build, then
#   1. the Catch2 suite natively (native-release) and the CLI contract, via CTest;
#   2. the same suite under AddressSanitizer + UBSan (native-debug);
#   3. the same Catch2 suite compiled to wasm, run under node (wasm-release, CTest);
#   4. node tests of the built wasm module and of the GLB files (gltf-validator, three.js GLTFLoader);
#   5. browser tests of the real page in headless Chromium (playwright-core);
#   6. the libFuzzer harnesses of the readers, 10 s each (tools/fuzz/run.sh; the long run is 600 s each).
# Exits non-zero on the first failing stage.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bash tools/setup.sh
bash tools/build.sh native-debug
export NODE_PATH=/usr/share/nodejs
stage() { echo; echo "== rmorph test: $*"; }
stage "native Catch2 suite + CLI (native-release)"
ctest --preset native-release -j2
stage "native Catch2 suite under sanitizers (native-debug)"
ctest --preset native-debug -j2
stage "Catch2 suite under node (wasm-release)"
ctest --preset wasm-release
stage "node tests of the wasm module and the GLB files"
node --test tests/wasm/*.test.mjs
stage "browser tests (headless Chromium)"
node --test tests/web/*.test.mjs
stage "libFuzzer harnesses of the readers, 10 s each"
bash tools/fuzz/run.sh 10
echo
echo "rmorph: all tests passed"
