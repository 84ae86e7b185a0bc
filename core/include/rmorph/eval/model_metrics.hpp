// Model measures after Styner et al., "Evaluation of 3D correspondence methods for model building",
// IPMI 2003: compactness, generalization and specificity, for a LinearModel and examples with missing
// vertices (the paper's sec. 3 adds df(σ²), eq. 7, and the variance sum: model/linear_model.hpp).
#pragma once

#include <cstdint>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/model/ppca.hpp"

namespace rmorph::eval {

/// Compactness C(M) = Σ_{i<M} wᵢ², M = 1..k: the variance the first M components explain (unit²; k
/// values, non-decreasing).
VectorXd compactness(const model::LinearModel& model);

/// The model with only its first `components` components (clamped to [0, k]).
model::LinearModel truncated(const model::LinearModel& model, Eigen::Index components);

/// Generalization: the mean distance (model unit) between the observed vertices of held-out `test`
/// examples and their eq. 8 reconstructions from those vertices at σ² (≥ 0), using the first `components`
/// components (-1 = all). Styner's G(M) is this with a model built without each test example.
/// Errors: dimensions, test.check(), σ² < 0.
StatusOr<double> generalization(const model::LinearModel& model, const model::ExampleData& test, double sigma2,
                                Eigen::Index components = -1);

/// Specificity: the mean, over `samples` random instances x̄ + Cα (α ~ N(0, I), first `components`
/// components, seeded), of the mean vertex distance to the closest training example (over that example's
/// observed vertices), model unit. Errors: dimensions, training.check(), samples < 1.
StatusOr<double> specificity(const model::LinearModel& model, const model::ExampleData& training, int samples,
                             std::uint64_t seed, Eigen::Index components = -1);

}  // namespace rmorph::eval
