// Helpers of rmorph's plain timing programs (bench_fit, bench_learn, bench_slider) and of bench_model:
// medians, wall-clock seconds, and a memory-read baseline. Header-only; native and under Emscripten.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <numeric>
#include <vector>

#ifdef __wasm_simd128__
#include <wasm_simd128.h>
#endif

namespace rmorph::bench {

using Clock = std::chrono::steady_clock;

/// The median (upper middle for an even count) of a sample; 0 for an empty one.
inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

/// Seconds since t.
inline double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

/// Σ p[0, count) with 16 independent float lanes: a read pass over memory, the floor of any product that
/// reads the same bytes once. GCC vectorises the lanes without -ffast-math; under Emscripten, whose SLP
/// vectoriser rmorph turns off, they are written as SIMD128.
inline float lane_sum(const float* p, std::size_t count) {
  std::size_t i = 0;
#ifdef __wasm_simd128__
  v128_t acc[4] = {wasm_f32x4_splat(0.0f), wasm_f32x4_splat(0.0f), wasm_f32x4_splat(0.0f), wasm_f32x4_splat(0.0f)};
  for (; i + 16 <= count; i += 16)
    for (std::size_t l = 0; l < 4; ++l) acc[l] = wasm_f32x4_add(acc[l], wasm_v128_load(p + i + 4 * l));
  float total = 0.0f;
  for (const v128_t& a : acc)
    total += wasm_f32x4_extract_lane(a, 0) + wasm_f32x4_extract_lane(a, 1) + wasm_f32x4_extract_lane(a, 2) +
             wasm_f32x4_extract_lane(a, 3);
#else
  float acc[16] = {};
  for (; i + 16 <= count; i += 16)
    for (std::size_t l = 0; l < 16; ++l) acc[l] += p[i + l];
  float total = std::accumulate(acc, acc + 16, 0.0f);
#endif
  for (; i < count; ++i) total += p[i];
  return total;
}

}  // namespace rmorph::bench
