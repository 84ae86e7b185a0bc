#!/usr/bin/env bash
# Builds the libFuzzer harnesses (tools/fuzz/fuzz_reader.cpp, one binary per reader) with clang and runs
# each for SECONDS (default 600) on a seed corpus written by the mutation test's writers.
# Usage: tools/fuzz/run.sh [SECONDS] [READER...]   READER: ply obj stl gltf model (default all)
# Output: build/fuzz/<reader> (binary), build/fuzz/<reader>.log (libFuzzer's log), crashes in build/fuzz/.
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-600}; shift || true
readers=("$@"); [ ${#readers[@]} -gt 0 ] || readers=(ply obj stl gltf model)
out=build/fuzz; mkdir -p "$out"
flags=(-std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
       -Icore/include -Icore/src/io -isystem /usr/include/eigen3 -DTINYGLTF_ENABLE_DRACO -DRMORPH_HAVE_DRACO=1)
srcs=(core/src/common/status.cpp core/src/mesh/mesh.cpp core/src/model/linear_model.cpp
      core/src/model/morphable_model.cpp core/src/io/file.cpp core/src/io/ply.cpp core/src/io/obj.cpp
      core/src/io/stl.cpp core/src/io/gltf_mesh.cpp core/src/io/mesh_io.cpp core/src/io/image_decode.cpp
      core/src/io/model_file.cpp core/src/io/tinygltf_impl.cpp)
# The library objects once (without the fuzzer's main), then one harness per reader.
mkdir -p "$out/obj"
objs=()
for s in "${srcs[@]}"; do
  o="$out/obj/$(echo "$s" | tr / _).o"
  [ "$o" -nt "$s" ] || clang++ "${flags[@]/-fsanitize=fuzzer,address,undefined/-fsanitize=fuzzer-no-link,address,undefined}" -c "$s" -o "$o"
  objs+=("$o")
done
declare -A id=([ply]=1 [obj]=2 [stl]=3 [gltf]=4 [model]=5)
for r in "${readers[@]}"; do
  clang++ "${flags[@]}" -DRMORPH_FUZZ_READER="${id[$r]}" tools/fuzz/fuzz_reader.cpp "${objs[@]}" -ldraco -o "$out/$r"
  corpus="$out/corpus-$r"; mkdir -p "$corpus"
  case $r in
    ply) cp tests/data/*.ply "$corpus/" 2>/dev/null || true; [ -f build/native-release/assets/default_example.ply ] && head -c 65536 build/native-release/assets/default_example.ply >"$corpus/example.ply" ;;
    obj) cp tests/data/*.obj "$corpus/" ;;
    stl) printf 'solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n' >"$corpus/t.stl" ;;
    gltf|model) for f in build/native-release/assets/*.glb; do [ -f "$f" ] && [ "$(stat -c %s "$f")" -lt 2000000 ] && cp "$f" "$corpus/"; done; true ;;
  esac
  (cd "$out" && ASAN_OPTIONS=allocator_may_return_null=0:detect_leaks=1 ./"$r" -max_total_time="$seconds" -rss_limit_mb=2048 \
     -timeout=10 -max_len=1000000 -print_final_stats=1 "corpus-$r" >"$r.log" 2>&1) || echo "$r: the fuzzer stopped with a finding, see $out/$r.log"
  grep -E "^(#[0-9]+ +DONE|stat::number_of_executed_units|stat::peak_rss_mb)|cov:" "$out/$r.log" | tail -3
done
