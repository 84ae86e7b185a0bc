#!/usr/bin/env bash
# Assembles the static page into build/web/ (any static server can serve it; tools/serve.mjs does).
#
#   bash tools/assemble-web.sh            # after: npm ci, cmake --build --preset native-release,
#                                         #        cmake --build --preset wasm-release
#
# Inputs (paths relative to the repository root):
#   web/*                                              the page (HTML, CSS, ES modules)
#   node_modules/three/build/three.module.js (+ three.core.js), examples/jsm/controls/OrbitControls.js
#   node_modules/draco3d/draco_decoder_nodejs.js + draco_decoder.wasm  (Draco scans, loaded on demand)
#   node_modules/draco3d/draco_encoder_nodejs.js + draco_encoder.wasm  (Draco exports, loaded on demand)
#   node_modules/h5wasm/dist/esm/hdf5_hl.js + hdf5_util.js  (statismo .h5 models, loaded on demand)
#   $RMORPH_WASM_BUILD/wasm/rmorph_web.js + .wasm      the page's ES6 wasm module (default build/wasm-release)
#   wasm/rmorph.js                                     the JS layer over it
#   $RMORPH_NATIVE_BUILD/assets/default_model.glb, default_example.ply  (default build/native-release)
# Environment overrides: RMORPH_WASM_BUILD, RMORPH_NATIVE_BUILD (build dirs, absolute or relative to the
# repository root), RMORPH_WEB_OUT (output dir, default build/web).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

abs() { case "$1" in /*) printf '%s\n' "$1" ;; *) printf '%s\n' "$root/$1" ;; esac; }
wasm_build="$(abs "${RMORPH_WASM_BUILD:-build/wasm-release}")"
native_build="$(abs "${RMORPH_NATIVE_BUILD:-build/native-release}")"
out="$(abs "${RMORPH_WEB_OUT:-build/web}")"

missing=0
need() { # need FILE HINT
  if [[ ! -f "$1" ]]; then
    echo "assemble-web: missing $1 ($2)" >&2
    missing=1
  fi
}

three="node_modules/three"
need "$three/build/three.module.js" "run: npm ci"
need "$three/examples/jsm/controls/OrbitControls.js" "run: npm ci"
need "node_modules/draco3d/draco_decoder_nodejs.js" "run: npm ci"
need "node_modules/draco3d/draco_decoder.wasm" "run: npm ci"
need "node_modules/draco3d/draco_encoder_nodejs.js" "run: npm ci"
need "node_modules/draco3d/draco_encoder.wasm" "run: npm ci"
need "node_modules/h5wasm/dist/esm/hdf5_util.js" "run: npm ci"
need "$wasm_build/wasm/rmorph_web.js" "run: cmake --preset wasm-release && cmake --build --preset wasm-release"
need "$wasm_build/wasm/rmorph_web.wasm" "run: cmake --build --preset wasm-release"
need "wasm/rmorph.js" "the wasm JS layer"
need "$native_build/assets/default_model.glb" "run: cmake --preset native-release && cmake --build --preset native-release"
need "$native_build/assets/default_example.ply" "run: cmake --build --preset native-release"
for f in index.html app.js worker.js viewer.js plots.js colormap.js style.css; do need "web/$f" "the page's sources"; done
if [[ $missing -ne 0 ]]; then
  echo "assemble-web: not assembled; set RMORPH_WASM_BUILD / RMORPH_NATIVE_BUILD to use other build dirs" >&2
  exit 1
fi

# Only what the page uses: three's core build and OrbitControls (whose only import is 'three', mapped by
# the import map in index.html). Fail loudly if a later three.js version adds another import.
if grep -E "^\s*(import|export)[^;]*from\s+'" "$three/examples/jsm/controls/OrbitControls.js" | grep -v "from 'three'" >&2; then
  echo "assemble-web: OrbitControls.js imports more than 'three'; copy those files too" >&2
  exit 1
fi

rm -rf "$out"
mkdir -p "$out/vendor/three/addons/controls"
cp web/*.html web/*.js web/*.css "$out/"
cp "$three/build/three.module.js" "$out/vendor/three/"
if [[ -f "$three/build/three.core.js" ]]; then cp "$three/build/three.core.js" "$out/vendor/three/"; fi
cp "$three/examples/jsm/controls/OrbitControls.js" "$out/vendor/three/addons/controls/"
cp "$three/LICENSE" "$out/vendor/three/LICENSE" 2>/dev/null || true
# The Draco decoder (npm draco3d; the worker loads it only when a Draco glTF arrives). Its "nodejs" build
# is a classic script that also runs in a worker; the worker evaluates it (module workers have no
# importScripts).
mkdir -p "$out/vendor/draco"
cp node_modules/draco3d/draco_decoder_nodejs.js "$out/vendor/draco/draco_decoder.js"
cp node_modules/draco3d/draco_decoder.wasm "$out/vendor/draco/"
# and its encoder, loaded only when the page exports a Draco GLB
cp node_modules/draco3d/draco_encoder_nodejs.js "$out/vendor/draco/draco_encoder.js"
cp node_modules/draco3d/draco_encoder.wasm "$out/vendor/draco/"
# h5wasm (npm; HDF5 compiled to wasm, its binary inside hdf5_util.js): the worker imports it only when a
# statismo .h5 model arrives (web/statismo.js).
mkdir -p "$out/vendor/h5wasm"
cp node_modules/h5wasm/dist/esm/hdf5_hl.js node_modules/h5wasm/dist/esm/hdf5_util.js "$out/vendor/h5wasm/"
cp node_modules/h5wasm/LICENSE.txt "$out/vendor/h5wasm/LICENSE.txt"
cp "$wasm_build/wasm/rmorph_web.js" "$wasm_build/wasm/rmorph_web.wasm" "$out/"
cp wasm/rmorph.js "$out/"
cp "$native_build/assets/default_model.glb" "$native_build/assets/default_example.ply" "$out/"

# rmorph.js may import helpers beside it (relative imports): copy those too, and say if one is missing.
for dep in $(grep -oE "from\s+'\./[^']+'" wasm/rmorph.js | sed -E "s/from\s+'\.\/([^']+)'/\1/" || true); do
  if [[ -f "wasm/$dep" ]]; then cp "wasm/$dep" "$out/$dep"
  elif [[ ! -f "$out/$dep" ]]; then echo "assemble-web: wasm/rmorph.js imports ./$dep, which is missing" >&2; exit 1
  fi
done

echo "assemble-web: wrote $out ($(find "$out" -type f | wc -l) files, $(du -sh "$out" | cut -f1))"
