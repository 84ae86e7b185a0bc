// rmorph_measure_model MODEL.glb --test EX.ply... --training EX.ply... [--samples N] [--seed S] [--json OUT.json]
//
// The model measures of Styner et al. (IPMI 2003) against the number of shape components M = 1..k,
// computed here independently of core/eval (which `rmorph eval` uses), so that the two can be checked
// against each other (tools/cli/tests/eval_figures.sh):
//   - compactness C(M) = Σ_{i<M} wᵢ² (mm², summed over the coordinates);
//   - generalization G(M): for each test example, eq. 8 on its observed coordinates with the first M
//     columns of C at the model's σ² — here by an LDLT solve of (C'ᵀC' + σ²I)α = C'ᵀ(x' − x̄'), not
//     core's eigen-decomposition — then the mean distance of its observed vertices to that reconstruction
//     (mm), averaged over the test examples;
//   - specificity S(M): over N random faces x̄ + Cα, α ~ N(0, I) on the first M components (std::mt19937_64,
//     not core's generator), the mean vertex distance to the closest training example over that
//     example's observed vertices (mm), averaged over the faces.
// Examples are PLYs in the model's topology (`uchar valid` marks observed vertices). Not a timing benchmark.
#include <Eigen/Cholesky>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "rmorph/io/file.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"

namespace {

using namespace rmorph;

struct Example {
  std::string name;
  VectorXd x;                 // 3n coordinates, model unit
  std::vector<bool> observed; // n
};

[[noreturn]] void die(const std::string& message) {
  std::fprintf(stderr, "rmorph_measure_model: %s\n", message.c_str());
  std::exit(1);
}

Example read_example(const std::string& path, Eigen::Index n) {
  auto mesh = io::read_mesh(path);
  if (!mesh.ok()) die(mesh.status().message());
  if (mesh->num_vertices() != n) die(path + ": " + std::to_string(mesh->num_vertices()) + " vertices, the model has " + std::to_string(n));
  Example e{io::file_name(path), VectorXd(3 * n), std::vector<bool>(static_cast<std::size_t>(n), true)};
  for (Eigen::Index v = 0; v < n; ++v) {
    e.x.segment<3>(3 * v) = mesh->positions.col(v).cast<double>();
    if (mesh->has_mask()) e.observed[static_cast<std::size_t>(v)] = mesh->valid[v] != 0;
  }
  return e;
}

/// Mean distance over the vertices observed in `e` between `y` (3n) and e.x.
double mean_distance(const VectorXd& y, const Example& e) {
  double sum = 0.0;
  std::size_t count = 0;
  for (std::size_t v = 0; v < e.observed.size(); ++v) {
    if (!e.observed[v]) continue;
    const auto i = static_cast<Eigen::Index>(3 * v);
    sum += (y.segment<3>(i) - e.x.segment<3>(i)).norm();
    ++count;
  }
  return sum / static_cast<double>(count);
}

}  // namespace

int main(int argc, char** argv) {
  std::string model_path, json_path;
  std::vector<std::string> test, training;
  int samples = 200;
  std::uint64_t seed = 1;
  std::vector<std::string>* list = nullptr;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--test") list = &test;
    else if (a == "--training") list = &training;
    else if (a == "--samples" && i + 1 < argc) samples = std::atoi(argv[++i]);
    else if (a == "--seed" && i + 1 < argc) seed = std::strtoull(argv[++i], nullptr, 10);
    else if (a == "--json" && i + 1 < argc) json_path = argv[++i];
    else if (!a.empty() && a[0] == '-') die("unknown option " + a);
    else if (list) list->push_back(a);
    else if (model_path.empty()) model_path = a;
    else die("unexpected argument " + a);
  }
  if (model_path.empty() || test.empty() || training.empty() || samples < 1) {
    die("usage: rmorph_measure_model MODEL.glb --test EX.ply... --training EX.ply... [--samples N] [--seed S] [--json OUT]");
  }
  auto model = io::read_model(model_path);
  if (!model.ok()) die(model.status().message());
  const model::LinearModel& shape = model->shape;
  const Eigen::Index n = model->num_vertices(), k = shape.components();
  const double mm = 1000.0 * io::meters_per_unit(model->unit);  // mm per model unit
  const MatrixXd c = shape.basis.cast<double>();
  const VectorXd mean = shape.mean.cast<double>();
  std::vector<Example> tests, trains;
  for (const auto& p : test) tests.push_back(read_example(p, n));
  for (const auto& p : training) trains.push_back(read_example(p, n));

  nlohmann::json rows = nlohmann::json::array();
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  double compactness = 0.0;
  for (Eigen::Index m = 1; m <= k; ++m) {
    compactness += shape.w[m - 1] * shape.w[m - 1];
    double g = 0.0;
    for (const Example& e : tests) {
      std::vector<Eigen::Index> rows_observed;
      for (std::size_t v = 0; v < e.observed.size(); ++v)
        if (e.observed[v])
          for (Eigen::Index d = 0; d < 3; ++d) rows_observed.push_back(static_cast<Eigen::Index>(3 * v) + d);
      MatrixXd cp(static_cast<Eigen::Index>(rows_observed.size()), m);
      VectorXd dp(cp.rows());
      for (Eigen::Index r = 0; r < cp.rows(); ++r) {
        cp.row(r) = c.row(rows_observed[static_cast<std::size_t>(r)]).head(m);
        dp[r] = e.x[rows_observed[static_cast<std::size_t>(r)]] - mean[rows_observed[static_cast<std::size_t>(r)]];
      }
      const MatrixXd a = cp.transpose() * cp + shape.sigma2 * MatrixXd::Identity(m, m);
      const VectorXd alpha = a.ldlt().solve(cp.transpose() * dp);  // eq. 8
      g += mean_distance(mean + c.leftCols(m) * alpha, e);
    }
    g /= static_cast<double>(tests.size());
    double s = 0.0;
    for (int t = 0; t < samples; ++t) {
      VectorXd alpha(m);
      for (Eigen::Index i = 0; i < m; ++i) alpha[i] = normal(rng);
      const VectorXd y = mean + c.leftCols(m) * alpha;
      double best = std::numeric_limits<double>::infinity();
      for (const Example& e : trains) best = std::min(best, mean_distance(y, e));
      s += best;
    }
    s /= samples;
    rows.push_back({{"components", m}, {"compactness_mm2", compactness * mm * mm}, {"generalization_mm", g * mm},
                    {"specificity_mm", s * mm}});
    std::printf("M %3ld  C %12.6g mm^2  G %10.6g mm  S %10.6g mm\n", static_cast<long>(m), compactness * mm * mm, g * mm, s * mm);
  }
  if (!json_path.empty()) {
    nlohmann::json j{{"model", model_path}, {"samples", samples}, {"by_components", rows}};
    const std::string text = j.dump(1) + "\n";
    if (const Status st = io::write_file_atomic(json_path, text); !st.ok()) die(st.message());
  }
  return 0;
}
