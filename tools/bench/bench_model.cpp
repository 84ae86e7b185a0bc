// Benchmarks of the model of the paper's sec. 3: PPCA by EM with missing data (time per iteration and to
// convergence) against plain PCA of the same data (the baseline, Gram route), and the σ² slider
// (Reconstructor::at with a Synthesizer: O(k²) + s̄ + Cα) at 50,000 vertices × 199 components against the
// bare s̄ + Cα over the column-major basis, the same through the Synthesizer's panels, and the memory
// bandwidth (one read pass over the same 119 MB of float32, in the same process).
// Run: rmorph_bench_model --benchmark_repetitions=15 --benchmark_report_aggregates_only=true and compare
// the medians within one run. Sizes: state.range(0) vertices on a 250-column grid, range(1) examples; each
// example loses about 20 % of its vertices in three round holes at random places (as scans lose eyes,
// nostrils, the chin), so in the vertex order a hole is many short runs, one per grid row it crosses.
// Memory: the EM benchmarks report peak RSS growth (VmHWM, Linux) over the data matrix's size.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <numeric>
#include <string>
#include <thread>
#include <vector>

#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/ppca.hpp"
#include "rmorph/model/synthesizer.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "bench_util.hpp"

namespace {

using namespace rmorph;

/// m examples of n vertices from a 40-component PPCA plus noise, with holes (see the file comment).
const model::ExampleData& data(Eigen::Index n, Eigen::Index m) {
  static std::map<std::pair<Eigen::Index, Eigen::Index>, std::unique_ptr<model::ExampleData>> cache;
  auto& slot = cache[{n, m}];
  if (!slot) {
    synth::Rng rng(5);
    slot = std::make_unique<model::ExampleData>();
    const Eigen::Index d = 3 * n, k = 40, cols = 250, grid_rows = (n + cols - 1) / cols;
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
    // Three discs of 1/12 of the vertices each: overlaps and the parts of discs that fall off the grid
    // leave about 20 % missing (the figure; 1/15 gave 16.5 %). The fraction is printed.
    const double radius = std::sqrt(static_cast<double>(n) / 12.0 / 3.14159265358979);
    for (Eigen::Index j = 0; j < m; ++j) {
      for (int h = 0; h < 3; ++h) {
        const double cx = rng.uniform() * cols, cy = rng.uniform() * static_cast<double>(grid_rows);
        for (Eigen::Index v = 0; v < n; ++v) {
          const double x = static_cast<double>(v % cols) - cx, y = static_cast<double>(v / cols) - cy;
          if (x * x + y * y < radius * radius) slot->observed(v, j) = 0;
        }
      }
    }
    std::fprintf(stderr, "data %lld vertices x %lld examples: %.1f %% missing\n", static_cast<long long>(n),
                 static_cast<long long>(m), 100.0 * slot->missing_fraction());
  }
  return *slot;
}

/// Peak resident set (VmHWM) in bytes, or 0 where /proc is missing.
double peak_rss() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) * 1024.0;
  return 0.0;
}
/// Resets VmHWM to the current RSS (Linux ≥ 4.0: write 5 to clear_refs).
void reset_peak_rss() { std::ofstream("/proc/self/clear_refs") << "5"; }

void BM_EmIteration(benchmark::State& state) {
  const model::ExampleData& x = data(state.range(0), state.range(1));
  auto em = *model::PpcaEm::create(x);  // k = m − 1
  for (auto _ : state) benchmark::DoNotOptimize(em.step());
}
BENCHMARK(BM_EmIteration)->Args({50000, 200})->Args({10000, 50})->Unit(benchmark::kSecond)->Iterations(1);

void BM_EmToConvergence(benchmark::State& state) {
  const model::ExampleData& x = data(state.range(0), state.range(1));
  int iterations = 0;
  double growth = 0.0, seconds = 0.0;
  for (auto _ : state) {
    model::EmOptions o;
    o.max_iterations = static_cast<int>(state.range(2));
    reset_peak_rss();
    const double before = peak_rss();
    const auto t0 = std::chrono::steady_clock::now();
    auto r = model::fit_ppca(x, o);
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    growth = peak_rss() - before;
    iterations = r->iterations;
    state.counters["converged"] = r->converged ? 1 : 0;
    state.counters["sigma2"] = r->model.sigma2;
    benchmark::DoNotOptimize(r);
  }
  const double data_bytes = static_cast<double>(x.values.size()) * sizeof(float);
  state.counters["iterations"] = iterations;
  state.counters["s_per_iteration"] = seconds / std::max(iterations, 1);
  // Peak RSS growth during fit_ppca (the returned model included) over the data matrix's bytes.
  state.counters["peak_growth_over_data"] = growth / data_bytes;
}
// 10,000 × 200: few vertices, many examples, where the per-example statistics weigh most.
BENCHMARK(BM_EmToConvergence)
    ->Args({50000, 200, 500})
    ->Args({10000, 50, 500})
    ->Args({10000, 200, 500})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

void BM_PcaBaseline(benchmark::State& state) {  // plain PCA of the same matrix (missing entries as stored)
  const model::ExampleData& x = data(state.range(0), state.range(1));
  for (auto _ : state) benchmark::DoNotOptimize(model::build_pca(x.values));
}
BENCHMARK(BM_PcaBaseline)->Args({50000, 200})->Args({10000, 50})->Unit(benchmark::kSecond)->Iterations(1);

struct Slider {
  model::MorphableModel model;
  mesh::Mesh partial;
  std::shared_ptr<const model::Synthesizer> synth;
  Slider() {
    const Eigen::Index n = 50000, k = 199;
    model.shape.mean = VectorXf::Zero(3 * n);
    model.shape.basis = MatrixXf::Random(3 * n, k) * 0.01f;
    model.shape.w = VectorXd::LinSpaced(k, 1.0, 0.01);
    model.triangles = Matrix3Xi::Zero(3, 0);
    partial.positions = Matrix3Xf::Random(3, n);
    partial.valid = MaskX::Ones(n);
    for (Eigen::Index v = 0; v < n / 4; ++v) partial.valid[v] = 0;
    synth = std::make_shared<const model::Synthesizer>(model.shape);
  }
};
const Slider& slider() {
  static const Slider s;
  return s;
}

void BM_Slider_50k_199(benchmark::State& state) {
  const Slider& s = slider();
  // As the page holds it: the eq. 8 factorisation and the model's Synthesizer made once.
  const model::Reconstructor r = *model::Reconstructor::create(s.model, s.partial, s.synth);
  double s2 = 1e-4;
  for (auto _ : state) {
    benchmark::DoNotOptimize(r.at(s2, 0.0));
    s2 *= 1.001;
  }
}
BENCHMARK(BM_Slider_50k_199)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Synthesize_50k_199_Baseline(benchmark::State& state) {  // the bare s̄ + Cα
  const Slider& s = slider();
  const VectorXd alpha = VectorXd::Ones(199);
  for (auto _ : state) benchmark::DoNotOptimize(model::synthesize(s.model.shape, alpha));
}
BENCHMARK(BM_Synthesize_50k_199_Baseline)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Synthesizer_50k_199(benchmark::State& state) {  // the same product through the panel layout
  const Slider& s = slider();
  const VectorXd alpha = VectorXd::Ones(199);
  VectorXf out(s.model.shape.dim());
  for (auto _ : state) {
    s.synth->synthesize_to(alpha, Eigen::Map<VectorXf>(out.data(), out.size()));
    benchmark::DoNotOptimize(out.data());
  }
}
BENCHMARK(BM_Synthesizer_50k_199)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ReadC_Bandwidth_Baseline(benchmark::State& state) {  // range(0) threads summing the same 119 MB
  const Slider& s = slider();
  const float* p = s.model.shape.basis.data();
  const auto count = static_cast<std::size_t>(s.model.shape.basis.size());
  const auto parts = static_cast<std::size_t>(state.range(0));
  for (auto _ : state) {
    std::vector<float> sums(parts);
    std::vector<std::thread> pool;
    for (std::size_t t = 1; t < parts; ++t)
      pool.emplace_back([&, t] { sums[t] = bench::lane_sum(p + count * t / parts, count * (t + 1) / parts - count * t / parts); });
    sums[0] = bench::lane_sum(p, count / parts);
    for (auto& t : pool) t.join();
    benchmark::DoNotOptimize(sums);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(count * sizeof(float)));
}
BENCHMARK(BM_ReadC_Bandwidth_Baseline)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
