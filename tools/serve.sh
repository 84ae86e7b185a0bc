#!/usr/bin/env bash
# The main job: set up (apt, npm), build native + wasm + web, and serve the page on
# http://localhost:8080 with the embedded default model. Ctrl-C stops the server.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/tools/setup.sh"
bash "$root/tools/build.sh"
exec node "$root/tools/serve.mjs" --root "$root/build/web" --port "${PORT:-8080}"
