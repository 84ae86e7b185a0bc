// Compactness, generalization and specificity (Styner et al. 2003) on data from a known PPCA model.
#include <catch2/catch.hpp>

#include <cmath>

#include "model/ppca_data.hpp"
#include "rmorph/eval/model_metrics.hpp"

using namespace rmorph;
using namespace rmorph::model;
using namespace rmorph::test;

TEST_CASE("model measures: compactness, generalization, specificity", "[eval][model]") {
  const Truth t = make_truth(20, 4, 0.01, 31);
  const ExampleData train = draw(t, 40, Missing::kNone, 0.0, 32);
  const ExampleData test = draw(t, 10, Missing::kRandom, 0.3, 33);
  auto model = build_pca(train.values);
  REQUIRE(model.ok());
  const VectorXd c = eval::compactness(*model);
  CHECK(c.size() == model->components());
  CHECK(c[c.size() - 1] == Approx(variance_sum(*model)).epsilon(1e-12));
  for (Eigen::Index i = 1; i < c.size(); ++i) CHECK(c[i] >= c[i - 1]);
  auto g1 = eval::generalization(*model, test, 0.01, 1);
  auto g4 = eval::generalization(*model, test, 0.01, 4);
  REQUIRE(g1.ok());
  REQUIRE(g4.ok());
  CHECK(*g4 < *g1);  // more components generalize better (data drawn from 4)
  auto self = eval::generalization(*model, train, 0.0);
  REQUIRE(self.ok());
  CHECK(*self < 1e-4);  // training examples lie in the span at σ² = 0
  auto sp1 = eval::specificity(*model, train, 20, 1, 1);
  auto sp = eval::specificity(*model, train, 20, 1, 4);
  REQUIRE(sp.ok());
  REQUIRE(sp1.ok());
  CHECK(*sp > 0.0);
  CHECK(std::isfinite(*sp));
  CHECK(eval::specificity(*model, train, 0, 1).status().code() == StatusCode::kInvalidArgument);
}

