// Compactness, generalization and specificity after Styner, Rajamani, Nolte, Zsemlye, Székely, Taylor &
// Gerig, "Evaluation of 3D correspondence methods for model building", IPMI 2003, sec. 2.3; the
// reconstructions are the paper's eq. 8 (Basso, Vetter & Blanz) on the observed vertices.
#include "rmorph/eval/model_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace rmorph::eval {

VectorXd compactness(const model::LinearModel& model) {
  VectorXd out(model.components());
  double sum = 0.0;
  for (Eigen::Index i = 0; i < out.size(); ++i) out[i] = (sum += model.w[i] * model.w[i]);
  return out;
}

model::LinearModel truncated(const model::LinearModel& model, Eigen::Index components) {
  const Eigen::Index k = std::clamp<Eigen::Index>(components < 0 ? model.components() : components, 0,
                                                  model.components());
  model::LinearModel out;
  out.mean = model.mean;
  out.basis = model.basis.leftCols(k);
  out.w = model.w.head(k);
  out.sigma2 = model.sigma2;
  return out;
}

namespace {
/// Mean over observed vertices of ‖a_v − b_v‖.
double mean_vertex_distance(const VectorXf& a, const VectorXf& b, const model::ExampleData& data, Eigen::Index j) {
  double sum = 0.0;
  Eigen::Index count = 0;
  for (Eigen::Index v = 0; v < data.num_vertices(); ++v) {
    if (!data.is_observed(v, j)) continue;
    sum += (a.segment<3>(3 * v) - b.segment<3>(3 * v)).cast<double>().norm();
    ++count;
  }
  return count > 0 ? sum / static_cast<double>(count) : 0.0;
}
}  // namespace

StatusOr<double> generalization(const model::LinearModel& model, const model::ExampleData& test, double sigma2,
                                Eigen::Index components) {
  if (test.dim() != model.dim()) return invalid_argument("generalization: test examples have the wrong dimension");
  if (!(sigma2 >= 0.0)) return invalid_argument("generalization: sigma2 must be >= 0");
  if (test.count() == 0) return invalid_argument("generalization: no test example");
  RMORPH_RETURN_IF_ERROR(test.check());
  const model::LinearModel m = truncated(model, components);
  double sum = 0.0;
  for (Eigen::Index j = 0; j < test.count(); ++j) {
    RMORPH_ASSIGN_OR_RETURN(const model::PartialInference p,
                            model::PartialInference::create(m, test.coordinate_mask(j), test.values.col(j)));
    const VectorXf rec = model::synthesize(m, p.coefficients(sigma2));  // eq. 8
    sum += mean_vertex_distance(rec, test.values.col(j), test, j);
  }
  return sum / static_cast<double>(test.count());
}

StatusOr<double> specificity(const model::LinearModel& model, const model::ExampleData& training, int samples,
                             std::uint64_t seed, Eigen::Index components) {
  if (training.dim() != model.dim()) return invalid_argument("specificity: training examples have the wrong dimension");
  if (samples < 1) return invalid_argument("specificity: samples must be >= 1");
  if (training.count() == 0) return invalid_argument("specificity: no training example");
  RMORPH_RETURN_IF_ERROR(training.check());
  const model::LinearModel m = truncated(model, components);
  // splitmix64 + Box–Muller, portable.
  std::uint64_t state = seed;
  auto uniform = [&state] {
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  };
  double total = 0.0;
  for (int s = 0; s < samples; ++s) {
    VectorXd alpha(m.components());
    for (Eigen::Index i = 0; i < alpha.size(); ++i) {
      const double u1 = std::max(uniform(), 1e-300);
      alpha[i] = std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * 3.14159265358979323846 * uniform());
    }
    const VectorXf x = model::synthesize(m, alpha);
    double best = std::numeric_limits<double>::infinity();
    for (Eigen::Index j = 0; j < training.count(); ++j) {
      best = std::min(best, mean_vertex_distance(x, training.values.col(j), training, j));
    }
    total += best;
  }
  return total / samples;
}

}  // namespace rmorph::eval
