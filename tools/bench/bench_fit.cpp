// Benchmark of issue 6: fitting a 50,000-vertex, 100-component model to a 50,000-vertex scan (goal: at
// most 1 s natively, 3 s in the wasm build). A plain timing program (no Google Benchmark) so that the same
// source runs natively and under node: `rmorph_bench_fit [repetitions]`.
//
// Reported: the median wall time of fit::fit with default options over the repetitions, per scan with a
// model prepared once (fit::PreparedModel, as the page, batch fitting and the learning loop use it), and
// as the ratio against a baseline run in the same process: one dense pass over the model (s̄ + Cα for
// every vertex and its closest point on the scan), i.e. what one iteration of a non-stochastic fit would
// cost at least. Also: the preparation alone, the one-off fit that includes it, and the set-up's parts.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "rmorph/align/align.hpp"
#include "rmorph/fit/fit.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "bench_util.hpp"

using namespace rmorph;
using bench::Clock;
using bench::median;
using bench::since;

int main(int argc, char** argv) {
  const int reps = argc > 1 ? std::max(1, std::atoi(argv[1])) : 7;
  synth::ProceduralClassOptions co;
  co.columns = 224;
  co.rows = 224;  // 50,176 vertices
  const auto fc = synth::procedural_face_class(co);
  if (!fc.ok()) {
    std::fprintf(stderr, "%s\n", fc.status().message().c_str());
    return 1;
  }
  // 101 training faces with 0.2 mm registration noise: 100 components, most of them beyond the class's 12
  // true modes, as in a real model.
  synth::Rng rng(3);
  std::vector<mesh::Mesh> faces;
  for (int i = 0; i < 101; ++i) {
    VectorXd a(fc->shape_components()), b(fc->color_components());
    for (auto& x : a) x = rng.gaussian();
    for (auto& x : b) x = rng.gaussian();
    mesh::Mesh f = fc->instance(a, b);
    for (Eigen::Index j = 0; j < f.positions.size(); ++j) f.positions.data()[j] += static_cast<float>(2e-4 * rng.gaussian());
    faces.push_back(std::move(f));
  }
  auto model = model::build_model(faces);
  if (!model.ok()) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());
    return 1;
  }
  model->shape.sigma2 = 4e-8;
  model->texture.sigma2 = 1e-4;
  synth::ScanOptions so;
  so.min_vertices = 50000;
  so.max_vertices = 50000;
  so.missing = 0.3;
  const auto scan = synth::make_scan(*fc, so, 17);
  if (!scan.ok()) {
    std::fprintf(stderr, "%s\n", scan.status().message().c_str());
    return 1;
  }
  std::printf("model: %lld vertices, %lld shape components; scan: %lld vertices\n",
              static_cast<long long>(model->num_vertices()), static_cast<long long>(model->shape.components()),
              static_cast<long long>(scan->mesh.num_vertices()));

  std::vector<double> fit_s, base_s, create_s, steps_s, finish_s, index_s, align_s, prepare_s, oneoff_s;
  int align_iterations = 0;
  double rms = 0, matched = 0;
  for (int r = 0; r < reps; ++r) {
    // The model is prepared once (as the page, batch fitting and the learning loop do); a fit per scan.
    auto t = Clock::now();
    const auto prepared = fit::PreparedModel::create(*model);
    prepare_s.push_back(since(t));
    if (!prepared.ok()) {
      std::fprintf(stderr, "%s\n", prepared.status().message().c_str());
      return 1;
    }
    t = Clock::now();
    const auto result = fit::fit(*prepared, scan->mesh);
    fit_s.push_back(since(t));
    t = Clock::now();
    (void)fit::fit(*model, scan->mesh);  // one-off: preparation included
    oneoff_s.push_back(since(t));
    if (!result.ok()) {
      std::fprintf(stderr, "%s\n", result.status().message().c_str());
      return 1;
    }
    // The same fit in its three parts (set-up, iterations, dense final matching), for the report.
    {
      auto u = Clock::now();
      auto fitter = fit::Fitter::create(*prepared, scan->mesh);
      create_s.push_back(since(u));
      u = Clock::now();
      while (!fitter->done()) (void)fitter->step();
      steps_s.push_back(since(u));
      u = Clock::now();
      (void)fitter->finish();
      finish_s.push_back(since(u));
    }
    // The landmark-free alignment inside the set-up, alone (the options fit::Fitter::create uses).
    {
      align::AlignOptions ao = fit::FitOptions{}.align;
      ao.coarse_iterations = std::max(ao.coarse_iterations, 30);
      ao.reference_unit.units_per_metre = 1.0;
      const mesh::Mesh mean = model::mean_mesh(*model);
      auto u = Clock::now();
      auto aligner = align::Aligner::create(mean, ao);
      index_s.push_back(since(u));
      u = Clock::now();
      (void)aligner->align(scan->mesh);
      align_s.push_back(since(u));
    }
    if (result->alignment) align_iterations = result->alignment->iterations;
    rms = result->observed_rms;
    matched = result->matched_fraction;

    // Baseline: one dense pass, s̄ + Cα and a closest point for every model vertex.
    t = Clock::now();
    const auto index = mesh::SurfaceIndex::build(scan->mesh);
    const VectorXf s = model::synthesize(model->shape, result->alpha);
    double sink = 0;
    for (Eigen::Index v = 0; v < model->num_vertices(); ++v) {
      const Vector3d y = result->pose.apply(Vector3d(s.segment<3>(3 * v).cast<double>()));
      sink += index->closest(y, 0.01 * result->pose.scale).distance < 1e300 ? 1 : 0;
    }
    base_s.push_back(since(t));
    if (sink < 0) std::printf("unreachable\n");
  }
  const double f = median(fit_s), b = median(base_s);
  std::printf("fit: median %.3f s over %d runs (matched %.2f, RMS %.3f scan units); baseline dense pass: median %.3f s; "
              "ratio fit/baseline %.2f\n", f, reps, matched, rms, b, f / b);
  std::printf("the model's preparation (once per model): median %.3f s; one-off fit including it: median %.3f s\n",
              median(prepare_s), median(oneoff_s));
  std::printf("parts: set-up %.3f s, %d iterations %.3f s, final matching and outputs %.3f s (medians)\n",
              median(create_s), fit::FitOptions{}.iterations, median(steps_s), median(finish_s));
  std::printf("in the set-up: the reference's index %.3f s, alignment (8 starts, %d ICP iterations of the winner) %.3f s\n",
              median(index_s), align_iterations, median(align_s));
  return 0;
}
