// Benchmarks of the model of the paper's sec. 3: PPCA by EM with missing data (time per iteration and to
// convergence) against plain PCA of the same data (the baseline, Gram route), and the σ² slider
// (Reconstructor::at: O(k²) + s̄ + Cα) at 50,000 vertices × 199 components against the bare s̄ + Cα.
// Run: rmorph_bench_model --benchmark_repetitions=15 --benchmark_report_aggregates_only=true and compare
// the medians within one run. Sizes: state.range(0) vertices, range(1) examples, 20 % missing at random.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/ppca.hpp"
#include "rmorph/synth/simple_face.hpp"

namespace {

using namespace rmorph;

/// m examples of n vertices from a 40-component PPCA plus noise, 20 % of vertices missing at random.
const model::ExampleData& data(Eigen::Index n, Eigen::Index m) {
  static std::map<std::pair<Eigen::Index, Eigen::Index>, std::unique_ptr<model::ExampleData>> cache;
  auto& slot = cache[{n, m}];
  if (!slot) {
    synth::Rng rng(5);
    slot = std::make_unique<model::ExampleData>();
    const Eigen::Index d = 3 * n, k = 40;
    MatrixXf c(d, k);
    for (Eigen::Index j = 0; j < k; ++j)
      for (Eigen::Index i = 0; i < d; ++i) c(i, j) = static_cast<float>(rng.gaussian() / (1.0 + j));
    MatrixXf a(k, m);
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index i = 0; i < k; ++i) a(i, j) = static_cast<float>(rng.gaussian());
    slot->values = c * a;
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index i = 0; i < d; ++i) slot->values(i, j) += static_cast<float>(0.05 * rng.gaussian());
    slot->observed = model::VertexMask::Ones(n, m);
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index v = 0; v < n; ++v)
        if (rng.uniform() < 0.2) slot->observed(v, j) = 0;
  }
  return *slot;
}

void BM_EmIteration(benchmark::State& state) {
  const model::ExampleData& x = data(state.range(0), state.range(1));
  auto em = *model::PpcaEm::create(x);  // k = m − 1
  for (auto _ : state) benchmark::DoNotOptimize(em.step());
}
BENCHMARK(BM_EmIteration)->Args({50000, 200})->Args({10000, 50})->Unit(benchmark::kSecond)->Iterations(1);

void BM_EmToConvergence(benchmark::State& state) {
  const model::ExampleData& x = data(state.range(0), state.range(1));
  int iterations = 0;
  for (auto _ : state) {
    model::EmOptions o;
    o.max_iterations = static_cast<int>(state.range(2));
    auto r = model::fit_ppca(x, o);
    iterations = r->iterations;
    benchmark::DoNotOptimize(r);
  }
  state.counters["iterations"] = iterations;
}
BENCHMARK(BM_EmToConvergence)->Args({10000, 50, 500})->Unit(benchmark::kSecond)->Iterations(1);

void BM_PcaBaseline(benchmark::State& state) {  // plain PCA of the same matrix (missing entries as stored)
  const model::ExampleData& x = data(state.range(0), state.range(1));
  for (auto _ : state) benchmark::DoNotOptimize(model::build_pca(x.values));
}
BENCHMARK(BM_PcaBaseline)->Args({50000, 200})->Args({10000, 50})->Unit(benchmark::kSecond)->Iterations(1);

struct Slider {
  model::MorphableModel model;
  mesh::Mesh partial;
  Slider() {
    const Eigen::Index n = 50000, k = 199;
    model.shape.mean = VectorXf::Zero(3 * n);
    model.shape.basis = MatrixXf::Random(3 * n, k) * 0.01f;
    model.shape.w = VectorXd::LinSpaced(k, 1.0, 0.01);
    model.triangles = Matrix3Xi::Zero(3, 0);
    partial.positions = Matrix3Xf::Random(3, n);
    partial.valid = MaskX::Ones(n);
    for (Eigen::Index v = 0; v < n / 4; ++v) partial.valid[v] = 0;
  }
};
const Slider& slider() {
  static const Slider s;
  return s;
}

void BM_Slider_50k_199(benchmark::State& state) {
  const Slider& s = slider();
  const model::Reconstructor r = *model::Reconstructor::create(s.model, s.partial);
  double s2 = 1e-4;
  for (auto _ : state) {
    benchmark::DoNotOptimize(r.at(s2, 0.0));
    s2 *= 1.001;
  }
}
BENCHMARK(BM_Slider_50k_199)->Unit(benchmark::kMillisecond);

void BM_Synthesize_50k_199_Baseline(benchmark::State& state) {  // the bare s̄ + Cα
  const Slider& s = slider();
  const VectorXd alpha = VectorXd::Ones(199);
  for (auto _ : state) benchmark::DoNotOptimize(model::synthesize(s.model.shape, alpha));
}
BENCHMARK(BM_Synthesize_50k_199_Baseline)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
