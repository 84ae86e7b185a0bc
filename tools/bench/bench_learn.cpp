// Benchmark of issue 7: the learning loop (core/learn) on synth scans, time per stage (goal: 100 scans of
// 20,000 vertices in at most 10 minutes on 2 cores). A plain timing program like bench_fit:
//   rmorph_bench_learn [scans=20] [vertices=20000] [iterations=2] [threads=2] [repetitions=1]
// Reported per iteration: correspondence (steps 4–6, all examples in parallel), selection (7), EM (8), σ²
// (9); and as a ratio against a baseline run in the same process: one fit-only correspondence of one scan
// against the final model, times the examples processed / threads (what a perfectly parallel step 4–6
// would cost). Medians over the repetitions.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "rmorph/fit/correspond.hpp"
#include "rmorph/learn/learn.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "bench_util.hpp"

using namespace rmorph;
using bench::Clock;
using bench::median;
using bench::since;

int main(int argc, char** argv) {
  const int count = argc > 1 ? std::max(2, std::atoi(argv[1])) : 20;
  const int vertices = argc > 2 ? std::max(500, std::atoi(argv[2])) : 20000;
  const int iterations = argc > 3 ? std::max(1, std::atoi(argv[3])) : 2;
  const int threads = argc > 4 ? std::max(1, std::atoi(argv[4])) : 2;
  const int reps = argc > 5 ? std::max(1, std::atoi(argv[5])) : 1;
  synth::ProceduralClassOptions co;
  co.columns = 160;
  co.rows = 160;
  const auto fc = synth::procedural_face_class(co);
  if (!fc.ok()) {
    std::fprintf(stderr, "%s\n", fc.status().message().c_str());
    return 1;
  }
  std::vector<mesh::Mesh> scans;
  for (int i = 0; i < count; ++i) {
    synth::ScanOptions so;
    so.min_vertices = vertices * 8 / 10;
    so.max_vertices = vertices;
    so.missing = 0.2 + 0.3 * (i % 4) / 3.0;  // 20–50 %
    auto s = synth::make_scan(*fc, so, 900 + static_cast<std::uint64_t>(i));
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.status().message().c_str());
      return 1;
    }
    scans.push_back(std::move(s->mesh));
  }
  std::printf("%d scans of %d..%d vertices, %d iterations, %d threads, %d repetitions\n", count, vertices * 8 / 10,
              vertices, iterations, threads, reps);
  std::vector<double> total_s, reference_s, base_s;
  std::vector<std::vector<double>> corr(iterations), sel(iterations), build(iterations), sig(iterations);
  std::vector<int> processed(iterations, 0), accepted(iterations, 0), components(iterations, 0);
  long long model_vertices = 0;
  for (int r = 0; r < reps; ++r) {
    learn::LearnOptions o;
    o.iterations = iterations;
    o.threads = threads;
    const auto t0 = Clock::now();
    auto l = learn::Learner::create(scans, {}, o);
    reference_s.push_back(since(t0));
    if (!l.ok()) {
      std::fprintf(stderr, "%s\n", l.status().message().c_str());
      return 1;
    }
    int it = 0;
    while (!l->done()) {
      const auto rep = l->step();
      if (!rep.ok()) {
        std::fprintf(stderr, "%s\n", rep.status().message().c_str());
        return 1;
      }
      corr[it].push_back(rep->seconds_correspond);
      sel[it].push_back(rep->seconds_select);
      build[it].push_back(rep->seconds_build);
      sig[it].push_back(rep->seconds_sigma2);
      processed[it] = static_cast<int>(rep->processed.size());
      accepted[it] = static_cast<int>(rep->accepted.size());
      components[it] = rep->components;
      ++it;
    }
    total_s.push_back(since(t0));
    model_vertices = l->model().num_vertices();
    // Baseline: one fit-only correspondence of one scan against the final model.
    fit::CorrespondOptions bo = learn::LearnOptions::default_correspond_options();
    bo.method = fit::CorrespondMethod::kFitOnly;
    const auto tb = Clock::now();
    const auto c = fit::correspond(l->model(), scans[1], bo);
    base_s.push_back(since(tb));
    if (!c.ok()) {
      std::fprintf(stderr, "%s\n", c.status().message().c_str());
      return 1;
    }
  }
  const double base = median(base_s);
  std::printf("model: %lld vertices; reference choice %.2f s; baseline (one fit-only correspondence) %.3f s\n",
              model_vertices, median(reference_s), base);
  for (int it = 0; it < iterations; ++it) {
    if (corr[it].empty()) break;
    const double ideal = base * processed[it] / threads;
    std::printf("iteration %d: %d processed, %d in A, %d components | correspond %.2f s (%.2fx the ideal %.2f s) | "
                "select %.3f s | EM %.2f s | sigma2 %.2f s\n",
                it + 1, processed[it], accepted[it], components[it], median(corr[it]), median(corr[it]) / ideal, ideal,
                median(sel[it]), median(build[it]), median(sig[it]));
  }
  std::printf("total %.2f s (median)\n", median(total_s));
  return 0;
}
