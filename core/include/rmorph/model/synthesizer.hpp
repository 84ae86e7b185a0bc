// s̄ + Cα (eq. 5 without noise; eq. 10 for a face of the model) for many α with one model: the page's σ²
// slider (through Reconstructor::at and the wasm handle's reconstructArrays). A copy of the model's mean
// and basis laid out for one sequential pass.
//
// Layout: C (d×k, float32) in panels of kPanel = 32 consecutive coordinates; inside a panel, column j's
// 32 entries are contiguous, then column j + 1's (panel p holds C(32p + r, j) at p·32k + 32j + r). One
// synthesis reads the d·k floats front to back and keeps 32 accumulators per panel. The model's own
// column-major C read row block by row block touches k streams at once, which the hardware prefetchers
// do not follow: at 50,000 vertices × 199 components (119 MB) that read ran at about a third of the
// memory bandwidth, the panels at about its full speed (tools/bench/bench_model.cpp and bench_slider.cpp
// measure both against a plain read of the same bytes).
#pragma once

#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::model {

class Synthesizer {
 public:
  static constexpr Eigen::Index kPanel = 32;

  /// Copies `model.mean` and `model.basis` (d·k floats; d padded up to a multiple of 32 with zeros).
  /// Cost: one pass over C, plus the first touch of the new buffer (a huge-page hint natively).
  explicit Synthesizer(const LinearModel& model);

  [[nodiscard]] Eigen::Index dim() const { return dim_; }
  [[nodiscard]] Eigen::Index components() const { return components_; }

  /// out = s̄ + C·α (d floats, preallocated). `alpha` may be shorter than k (missing coefficients are 0)
  /// but not longer. Natively on up to 8 threads when d·k ≥ 2²⁰ (the read is memory-bound; two cores
  /// draw more bandwidth than one); wasm SIMD128 under Emscripten. Summation order differs from
  /// synthesize(): results agree to float rounding (relative ~1e-6 of |C||α|).
  void synthesize_to(const VectorXd& alpha, Eigen::Map<VectorXf> out) const;
  [[nodiscard]] VectorXf synthesize(const VectorXd& alpha) const;

 private:
  void panels(Eigen::Index p0, Eigen::Index p1, const float* alpha, Eigen::Index k, float* out) const;

  Eigen::Index dim_ = 0;
  Eigen::Index components_ = 0;
  std::vector<float> mean_;    ///< padded dim
  std::vector<float> panels_;  ///< padded dim × k, panel layout (file comment)
};

}  // namespace rmorph::model
