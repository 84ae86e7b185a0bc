// Benchmark of the σ² slider (issues 5 and 8): a new σ² → the full reconstruction of 50,176 vertices with
// 199 components (Reconstructor::at through the model's Synthesizer: α(σ²) by eq. 8 in O(k²), then
// s̄ + Cα). A plain timing program (no Google Benchmark) so that the same source runs natively and under
// node: `rmorph_bench_slider [repetitions]` (native), `node rmorph_bench_slider_wasm.js [repetitions]`.
// The wasm/native ratio is the ratio of the two programs' medians on one machine.
//
// Reported, medians over the repetitions (each repetition one σ² move), in the same process:
//   slider      Reconstructor::at(σ², ·) with the Synthesizer (what the page's worker and the CLI use);
//   panels      Synthesizer::synthesize_to alone (s̄ + Cα over the panel layout);
//   column      model::synthesize_to, the same product over the model's column-major C (the old path);
//   read        baseline: one plain pass summing the same d·k floats (16 lanes, one thread): natively
//               the memory-bound floor of s̄ + Cα on one core (the panels use two); under node this sum
//               ran slower than the panels themselves, so there the column-major row is the reference.
// Goal (issue 5): slider ≤ 8 ms natively.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/synthesizer.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "bench_util.hpp"

using namespace rmorph;
using bench::Clock;
using bench::lane_sum;
using bench::median;

namespace {

template <class F>
double median_ms(int reps, const F& f) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = Clock::now();
    f(i);
    t.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  }
  return median(t);
}

}  // namespace

int main(int argc, char** argv) {
  const int reps = argc > 1 ? std::max(3, std::atoi(argv[1])) : 31;
  const Eigen::Index n = 50176, k = 199;
  synth::Rng rng(11);
  model::MorphableModel m;
  m.shape.mean.resize(3 * n);
  m.shape.basis.resize(3 * n, k);
  for (Eigen::Index i = 0; i < m.shape.mean.size(); ++i) m.shape.mean[i] = static_cast<float>(0.1 * rng.gaussian());
  for (Eigen::Index i = 0; i < m.shape.basis.size(); ++i) m.shape.basis.data()[i] = static_cast<float>(1e-3 * rng.gaussian());
  m.shape.w = VectorXd::LinSpaced(k, 1.0, 0.01);
  m.triangles = Matrix3Xi::Zero(3, 0);
  mesh::Mesh partial;
  partial.positions = Eigen::Map<const Matrix3Xf>(m.shape.mean.data(), 3, n);
  partial.valid = MaskX::Ones(n);
  for (Eigen::Index v = 0; v < n / 4; ++v) partial.valid[v] = 0;  // a quarter missing

  const auto t_prep = Clock::now();
  const auto synth = std::make_shared<const model::Synthesizer>(m.shape);
  const double prep_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_prep).count();
  const auto r = model::Reconstructor::create(m, partial, synth);
  if (!r.ok()) {
    std::fprintf(stderr, "%s\n", r.status().message().c_str());
    return 1;
  }
  float sink = 0.0f;
  const double slider = median_ms(reps, [&](int i) { sink += r->at(1e-4 * (1.0 + 0.01 * i), 0.0).positions(0, 0); });
  const VectorXd alpha = r->shape_coefficients(1e-4);
  VectorXf out(3 * n);
  const double panels = median_ms(reps, [&](int) {
    synth->synthesize_to(alpha, Eigen::Map<VectorXf>(out.data(), out.size()));
    sink += out[0];
  });
  const double column = median_ms(reps, [&](int) {
    model::synthesize_to(m.shape, alpha, Eigen::Map<VectorXf>(out.data(), out.size()));
    sink += out[0];
  });
  const double read = median_ms(reps, [&](int) {
    sink += lane_sum(m.shape.basis.data(), static_cast<std::size_t>(m.shape.basis.size()));
  });
#ifdef __EMSCRIPTEN__
  const char* build = "wasm (node)";
#else
  const char* build = "native";
#endif
  std::printf("rmorph_bench_slider, %s: %lld vertices x %lld components, %d repetitions (medians)\n", build,
              static_cast<long long>(n), static_cast<long long>(k), reps);
  std::printf("  synthesizer made once     %8.2f ms\n", prep_ms);
  std::printf("  slider (σ² -> positions)   %8.3f ms   goal 8 ms\n", slider);
  std::printf("  panels s̄ + Cα              %8.3f ms\n", panels);
  std::printf("  column-major s̄ + Cα        %8.3f ms   (column / panels = %.2f)\n", column, column / panels);
  std::printf("  baseline: read d·k floats  %8.3f ms   (slider / read = %.2f)\n", read, slider / read);
  return sink == 12345.678f ? 2 : 0;  // keeps the work observable
}
