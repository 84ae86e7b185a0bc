// Memory hints for rmorph's large buffers (copies of a model's basis: 60–240 MB at 50,000 vertices).
#pragma once

#include <cstddef>
#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace rmorph {

/// madvise(MADV_HUGEPAGE) on the whole 2 MiB pages inside [data, data + bytes) of a buffer not yet
/// touched; a hint only (no-op off Linux, below 4 MiB, or when the kernel says no). Measured on the
/// benchmark machine: allocating and first touching 60 MB of 4 kB pages took 0.17 s, copying into memory
/// already touched 0.04 s. A 2 MiB page needs one fault where 4 kB pages need 512, where the kernel runs
/// transparent huge pages in "madvise" mode.
inline void advise_huge_pages([[maybe_unused]] void* data, [[maybe_unused]] std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  if (bytes < 2 * kHuge) return;
  const auto begin = (reinterpret_cast<std::uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end > begin) (void)madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#endif
}

}  // namespace rmorph
