// Threads for rmorph's parallel loops: natively std::thread, serially under Emscripten (the page's
// module is single-threaded; it steps long work from JS instead, TOOLCHAIN.md trap 8).
#pragma once

#include <algorithm>
#include <atomic>
#include <thread>
#include <vector>

namespace rmorph {

/// The number of worker threads for a `requested` count: requested > 0 as given, otherwise the
/// machine's hardware concurrency; clamped to [1, 64]. Always 1 under Emscripten.
inline int thread_count(int requested) {
#ifdef __EMSCRIPTEN__
  (void)requested;
  return 1;
#else
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return std::clamp(requested > 0 ? requested : hw, 1, 64);
#endif
}

/// fn(i) for every i ∈ [0, count), on min(threads, count) workers (the caller's thread is one) that
/// each pull the next index; returns when all are done. fn must be safe to call concurrently for
/// different i. Serial, in order, under Emscripten.
template <class F>
void parallel_for(int count, int threads, const F& fn) {
#ifdef __EMSCRIPTEN__
  (void)threads;
  for (int i = 0; i < count; ++i) fn(i);
#else
  std::atomic<int> next{0};
  const auto work = [&] {
    for (int i = next++; i < count; i = next++) fn(i);
  };
  const int workers = std::clamp(threads, 1, std::max(1, count));
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
#endif
}

}  // namespace rmorph
