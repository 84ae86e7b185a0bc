// rmorph eval --model MODEL.glb [--test SCAN...] [--training EXAMPLE.ply...] [--samples N] [--seed S] [--json]
// The model measures of Styner et al. (IPMI 2003, core/eval/model_metrics.hpp) against the number of
// shape components M, and each test scan's fit:
//   - compactness C(M) = Σ_{i≤M} wᵢ² (mm², summed over the 3n coordinates) and the fraction of the total
//     variance it is;
//   - generalization G(M): the mean distance of each test scan's found vertices to their eq. 8
//     reconstruction at the model's σ² from the first M components (mm). The test scans are put into the
//     model's topology by this model's own correspondence (fit::correspond, default fit+refine), so G
//     measures model and correspondence together; a mesh in the model's topology (its vertex count and
//     triangles; a `valid` property marks what it lacks) and unit is taken as it is;
//   - specificity S(M): the mean distance of random faces of the first M components (α ~ N(0, I), seeded)
//     to the nearest of the training examples (mm): the --training examples (registered PLYs, as `rmorph
//     build` takes them) when given, else the in-span instances of the coefficients a learnt model carries
//     (`rmorph train`), else the test scans' registrations; "specificity_against" says which;
//   - per test scan: the fraction of model vertices found, the RMS distance of the found scan points to
//     the fitted approximation (mm), and the reconstruction error at all components (mm).
// M runs over 1..k when k ≤ 30, else over 30 values spread evenly from 1 to k (k always included).
// Progress on the terminal; Ctrl-C stops between scans and between values of M (exit 1).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "rmorph/eval/model_metrics.hpp"
#include "rmorph/fit/correspond.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

struct EvalArgs {
  std::string model;
  std::vector<std::string> test;
  std::vector<std::string> training;
  std::string method = "fit+refine";
  int samples = 100;
  std::uint64_t seed = 1;
  bool json = false;
};

/// One test scan in the model's topology.
struct TestScan {
  std::string path;
  mesh::Mesh registered;            ///< model topology and frame, `valid` = found
  bool as_given = false;            ///< a PLY already in the model's topology
  double found_fraction = 0.0;
  double fit_rms_mm = std::nan("");  ///< found scan points → fitted approximation (NaN when as_given)
};

/// The values of M: 1..k, or 30 of them spread evenly over [1, k].
std::vector<Eigen::Index> component_counts(Eigen::Index k) {
  std::vector<Eigen::Index> out;
  constexpr Eigen::Index kMax = 30;
  if (k <= kMax) {
    for (Eigen::Index m = 1; m <= k; ++m) out.push_back(m);
    return out;
  }
  for (Eigen::Index i = 0; i < kMax; ++i) {
    const Eigen::Index m = 1 + static_cast<Eigen::Index>(std::llround(static_cast<double>(i) * (k - 1) / (kMax - 1)));
    if (out.empty() || m != out.back()) out.push_back(m);
  }
  return out;
}

/// A mesh in the model's own topology (its vertex count and `triangles`, the model's) is taken as it is;
/// anything else is registered by correspond.
StatusOr<TestScan> register_test(const model::MorphableModel& mm, const Matrix3Xi& triangles, const std::string& path,
                                 const fit::CorrespondOptions& options, const CancelToken* cancel) {
  TestScan t;
  t.path = path;
  RMORPH_ASSIGN_OR_RETURN(mesh::Mesh scan, io::read_mesh(path));
  if (scan.num_vertices() == mm.num_vertices() && scan.triangles.cols() == triangles.cols() &&
      scan.triangles == triangles) {
    t.registered = std::move(scan);
    t.as_given = true;
    t.found_fraction = static_cast<double>(t.registered.num_valid()) / static_cast<double>(mm.num_vertices());
    return t;
  }
  RMORPH_ASSIGN_OR_RETURN(fit::Correspondence c, fit::correspond(mm, scan, options, path, nullptr, cancel));
  const double to_mm = 1000.0 * fit::meters_per_unit(mm.unit);
  double sum2 = 0.0;
  Eigen::Index found = 0;
  for (Eigen::Index i = 0; i < c.warped.num_vertices(); ++i) {
    if (!c.warped.is_valid(i)) continue;
    sum2 += (c.warped.positions.col(i) - c.fit.approximation.positions.col(i)).cast<double>().squaredNorm();
    ++found;
  }
  t.fit_rms_mm = found > 0 ? std::sqrt(sum2 / static_cast<double>(found)) * to_mm : std::nan("");
  t.found_fraction = c.found_fraction;
  t.registered = std::move(c.warped);
  return t;
}

int run_eval(const EvalArgs& a, const CLI::App& command) {
  if (a.samples < 1) return usage_error(command, "--samples must be at least 1");
  fit::CorrespondOptions co;
  if (!fit::parse_method(a.method, co.method) ||
      (co.method != fit::CorrespondMethod::kFitRefine && co.method != fit::CorrespondMethod::kFitOnly &&
       co.method != fit::CorrespondMethod::kFitFlow && co.method != fit::CorrespondMethod::kZeroFlow))
    return usage_error(command, "--method must be fit+refine, fit-only, fit+flow or zero-flow");
  auto read = io::read_model(a.model);
  if (!read.ok()) return fail(read.status());
  const model::MorphableModel& mm = *read;
  const model::LinearModel& shape = mm.shape;
  const Eigen::Index k = shape.components();
  if (k == 0) return fail(invalid_data(a.model + ": the model has no shape components to evaluate"));
  const double to_mm = 1000.0 * fit::meters_per_unit(mm.unit);

  const Matrix3Xi triangles = model::mean_mesh(mm).triangles;
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  TerminalProgress bar;
  std::vector<TestScan> tests;
  for (std::size_t t = 0; t < a.test.size(); ++t) {
    report_progress(&bar, "register", static_cast<double>(t) / static_cast<double>(a.test.size()), a.test[t]);
    auto r = register_test(mm, triangles, a.test[t], co, &cancel);
    if (!r.ok()) {
      bar.finish();
      return fail(r.status());
    }
    tests.push_back(std::move(*r));
  }
  std::vector<mesh::Mesh> test_meshes;
  for (const auto& t : tests) test_meshes.push_back(t.registered);
  std::optional<model::ExampleData> test_data;
  if (!tests.empty()) {
    auto d = model::example_data(test_meshes, false);
    if (!d.ok()) {
      bar.finish();
      return fail(d.status());
    }
    test_data = std::move(*d);
  }
  // The examples specificity measures against.
  std::string against = "none";
  std::optional<model::ExampleData> training;
  if (!a.training.empty()) {
    std::vector<mesh::Mesh> ex;
    for (const auto& p : a.training) {
      auto m = io::read_mesh(p);
      if (!m.ok()) {
        bar.finish();
        return fail(m.status());
      }
      if (m->num_vertices() != mm.num_vertices()) {
        bar.finish();
        return fail(invalid_data(p + ": " + std::to_string(m->num_vertices()) + " vertices, the model has " +
                                 std::to_string(mm.num_vertices()) + " (a training example is in the model's topology)"));
      }
      ex.push_back(std::move(*m));
    }
    auto d = model::example_data(ex, false);
    if (!d.ok()) {
      bar.finish();
      return fail(d.status());
    }
    training = std::move(*d);
    against = "training examples";
  } else if (!mm.training.empty()) {
    model::ExampleData d;
    d.values.resize(shape.dim(), static_cast<Eigen::Index>(mm.training.alpha.size()));
    for (std::size_t j = 0; j < mm.training.alpha.size(); ++j)
      d.values.col(static_cast<Eigen::Index>(j)) = model::synthesize(shape, mm.training.alpha[j]);
    training = std::move(d);
    against = "training coefficients (in-span instances)";
  } else if (test_data) {
    training = test_data;
    against = "test scans";
  }

  const VectorXd compact = eval::compactness(shape);
  const double total = compact(k - 1);
  const std::vector<Eigen::Index> ms = component_counts(k);
  std::vector<double> gen(ms.size(), std::nan("")), spec(ms.size(), std::nan(""));
  for (std::size_t i = 0; i < ms.size(); ++i) {
    if (is_cancelled(&cancel)) {
      bar.finish();
      return fail(cancelled("eval interrupted"));
    }
    report_progress(&bar, "measure", static_cast<double>(i) / static_cast<double>(ms.size()),
                    "M = " + std::to_string(ms[i]));
    if (test_data) {
      auto g = eval::generalization(shape, *test_data, shape.sigma2, ms[i]);
      if (!g.ok()) {
        bar.finish();
        return fail(g.status());
      }
      gen[i] = *g * to_mm;
    }
    if (training) {
      auto s = eval::specificity(shape, *training, a.samples, a.seed, ms[i]);
      if (!s.ok()) {
        bar.finish();
        return fail(s.status());
      }
      spec[i] = *s * to_mm;
    }
  }
  // Each test scan's reconstruction error at all components.
  std::vector<double> recon(tests.size(), std::nan(""));
  for (std::size_t t = 0; t < tests.size(); ++t) {
    auto g = eval::generalization(shape, test_data->subset({static_cast<Eigen::Index>(t)}), shape.sigma2);
    if (g.ok()) recon[t] = *g * to_mm;
  }
  bar.finish();

  const double mm2 = to_mm * to_mm;
  const auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
  if (a.json) {
    nlohmann::json j;
    j["model"] = a.model;
    j["unit"] = mm.unit;
    j["vertices"] = mm.num_vertices();
    j["shape_components"] = k;
    j["sigma2_shape_mm2"] = shape.sigma2 * mm2;
    j["df_shape"] = model::degrees_of_freedom(shape, shape.sigma2);
    j["method"] = a.method;
    j["specificity_against"] = against;
    j["specificity_samples"] = a.samples;
    nlohmann::json rows = nlohmann::json::array();
    for (std::size_t i = 0; i < ms.size(); ++i) {
      const double c = compact(ms[i] - 1) * mm2;
      rows.push_back({{"components", ms[i]}, {"compactness_mm2", c}, {"compactness_fraction", compact(ms[i] - 1) / total},
                      {"generalization_mm", num(gen[i])}, {"specificity_mm", num(spec[i])}});
    }
    j["by_components"] = rows;
    nlohmann::json tj = nlohmann::json::array();
    for (std::size_t t = 0; t < tests.size(); ++t) {
      tj.push_back({{"scan", tests[t].path}, {"as_given", tests[t].as_given}, {"found_fraction", tests[t].found_fraction},
                    {"fit_rms_mm", num(tests[t].fit_rms_mm)}, {"reconstruction_mm", num(recon[t])}});
    }
    j["test"] = tj;
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s: %lld vertices, %lld shape components, sigma2 %.4g mm^2, df %.2f\n", a.model.c_str(),
              static_cast<long long>(mm.num_vertices()), static_cast<long long>(k), shape.sigma2 * mm2,
              model::degrees_of_freedom(shape, shape.sigma2));
  std::printf("%6s %16s %9s %18s %16s\n", "M", "compactness mm^2", "fraction", "generalization mm", "specificity mm");
  for (std::size_t i = 0; i < ms.size(); ++i) {
    std::printf("%6lld %16.6g %9.4f %18.4g %16.4g\n", static_cast<long long>(ms[i]), compact(ms[i] - 1) * mm2,
                compact(ms[i] - 1) / total, gen[i], spec[i]);
  }
  std::printf("generalization: %zu test scan(s), %s correspondence; specificity: %d samples against %s\n",
              tests.size(), a.method.c_str(), a.samples, against.c_str());
  for (std::size_t t = 0; t < tests.size(); ++t) {
    if (tests[t].as_given) {
      std::printf("  %s: in the model's topology, taken as given: %.0f %% observed, reconstruction %.4g mm\n",
                  tests[t].path.c_str(), 100.0 * tests[t].found_fraction, recon[t]);
    } else {
      std::printf("  %s: found %.0f %%, fit RMS %.4g mm, reconstruction %.4g mm\n", tests[t].path.c_str(),
                  100.0 * tests[t].found_fraction, tests[t].fit_rms_mm, recon[t]);
    }
  }
  return 0;
}

}  // namespace

void add_eval(CLI::App& app, Commands& commands) {
  auto a = std::make_shared<EvalArgs>();
  CLI::App* sub = app.add_subcommand("eval", "Compactness, generalization and specificity of a model; each test scan's fit");
  sub->add_option("--model", a->model, "model (.glb)")->required();
  sub->add_option("--test", a->test, "held-out scans (any format; a PLY in the model's topology is taken as it is)");
  sub->add_option("--training", a->training,
                  "the training examples (PLY in the model's topology) for specificity; default: the model's own");
  sub->add_option("--method", a->method, "correspondence of the test scans: fit+refine, fit-only, fit+flow or zero-flow")
      ->capture_default_str();
  sub->add_option("--samples", a->samples, "random faces per value of M for specificity")->capture_default_str();
  sub->add_option("--seed", a->seed, "seed of the random faces")->capture_default_str();
  sub->add_flag("--json", a->json, "print JSON");
  commands.push_back({sub, [a, sub] { return run_eval(*a, *sub); }});
}

}  // namespace rmorph::cli
