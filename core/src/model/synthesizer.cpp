#include "rmorph/model/synthesizer.hpp"

#include <algorithm>
#include <cassert>
#include <cstring>

#include "rmorph/common/memory.hpp"
#include "rmorph/common/threads.hpp"

#ifdef __wasm_simd128__
#include <wasm_simd128.h>
#endif

namespace rmorph::model {

Synthesizer::Synthesizer(const LinearModel& model) : dim_(model.dim()), components_(model.components()) {
  const Eigen::Index padded = (dim_ + kPanel - 1) / kPanel * kPanel;
  mean_.assign(static_cast<std::size_t>(padded), 0.0f);
  std::copy(model.mean.data(), model.mean.data() + dim_, mean_.begin());
  const auto count = static_cast<std::size_t>(padded * components_);
  panels_.reserve(count);  // untouched: hint before the first write
  advise_huge_pages(panels_.data(), count * sizeof(float));
  panels_.resize(count);
  const Eigen::Index k = components_;
  for (Eigen::Index p = 0; p < padded / kPanel; ++p) {
    float* dst = panels_.data() + p * kPanel * k;
    const Eigen::Index r0 = p * kPanel, rows = std::min(kPanel, dim_ - r0);
    for (Eigen::Index j = 0; j < k; ++j) {
      std::memcpy(dst + j * kPanel, model.basis.data() + j * dim_ + r0, static_cast<std::size_t>(rows) * sizeof(float));
    }
  }
}

// Panels [p0, p1) into out[0, 32·(p1 − p0)).
void Synthesizer::panels(Eigen::Index p0, Eigen::Index p1, const float* alpha, Eigen::Index k, float* out) const {
  const Eigen::Index stride = kPanel * components_;
  for (Eigen::Index p = p0; p < p1; ++p) {
    const float* c = panels_.data() + p * stride;
    const float* m = mean_.data() + p * kPanel;
    float* o = out + (p - p0) * kPanel;
#ifdef __wasm_simd128__
    // clang's loop vectoriser does not keep the 32 accumulators in registers here (18 ms against 5.5 ms
    // at 50k × 199 under node), so the 8 × 4 lanes are written out.
    v128_t acc[kPanel / 4];
    for (int r = 0; r < kPanel / 4; ++r) acc[r] = wasm_v128_load(m + 4 * r);
    for (Eigen::Index j = 0; j < k; ++j) {
      const v128_t a = wasm_f32x4_splat(alpha[j]);
      const float* cj = c + j * kPanel;
      for (int r = 0; r < kPanel / 4; ++r) acc[r] = wasm_f32x4_add(acc[r], wasm_f32x4_mul(a, wasm_v128_load(cj + 4 * r)));
    }
    for (int r = 0; r < kPanel / 4; ++r) wasm_v128_store(o + 4 * r, acc[r]);
#else
    float acc[kPanel];
    for (int r = 0; r < kPanel; ++r) acc[r] = m[r];
    for (Eigen::Index j = 0; j < k; ++j) {
      const float a = alpha[j];
      const float* cj = c + j * kPanel;
      for (int r = 0; r < kPanel; ++r) acc[r] += a * cj[r];
    }
    for (int r = 0; r < kPanel; ++r) o[r] = acc[r];
#endif
  }
}

void Synthesizer::synthesize_to(const VectorXd& alpha, Eigen::Map<VectorXf> out) const {
  assert(alpha.size() <= components_ && out.size() == dim_);
  const Eigen::Index k = std::min<Eigen::Index>(alpha.size(), components_);
  const std::vector<float> a(alpha.data(), alpha.data() + k);
  const Eigen::Index count = (dim_ + kPanel - 1) / kPanel;
  const Eigen::Index full = dim_ / kPanel;  // panels written straight into out; the padded last one is not
  const int parts = dim_ * k >= (Eigen::Index{1} << 20) ? std::min(thread_count(0), 8) : 1;
  parallel_for(parts, parts, [&](int t) {
    const Eigen::Index p0 = full * t / parts, p1 = full * (t + 1) / parts;
    panels(p0, p1, a.data(), k, out.data() + p0 * kPanel);
  });
  if (full < count) {
    float last[kPanel];
    panels(full, count, a.data(), k, last);
    std::copy(last, last + (dim_ - full * kPanel), out.data() + full * kPanel);
  }
}

VectorXf Synthesizer::synthesize(const VectorXd& alpha) const {
  VectorXf out(dim_);
  synthesize_to(alpha, Eigen::Map<VectorXf>(out.data(), out.size()));
  return out;
}

}  // namespace rmorph::model
