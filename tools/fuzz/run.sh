#!/usr/bin/env bash
# Builds the libFuzzer harnesses (tools/fuzz/fuzz_reader.cpp, one binary per reader) with clang 14
# (-fsanitize=fuzzer,address,undefined) and runs each for SECONDS (default 600) on a seed corpus of the
# repository's test files and, when built, the GLBs rmorph writes (build/native-release/assets).
# Usage: tools/fuzz/run.sh [SECONDS] [READER...]   READER: ply obj stl gltf model statismo any (default all)
# Output: build/fuzz/<reader> (binary), build/fuzz/<reader>.log (libFuzzer's log), crash-* inputs in
# build/fuzz/, and one summary line per reader (executions, coverage, peak memory). Exits 1 when any
# reader's run ended in a finding (crash, leak, timeout, sanitizer report or an unclean message).
# tools/test.sh runs it for a few seconds per reader as a test; `tools/fuzz/run.sh 600` is the long run.
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-600}
shift || true
readers=("$@")
[ ${#readers[@]} -gt 0 ] || readers=(ply obj stl gltf model statismo any)
cxx=${RMORPH_FUZZ_CXX:-clang++-14}
command -v "$cxx" >/dev/null || { echo "fuzz: $cxx not found (tools/setup.sh installs clang-14)" >&2; exit 2; }
out=build/fuzz
mkdir -p "$out/lib"
common=(-std=c++20 -O1 -g -fno-omit-frame-pointer -Icore/include -Icore/src/io -isystem /usr/include/eigen3
        -isystem /usr/include/hdf5/serial -DTINYGLTF_ENABLE_DRACO -DRMORPH_HAVE_DRACO=1 -DRMORPH_HAVE_MESHOPT=1)
# libhdf5 itself (Debian's serial build) is not instrumented: the statismo harness finds what reaches
# rmorph's code and any crash inside the library on rmorph's calls.
hdf5_libs=(-L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5 -lmeshoptimizer)
lib_flags=("${common[@]}" -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)
bin_flags=("${common[@]}" -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
srcs=(core/src/common/status.cpp core/src/mesh/mesh.cpp core/src/mesh/texture.cpp core/src/model/linear_model.cpp
      core/src/model/morphable_model.cpp core/src/model/ppca.cpp core/src/model/synthesizer.cpp
      core/src/io/file.cpp core/src/io/ply.cpp
      core/src/io/obj.cpp core/src/io/stl.cpp core/src/io/gltf_mesh.cpp core/src/io/mesh_io.cpp
      core/src/io/image_decode.cpp core/src/io/model_file.cpp core/src/io/tinygltf_impl.cpp
      core/src/io/statismo_model.cpp core/src/io/statismo_hdf5.cpp core/src/io/meshopt.cpp
      core/src/io/gltf_meshopt.cpp)
# The library objects once (without the fuzzer's main; rebuilt when a source or header is newer), then
# one harness per reader.
newest_header=$(find core/include core/src -name '*.hpp' -newer "$out/lib" 2>/dev/null | head -1 || true)
objs=()
todo=()
for s in "${srcs[@]}"; do
  o="$out/lib/$(echo "$s" | tr / _).o"
  if [ ! -f "$o" ] || [ "$s" -nt "$o" ] || [ -n "$newest_header" ]; then todo+=("$s" "$o"); fi
  objs+=("$o")
done
# Two compilers at a time (the machine's cores); any failure stops the script.
jobs=${RMORPH_FUZZ_JOBS:-2}
running=0
for ((i = 0; i < ${#todo[@]}; i += 2)); do
  "$cxx" "${lib_flags[@]}" -c "${todo[i]}" -o "${todo[i + 1]}" &
  running=$((running + 1))
  if ((running >= jobs)); then
    wait -n || { echo "fuzz: a library object failed to compile" >&2; exit 2; }
    running=$((running - 1))
  fi
done
while ((running > 0)); do
  wait -n || { echo "fuzz: a library object failed to compile" >&2; exit 2; }
  running=$((running - 1))
done
touch "$out/lib"
# Small valid files of every format for the seed corpora: a generated scan (rmorph synth, 300–400
# vertices) as binary PLY and converted to OBJ, GLB and Draco GLB, when the CLI is built; STL ascii and
# binary written here.
seed_dir="$out/seeds"
mkdir -p "$seed_dir"
cli=build/native-release/tools/rmorph
if [ -x "$cli" ] && [ ! -f "$seed_dir/scan.glb" ]; then
  "$cli" synth --out "$seed_dir/synth" --count 1 --vertices 300:400 >/dev/null 2>&1 &&
    scan="$seed_dir/synth/scan_0000.ply" && cp "$scan" "$seed_dir/scan.ply" &&
    "$cli" convert "$scan" "$seed_dir/scan.obj" >/dev/null 2>&1 &&
    "$cli" convert "$scan" "$seed_dir/scan.glb" >/dev/null 2>&1 &&
    "$cli" convert "$scan" "$seed_dir/scan_draco.glb" --draco >/dev/null 2>&1 || echo "fuzz: could not make the generated seeds"
fi
printf 'solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n' \
  >"$seed_dir/ascii.stl"
{ head -c 80 /dev/zero; printf '\x01\x00\x00\x00'; head -c 12 /dev/zero
  printf '\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00'   # (0, 0, 0)
  printf '\x00\x00\x80\x3f\x00\x00\x00\x00\x00\x00\x00\x00'   # (1, 0, 0)
  printf '\x00\x00\x00\x00\x00\x00\x80\x3f\x00\x00\x00\x00'   # (0, 1, 0)
  printf '\x00\x00'; } >"$seed_dir/binary.stl"
declare -A id=([ply]=1 [obj]=2 [stl]=3 [gltf]=4 [model]=5 [statismo]=6 [any]=0)
failed=()
for r in "${readers[@]}"; do
  [ -n "${id[$r]:-}" ] || { echo "fuzz: unknown reader $r" >&2; exit 2; }
  "$cxx" "${bin_flags[@]}" -DRMORPH_FUZZ_READER="${id[$r]}" tools/fuzz/fuzz_reader.cpp "${objs[@]}" -ldraco "${hdf5_libs[@]}" -pthread \
    -o "$out/$r"
  corpus="$out/corpus-$r"
  mkdir -p "$corpus"
  seeds=()
  case $r in
    ply) seeds=("$seed_dir"/*.ply build/native-release/assets/*.ply) ;;
    obj) seeds=("$seed_dir"/*.obj tests/data/*.obj) ;;
    stl) seeds=("$seed_dir"/*.stl) ;;
    gltf|model) seeds=("$seed_dir"/*.glb build/native-release/assets/*.glb) ;;
    statismo) seeds=(tests/data/statismo/*.h5) ;;
    any) seeds=("$seed_dir"/*.* tests/data/*) ;;
  esac
  for f in "${seeds[@]}"; do
    # Seeds up to 64 kB (-max_len below): a large valid mesh makes each execution take seconds under the
    # sanitizers and libFuzzer's comparison tracing, and finds nothing a small one does not. Missing
    # globs are skipped.
    if [ -f "$f" ] && [ "$(stat -c %s "$f")" -le 65536 ]; then cp "$f" "$corpus/"; fi
  done
  [ -n "$(ls -A "$corpus")" ] || printf 'x' >"$corpus/empty-seed"
  # libhdf5 sizes some allocations from the file without bound (a corrupt size asks malloc for terabytes):
  # under the statismo harness a refused allocation returns NULL, as it does outside the sanitizers, and
  # the library reports an error; every other harness treats such a request as a finding.
  may_return_null=0
  [ "$r" = statismo ] && may_return_null=1
  if ! (cd "$out" && ASAN_OPTIONS=allocator_may_return_null=$may_return_null:detect_leaks=1 ./"$r" -max_total_time="$seconds" \
          -rss_limit_mb=2048 -timeout=25 -max_len=65536 -print_final_stats=1 "corpus-$r" >"$r.log" 2>&1); then
    failed+=("$r")
    echo "fuzz $r: FINDING, see $out/$r.log and $out/crash-* / leak-* / timeout-*"
  fi
  execs=$(grep -oE "stat::number_of_executed_units: *[0-9]+" "$out/$r.log" | grep -oE "[0-9]+$" || echo "?")
  cov=$(grep -oE "cov: [0-9]+ ft: [0-9]+" "$out/$r.log" | tail -1 || true)
  rss=$(grep -oE "stat::peak_rss_mb: *[0-9]+" "$out/$r.log" | grep -oE "[0-9]+$" || echo "?")
  echo "fuzz $r: ${seconds} s, ${execs} executions, ${cov:-cov ?}, peak ${rss} MB, corpus $(ls "$corpus" | wc -l) files"
done
if ((${#failed[@]})); then
  echo "fuzz: findings in ${failed[*]}" >&2
  exit 1
fi
