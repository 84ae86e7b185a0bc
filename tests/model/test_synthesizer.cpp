// Synthesizer (the panel layout of s̄ + Cα) against the column-major synthesize() and a double-precision
// sum, including a dimension that is not a multiple of the panel, a short α, and the threaded size.
#include <catch2/catch.hpp>

#include <random>

#include "rmorph/model/synthesizer.hpp"

using namespace rmorph;
using namespace rmorph::model;

namespace {
LinearModel random_model(Eigen::Index d, Eigen::Index k, unsigned seed) {
  std::mt19937 g(seed);
  std::normal_distribution<float> n01;
  LinearModel m;
  m.mean.resize(d);
  for (Eigen::Index i = 0; i < d; ++i) m.mean[i] = n01(g);
  m.basis.resize(d, k);
  for (Eigen::Index i = 0; i < m.basis.size(); ++i) m.basis.data()[i] = n01(g);
  m.w = VectorXd::LinSpaced(k, 2.0, 1.0);
  return m;
}
}  // namespace

TEST_CASE("Synthesizer: s̄ + Cα equals the column-major product and an exact sum", "[model][synthesizer]") {
  // d·k = 3003·7 (one thread, a padded last panel), 30,009·40 ≥ 2²⁰ (threads natively, padded).
  for (const auto& [d, k] : {std::pair<Eigen::Index, Eigen::Index>{3003, 7}, {30009, 40}, {96, 1}}) {
    CAPTURE(d, k);
    const LinearModel m = random_model(d, k, static_cast<unsigned>(d + k));
    const Synthesizer s(m);
    CHECK(s.dim() == d);
    CHECK(s.components() == k);
    for (const Eigen::Index ka : {k, (k + 1) / 2, Eigen::Index{0}}) {
      CAPTURE(ka);
      const VectorXd alpha = VectorXd::LinSpaced(ka, -1.5, 2.0);
      const VectorXf got = s.synthesize(alpha);
      REQUIRE(got.size() == d);
      // Exact reference in double; float rounding of a k-term sum with |terms| ≲ 2·4: bound 1e-5·(1 + Σ|αⱼ|).
      VectorXd exact = m.mean.cast<double>();
      if (ka > 0) exact += m.basis.leftCols(ka).cast<double>() * alpha;
      const double tol = 1e-5 * (1.0 + 4.0 * alpha.cwiseAbs().sum());
      CHECK((got.cast<double>() - exact).cwiseAbs().maxCoeff() < tol);
      CHECK((got - synthesize(m, alpha)).cwiseAbs().maxCoeff() < tol);
    }
  }
}
