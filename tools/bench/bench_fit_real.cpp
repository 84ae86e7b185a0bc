// rmorph_bench_fit_real MODEL.glb SCAN... [--reps N]
//
// The time of `rmorph fit` on real scans (issue 17: at most 1 s natively), split into its parts and set
// against a baseline run in the same process: the fit as it was before the alignment's two-round
// screening (AlignOptions::prescreen_iterations = 0) and before each step's threaded matching
// (FitOptions::threads = 1). Per scan and configuration: the median wall time of fit::fit on a model
// prepared once (as batch fitting uses it; the scan is read once, outside the timing) over --reps runs
// (default 5), the ratio to the baseline's median, and what the fit found (winning start, matched
// fraction, RMS over the matched vertices), which must not depend on the thread count and should not
// on the screening. A plain timing program; the reading of the scan and the model is not timed.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "bench_util.hpp"
#include "rmorph/fit/fit.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"

using namespace rmorph;
using bench::Clock;
using bench::median;
using bench::since;

namespace {

struct Config {
  const char* name;
  int prescreen_iterations;
  int fit_threads;
};

}  // namespace

int main(int argc, char** argv) {
  std::string model_path;
  std::vector<std::string> scans;
  int reps = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--reps" && i + 1 < argc) {
      reps = std::max(1, std::atoi(argv[++i]));
    } else if (model_path.empty()) {
      model_path = a;
    } else {
      scans.push_back(a);
    }
  }
  if (model_path.empty() || scans.empty()) {
    std::fprintf(stderr, "usage: rmorph_bench_fit_real MODEL.glb SCAN... [--reps N]\n");
    return 2;
  }
  auto model = io::read_model(model_path);
  if (!model.ok()) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());
    return 1;
  }
  auto prepared = fit::PreparedModel::create(*model);
  if (!prepared.ok()) {
    std::fprintf(stderr, "%s\n", prepared.status().message().c_str());
    return 1;
  }
  const Config configs[] = {{"baseline: one screening round, fit steps on 1 thread", 0, 1},
                            {"two screening rounds, fit steps on 1 thread", 2, 1},
                            {"two screening rounds, fit steps on all cores (default)", 2, 0}};
  std::printf("%d runs each, medians; ratio to the baseline's median\n", reps);
  for (const std::string& path : scans) {
    auto scan = io::read_mesh(path);
    if (!scan.ok()) {
      std::printf("%s: %s\n", path.c_str(), scan.status().message().c_str());
      continue;
    }
    std::printf("%s (%ld vertices)\n", std::filesystem::path(path).filename().c_str(),
                static_cast<long>(scan->num_vertices()));
    double base = 0.0;
    for (const Config& c : configs) {
      fit::FitOptions o;
      o.align.prescreen_iterations = c.prescreen_iterations;
      o.threads = c.fit_threads;
      std::vector<double> t;
      StatusOr<fit::FitResult> r = internal_error("not run");
      for (int k = 0; k < reps; ++k) {
        const auto t0 = Clock::now();
        r = fit::fit(*prepared, *scan, o, path);
        t.push_back(since(t0));
      }
      if (!r.ok()) {
        std::printf("  %-56s %s\n", c.name, r.status().message().c_str());
        continue;
      }
      const double med = median(t);
      if (base == 0.0) base = med;
      std::string start = "-";
      if (r->alignment && r->alignment->start >= 0) {
        start = r->alignment->start_names[static_cast<std::size_t>(r->alignment->start)];
      }
      std::printf("  %-56s %6.3f s  x%.2f   start %-20s matched %4.1f %%  rms %.6g\n", c.name, med, med / base,
                  start.c_str(), 100.0 * r->matched_fraction, r->observed_rms);
    }
  }
  return 0;
}
