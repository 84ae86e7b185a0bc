# rmorph_options: one INTERFACE target carrying the project's compile settings, linked PRIVATE by every
# rmorph target. No global flags (STYLE.md).
add_library(rmorph_options INTERFACE)
target_compile_features(rmorph_options INTERFACE cxx_std_20)
target_compile_options(rmorph_options INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wno-unknown-pragmas>)
if(EMSCRIPTEN)
  # Eigen 3.4 does not vectorise for wasm itself; clang's auto-vectoriser does with SIMD128
  # (TOOLCHAIN.md: s̄ + Cα 4.3 ms with it, 19.7 ms without).
  # -fno-slp-vectorize: clang 14's SLP vectoriser miscompiles an in-place fixed-size product such as
  # `v = R * v` (Vector3d) with SIMD128: the result reads already-overwritten lanes (found by the
  # alignment test under node; reproduced in isolation; tests/common/test_toolchain.cpp guards it). The
  # loop vectoriser, which does the long loops, stays on.
  target_compile_options(rmorph_options INTERFACE -msimd128 -fno-slp-vectorize)
  target_link_options(rmorph_options INTERFACE -msimd128)
endif()
if(RMORPH_SANITIZE AND NOT EMSCRIPTEN)
  # -O2 after the Debug -O0: Eigen's expression templates at -O0 made the sanitized learning tests
  # about 150x slower than Release (665 s for a 4.5 s test, CI stop 11), and at -O1 (no inlining of
  # small functions) still about 50x (the region-search alignment test: 4.7 s in Release, 255 s
  # sanitized, CI stop 23, which ran out of CI time). Assertions (no NDEBUG), frame pointers for the
  # sanitizers' stack traces, and the sanitizers themselves stay on. -g1 after the Debug -g: line tables
  # only, which is what the sanitizers' reports print (function, file, line); full debug info made each
  # Eigen-heavy file a third slower to compile (core/src/fit/fit.cpp: 68 s at -g, 46 s at -g1).
  target_compile_options(rmorph_options INTERFACE -O2 -g1 -fsanitize=address,undefined -fno-omit-frame-pointer
                                                  -fno-sanitize-recover=undefined)
  target_link_options(rmorph_options INTERFACE -fsanitize=address,undefined)
endif()
