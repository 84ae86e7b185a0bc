// rmorph build EXAMPLE.ply... --out MODEL.glb [--sigma2 cv|heldout|X] [--sigma2-texture cv|heldout|X]
//              [--components K] [--folds N] [--unit auto|m|cm|mm|in] [--report R.json]
// A morphable model (paper sec. 3, eq. 10) from examples already in one topology, with missing vertices
// marked by the PLY `valid` property (DESIGN.md §6): PPCA by EM per attribute (plain PCA when nothing is
// missing and all m − 1 components are kept), σ² by 10-fold cross-validation, a held-out set (eq. 9) or a
// given value.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "rmorph/align/align.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/ppca.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

struct BuildArgs {
  std::vector<std::string> examples;
  std::string out;
  std::string sigma2 = "cv";
  std::string sigma2_texture = "cv";
  int components = -1;
  int folds = 10;
  std::string report;
  std::string unit = "auto";  ///< the examples' length unit: auto (from their size), m, cm, mm or in
};

/// The examples' unit (issue 17: examples in millimetres were labelled metres, so every fit failed).
/// Given: m, cm, mm as they are; inches are converted to millimetres (a model records m, cm or mm).
/// auto: align::guess_unit on every example (its observed extent against a 0.2 m face, inch not
/// considered) and the unit most of them agree on. Returns {unit label, factor to multiply positions by}.
struct ExampleUnit {
  std::string unit = "m";
  double factor = 1.0;
  std::string how;  ///< "given" or "guessed from the examples' size (median N units)"
};

StatusOr<ExampleUnit> examples_unit(const std::vector<mesh::Mesh>& meshes, const std::string& given) {
  if (given == "m" || given == "cm" || given == "mm") return ExampleUnit{given, 1.0, "given"};
  if (given == "in") return ExampleUnit{"mm", 25.4, "given (inches, converted to mm)"};
  align::UnitOptions options;
  options.allow_inch = false;
  std::map<std::string, int> votes;
  std::vector<double> sizes;
  for (const mesh::Mesh& mesh : meshes) {
    auto g = align::guess_unit(mesh, options);
    if (!g.ok()) continue;  // too few observed vertices to measure: it does not vote
    ++votes[g->unit];
    sizes.push_back(g->size);
  }
  if (votes.empty()) return invalid_data("no example has enough observed vertices to tell its unit; give --unit");
  const auto best = std::max_element(votes.begin(), votes.end(),
                                     [](const auto& a, const auto& b) { return a.second < b.second; });
  std::nth_element(sizes.begin(), sizes.begin() + static_cast<std::ptrdiff_t>(sizes.size() / 2), sizes.end());
  char how[96];
  std::snprintf(how, sizeof how, "guessed from the examples' size (median %.4g units)", sizes[sizes.size() / 2]);
  return ExampleUnit{best->first, 1.0, how};
}

/// "cv", "heldout" or a finite number >= 0.
std::string check_sigma2(const std::string& s) {
  if (s == "cv" || s == "heldout") return {};
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size() && std::isfinite(v) && v >= 0.0) return {};
  } catch (...) {
  }
  return "expected cv, heldout or a number >= 0, got " + s;
}

struct Attribute {
  model::LinearModel model;
  std::vector<double> log_likelihood;
  int iterations = 0;
  bool converged = true;
  std::string method;
  std::function<Status(const model::ExampleData&, Attribute*)> build;  // how the model was learnt
};

/// Held-out completion, for the report: a model learnt (as the written one) from all but the last ⌈m/10⌉
/// examples completes each of those from its observed vertices minus a hidden run of 20 % of them (a
/// contiguous stretch of the vertex order, a hole-like band on most registered meshes), at the attribute's
/// σ² and at σ² = 0; the errors are RMS distances on the hidden vertices (model unit), where the truth is
/// known. df is the written model's at both σ². hidden_vertices = 0 (and no entry in the report) with fewer
/// than 3 examples.
struct Completion {
  double rms_regularized = 0.0;
  double rms_plain = 0.0;
  Eigen::Index hidden_vertices = 0;
};

StatusOr<Completion> completion(const model::ExampleData& data, const Attribute& a) {
  const Eigen::Index m = data.count();
  const Eigen::Index t = std::max<Eigen::Index>(1, (m + 9) / 10);
  if (m - t < 2) return Completion{};  // too few examples: the report leaves the check out
  std::vector<Eigen::Index> train, test;
  for (Eigen::Index j = 0; j < m; ++j) (j < m - t ? train : test).push_back(j);
  Attribute held;
  RMORPH_RETURN_IF_ERROR(a.build(data.subset(train), &held));
  const model::LinearModel& lm = held.model;
  Completion c;
  double e_reg = 0.0, e_plain = 0.0;
  for (std::size_t i = 0; i < test.size(); ++i) {
    const Eigen::Index j = test[i];
    std::vector<Eigen::Index> seen;
    for (Eigen::Index v = 0; v < data.num_vertices(); ++v)
      if (data.is_observed(v, j)) seen.push_back(v);
    const auto count = static_cast<Eigen::Index>(seen.size());
    const Eigen::Index len = count / 5;
    if (len == 0 || count - len < 1) continue;
    const auto start = static_cast<Eigen::Index>(std::fmod(0.618034 * static_cast<double>(i + 1), 1.0) * count);
    MaskX mask = data.coordinate_mask(j);
    std::vector<Eigen::Index> hidden;
    for (Eigen::Index h = 0; h < len; ++h) {
      const Eigen::Index v = seen[static_cast<std::size_t>((start + h) % count)];
      mask.segment<3>(3 * v).setZero();
      hidden.push_back(v);
    }
    const VectorXf x = data.values.col(j);
    RMORPH_ASSIGN_OR_RETURN(model::PartialInference p, model::PartialInference::create(lm, mask, x));
    const VectorXf reg = model::synthesize(lm, p.coefficients(a.model.sigma2));
    const VectorXf plain = model::synthesize(lm, p.coefficients(0.0));
    for (Eigen::Index v : hidden) {
      e_reg += (reg.segment<3>(3 * v) - x.segment<3>(3 * v)).squaredNorm();
      e_plain += (plain.segment<3>(3 * v) - x.segment<3>(3 * v)).squaredNorm();
    }
    c.hidden_vertices += len;
  }
  if (c.hidden_vertices == 0) return c;
  c.rms_regularized = std::sqrt(e_reg / static_cast<double>(c.hidden_vertices));
  c.rms_plain = std::sqrt(e_plain / static_cast<double>(c.hidden_vertices));
  return c;
}

StatusOr<Attribute> learn(const model::ExampleData& data, const BuildArgs& args, const std::string& sigma2,
                          const char* name, ProgressSink* bar, const CancelToken* cancel) {
  model::EmOptions em;
  em.components = args.components;
  auto build = [em, bar, cancel](const model::ExampleData& d, Attribute* a) -> Status {  // kept by the report
    const int m = static_cast<int>(d.count());
    if (d.missing_fraction() == 0.0 && (em.components < 0 || em.components == m - 1)) {
      RMORPH_ASSIGN_OR_RETURN(a->model, model::build_pca(d.values));
      return ok_status();
    }
    RMORPH_ASSIGN_OR_RETURN(model::EmResult r, model::fit_ppca(d, em, bar, cancel));
    a->model = std::move(r.model);
    a->log_likelihood = std::move(r.log_likelihood);
    a->iterations = r.iterations;
    a->converged = r.converged;
    return ok_status();
  };
  // A vertex that no example (no training example, under --sigma2 heldout) observes has nothing to learn
  // from: PPCA would leave it at the origin, a spike in every face of the model. Refused, naming it.
  const auto require_observed = [](const model::ExampleData& d, const std::string& which) -> Status {
    const std::vector<Eigen::Index> none = d.unobserved_vertices();
    if (none.empty()) return ok_status();
    const std::string more = none.size() > 1 ? " and " + std::to_string(none.size() - 1) + " more vertices are" : " is";
    return invalid_argument("vertex " + std::to_string(none.front()) + more + " missing in every " + which +
                            ", so no model can be learnt there; add an example that covers " +
                            (none.size() > 1 ? "them" : "it"));
  };
  RMORPH_RETURN_IF_ERROR(require_observed(data, "example"));
  Attribute a;
  a.method = sigma2;
  a.build = build;
  if (sigma2 == "heldout") {
    // The last ⌈m/10⌉ examples are held out; the model written is built from the others.
    const Eigen::Index m = data.count();
    const Eigen::Index t = std::max<Eigen::Index>(1, (m + 9) / 10);
    if (m - t < 2) return invalid_argument(std::string(name) + ": --sigma2 heldout needs at least 3 examples");
    std::vector<Eigen::Index> train, test;
    for (Eigen::Index j = 0; j < m; ++j) (j < m - t ? train : test).push_back(j);
    const model::ExampleData training = data.subset(train);
    RMORPH_RETURN_IF_ERROR(require_observed(training, "training example (--sigma2 heldout keeps the last " +
                                                          std::to_string(t) + " out)"));
    RMORPH_RETURN_IF_ERROR(build(training, &a));
    RMORPH_ASSIGN_OR_RETURN(a.model.sigma2, model::estimate_sigma2_heldout(a.model, data.subset(test)));
    return a;
  }
  RMORPH_RETURN_IF_ERROR(build(data, &a));
  if (sigma2 == "cv") {
    model::CrossValidationOptions cv;
    cv.folds = args.folds;
    cv.em = em;
    RMORPH_ASSIGN_OR_RETURN(a.model.sigma2, model::estimate_sigma2_cv(data, cv, bar, cancel));
  } else {
    a.model.sigma2 = std::stod(sigma2);
  }
  return a;
}

nlohmann::json describe(const Attribute& a, const std::optional<Completion>& completion_result) {
  nlohmann::json j;
  j["sigma2"] = a.model.sigma2;
  j["sigma2_method"] = a.method;
  j["components"] = a.model.components();
  j["df"] = model::degrees_of_freedom(a.model, a.model.sigma2);
  j["df_plain"] = model::degrees_of_freedom(a.model, 0.0);
  j["variance_sum"] = model::variance_sum(a.model);
  std::vector<double> var(static_cast<std::size_t>(a.model.w.size()));
  for (Eigen::Index i = 0; i < a.model.w.size(); ++i) var[static_cast<std::size_t>(i)] = a.model.w[i] * a.model.w[i];
  j["variances"] = var;
  if (completion_result && completion_result->hidden_vertices > 0) {
    nlohmann::json c;
    c["method"] = "last tenth held out, 20 % of each one's observed vertices hidden as one run in vertex order";
    c["hidden_vertices"] = completion_result->hidden_vertices;
    c["regularized"] = {{"sigma2", a.model.sigma2}, {"df", model::degrees_of_freedom(a.model, a.model.sigma2)},
                        {"rms_error", completion_result->rms_regularized}};
    c["plain"] = {{"sigma2", 0.0}, {"df", model::degrees_of_freedom(a.model, 0.0)},
                  {"rms_error", completion_result->rms_plain}};
    j["completion"] = c;
  }
  j["em_iterations"] = a.iterations;
  j["em_converged"] = a.converged;
  j["log_likelihood"] = a.log_likelihood;
  return j;
}

int run_build(const BuildArgs& args, const CLI::App& command) {
  if (args.examples.size() < 2) {
    return usage_error(command, "build needs at least 2 examples, got " + std::to_string(args.examples.size()));
  }
  const auto m = static_cast<int>(args.examples.size());
  if (args.components == 0 || args.components > m - 1) {
    return usage_error(command, "--components must be in [1, " + std::to_string(m - 1) + "] for " +
                                    std::to_string(m) + " examples");
  }
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  std::vector<mesh::Mesh> meshes;
  bool textured = true;
  {
    TerminalProgress bar;
    for (std::size_t i = 0; i < args.examples.size(); ++i) {
      if (is_cancelled(&cancel)) return fail(cancelled());
      report_progress(&bar, "reading", static_cast<double>(i) / static_cast<double>(m), args.examples[i]);
      auto mesh = io::read_ply(args.examples[i]);
      if (!mesh.ok()) return fail(mesh.status());
      if (!meshes.empty() && mesh->num_vertices() != meshes.front().num_vertices()) {
        return fail(invalid_data(args.examples[i] + " has " + std::to_string(mesh->num_vertices()) +
                                 " vertices, expected " + std::to_string(meshes.front().num_vertices()) + " (as " +
                                 args.examples.front() + ")"));
      }
      if (mesh->num_valid() == 0) return fail(invalid_data(args.examples[i] + " has no valid vertex"));
      textured = textured && mesh->has_colors();
      meshes.push_back(std::move(*mesh));
    }
  }
  auto unit = examples_unit(meshes, args.unit);
  if (!unit.ok()) return fail(unit.status());
  if (unit->factor != 1.0) {
    for (mesh::Mesh& mesh : meshes) mesh.positions *= static_cast<float>(unit->factor);
  }
  TerminalProgress bar;
  model::MorphableModel mm;
  mm.unit = unit->unit;
  auto shape_data = model::example_data(meshes, false);
  if (!shape_data.ok()) return fail(shape_data.status());
  auto shape = learn(*shape_data, args, args.sigma2, "shape", &bar, &cancel);
  if (!shape.ok()) return fail(shape.status().with_context("shape"));
  mm.shape = shape->model;
  std::optional<Completion> shape_completion, texture_completion;
  if (!args.report.empty()) {
    auto c = completion(*shape_data, *shape);
    if (!c.ok()) return fail(c.status().with_context("shape completion check"));
    shape_completion = *c;
  }
  std::optional<Attribute> texture;
  if (textured) {
    auto texture_data = model::example_data(meshes, true);
    if (!texture_data.ok()) return fail(texture_data.status());
    auto t = learn(*texture_data, args, args.sigma2_texture, "texture", &bar, &cancel);
    if (!t.ok()) return fail(t.status().with_context("texture"));
    texture = std::move(*t);
    if (!args.report.empty()) {
      auto c = completion(*texture_data, *texture);
      if (!c.ok()) return fail(c.status().with_context("texture completion check"));
      texture_completion = *c;
    }
    mm.texture = texture->model;
  }
  bar.finish();
  mm.triangles = meshes.front().triangles;
  mm.num_examples = args.sigma2 == "heldout" ? m - std::max(1, (m + 9) / 10) : m;
  mm.generator = "rmorph build";
  if (const Status s = mm.check(); !s.ok()) return fail(s);
  if (const Status s = io::write_model(args.out, mm); !s.ok()) return fail(s);
  if (!args.report.empty()) {
    nlohmann::json j;
    j["examples"] = m;
    j["unit"] = mm.unit;
    j["unit_source"] = unit->how;
    j["vertices"] = mm.num_vertices();
    j["missing_fraction"] = shape_data->missing_fraction();
    j["shape"] = describe(*shape, shape_completion);
    if (texture) j["texture"] = describe(*texture, texture_completion);
    if (const Status st = io::write_file_atomic(args.report, j.dump(2) + "\n"); !st.ok()) return fail(st);
  }
  std::fprintf(stderr, "rmorph: wrote %s (%d of %d examples in the model, %lld shape components, sigma2 %.4g %s^2, "
               "df %.2f of %.2f; the examples' unit is %s, %s)\n", args.out.c_str(), mm.num_examples, m,
               static_cast<long long>(mm.shape.components()), mm.shape.sigma2, mm.unit.c_str(),
               model::degrees_of_freedom(mm.shape, mm.shape.sigma2), model::degrees_of_freedom(mm.shape, 0.0),
               mm.unit.c_str(), unit->how.c_str());
  return 0;
}

}  // namespace

void add_build(CLI::App& app, Commands& commands) {
  auto args = std::make_shared<BuildArgs>();
  CLI::App* sub = app.add_subcommand("build", "Build a model from examples in one topology (PLY, valid = observed)");
  sub->add_option("EXAMPLE", args->examples, "examples (.ply), one topology")->required()->expected(-1);
  sub->add_option("--out", args->out, "output model (.glb)")->required();
  sub->add_option("--sigma2", args->sigma2, "shape sigma2: cv (10-fold), heldout (last tenth) or a number")
      ->check(check_sigma2)->capture_default_str();
  sub->add_option("--sigma2-texture", args->sigma2_texture, "texture sigma2, same choices")
      ->check(check_sigma2)->capture_default_str();
  sub->add_option("--components", args->components, "components k (default m - 1)")->check(CLI::Range(1, 100000));
  sub->add_option("--folds", args->folds, "cross-validation folds")->check(CLI::Range(2, 1000))->capture_default_str();
  sub->add_option("--unit", args->unit, "the examples' length unit: auto (from their size), m, cm, mm or in")
      ->check(CLI::IsMember({"auto", "m", "cm", "mm", "in"}))->capture_default_str();
  sub->add_option("--report", args->report, "write a JSON report (sigma2, df, variances, log-likelihood, held-out completion error regularized vs plain; one more model build)");
  commands.push_back({sub, [args, sub] { return run_build(*args, *sub); }});
}

}  // namespace rmorph::cli
