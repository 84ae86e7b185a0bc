// Correspondence error against truth: only claimed vertices count, and the claimed fraction is reported.
#include <catch2/catch.hpp>
#include <cmath>

#include "rmorph/eval/correspondence.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;

TEST_CASE("correspondence error over claimed vertices", "[eval]") {
  synth::SimpleFaceOptions fo;
  fo.columns = 10;
  fo.rows = 10;
  const mesh::Mesh truth = synth::random_simple_face(1, fo);
  mesh::Mesh warped = truth;
  warped.valid = MaskX::Ones(truth.num_vertices());
  for (Eigen::Index i = 0; i < truth.num_vertices(); ++i) {
    if (i % 4 == 0) {
      warped.valid[i] = 0;
      warped.positions.col(i).setConstant(std::nanf(""));  // missing vertices are never read
    } else {
      warped.positions(0, i) += 0.001f * static_cast<float>(i % 3);
    }
  }
  const auto e = eval::correspondence_error(warped, truth.positions);
  REQUIRE(e.ok());
  CHECK(e->claimed == 75);
  CHECK(e->claimed_fraction == Approx(0.75));
  CHECK(e->max == Approx(0.002).epsilon(1e-4));
  CHECK(e->median == Approx(0.001).epsilon(1e-4));
  CHECK(e->mean > 0.0009);
  CHECK(e->mean < 0.0011);
  const Matrix3Xf wrong(3, 5);
  CHECK(!eval::correspondence_error(warped, wrong).ok());
  warped.valid.setZero();
  const auto none = eval::correspondence_error(warped, truth.positions);
  REQUIRE(none.ok());
  CHECK(none->claimed_fraction == 0.0);
  CHECK(std::isnan(none->mean));
}
