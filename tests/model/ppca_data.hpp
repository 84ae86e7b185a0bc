// Data drawn from a known PPCA model (eq. 5) with vertices missing at random or in blocks, for the model
// and eval tests.
#pragma once

#include <cmath>

#include "rmorph/model/ppca.hpp"
#include "rmorph/synth/simple_face.hpp"

namespace rmorph::test {

using namespace rmorph::model;

struct Truth {
  MatrixXd c;        // d×k
  VectorXd mean;     // d
  double sigma2;
};

inline Truth make_truth(Eigen::Index n, Eigen::Index k, double sigma2, std::uint64_t seed, double top = 3.0) {
  synth::Rng rng(seed);
  Truth t;
  t.c.resize(3 * n, k);
  t.mean.resize(3 * n);
  for (Eigen::Index i = 0; i < 3 * n; ++i) t.mean[i] = 5.0 + rng.gaussian();
  for (Eigen::Index c = 0; c < k; ++c) {
    const double scale = top / (1.0 + static_cast<double>(c));  // column scales top·(1, 1/2, 1/3, …)
    for (Eigen::Index i = 0; i < 3 * n; ++i) t.c(i, c) = scale * rng.gaussian() / std::sqrt(static_cast<double>(n));
  }
  t.sigma2 = sigma2;
  return t;
}

enum class Missing { kNone, kRandom, kBlocks };

inline ExampleData draw(const Truth& t, Eigen::Index m, Missing missing, double fraction, std::uint64_t seed) {
  synth::Rng rng(seed);
  const Eigen::Index d = t.mean.size(), n = d / 3, k = t.c.cols();
  ExampleData data;
  data.values.resize(d, m);
  if (missing != Missing::kNone) data.observed = VertexMask::Ones(n, m);
  for (Eigen::Index j = 0; j < m; ++j) {
    VectorXd alpha(k);
    for (Eigen::Index i = 0; i < k; ++i) alpha[i] = rng.gaussian();
    VectorXd x = t.mean + t.c * alpha;
    for (Eigen::Index i = 0; i < d; ++i) x[i] += std::sqrt(t.sigma2) * rng.gaussian();
    data.values.col(j) = x.cast<float>();
    if (missing == Missing::kRandom) {
      for (Eigen::Index v = 0; v < n; ++v)
        if (rng.uniform() < fraction) data.observed(v, j) = 0;
    } else if (missing == Missing::kBlocks) {
      const auto len = static_cast<Eigen::Index>(fraction * static_cast<double>(n));
      const auto start = static_cast<Eigen::Index>(rng.uniform() * static_cast<double>(n));
      for (Eigen::Index v = 0; v < len; ++v) data.observed((start + v) % n, j) = 0;
    }
    for (Eigen::Index v = 0; v < n; ++v)
      if (!data.is_observed(v, j)) data.values.col(j).segment<3>(3 * v).setConstant(1e30f);  // never read
  }
  return data;
}

}  // namespace rmorph::test
