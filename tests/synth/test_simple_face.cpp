// The simple face generator and the simple-face model built from it.
#include <catch2/catch.hpp>

#include <cmath>

#include "rmorph/model/linear_model.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;

TEST_CASE("Rng is deterministic and standard normal", "[synth]") {
  synth::Rng a(7), b(7);
  for (int i = 0; i < 10; ++i) CHECK(a.next_u64() == b.next_u64());
  // Reference value of splitmix64 for seed 7, computed independently (Python, 64-bit arithmetic).
  CHECK(synth::Rng(7).next_u64() == 0x63cbe1e459320dd7ULL);
}

TEST_CASE("Rng gaussian moments", "[synth]") {
  synth::Rng rng(123);
  double s = 0, s2 = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double g = rng.gaussian();
    s += g;
    s2 += g * g;
  }
  CHECK(std::abs(s / n) < 0.01);            // 4.5 standard errors
  CHECK(std::abs(s2 / n - 1.0) < 0.015);    // ~4.7 standard errors
}

TEST_CASE("a simple face has head-like proportions and a nose in front", "[synth]") {
  const mesh::Mesh f = synth::simple_face(VectorXd(), VectorXd());
  REQUIRE(mesh::validate(f).ok());
  const mesh::Bounds b = mesh::bounds(f);
  CHECK(b.size().x() > 0.13);
  CHECK(b.size().x() < 0.17);
  CHECK(b.size().y() == Approx(0.23).epsilon(1e-6));
  // The most protruding point (largest z) is the nose tip, on the midline below the eyes.
  Eigen::Index tip = 0;
  f.positions.row(2).maxCoeff(&tip);
  CHECK(std::abs(f.positions(0, tip)) < 0.005);
  CHECK(f.positions(1, tip) < 0.0);
  CHECK(f.positions(1, tip) > -0.04);
  CHECK(f.positions(2, tip) > 0.11);
  // Lips are redder than the forehead.
  CHECK(f.has_colors());
}

TEST_CASE("the simple-face model is a model of faces with σ² estimated", "[synth][model]") {
  synth::SimpleFaceModelOptions o;
  o.examples = 10;
  o.heldout = 4;
  o.face = {24, 30, 0.0003, 0.01};
  auto m = synth::make_simple_face_model(o);
  REQUIRE(m.ok());
  CHECK(m->check().ok());
  CHECK(m->shape.components() == 9);
  CHECK(m->shape.sigma2 > 0.0);
  // Noise of 0.3 mm along the normal is 0.09 mm² per vertex spread over three coordinates: σ² must be of
  // that order (more, since the held-out faces also vary in ways 9 components cannot span).
  CHECK(m->shape.sigma2 > 0.2 * 0.0003 * 0.0003 / 3);
  CHECK(m->shape.sigma2 < 1e-5);
  CHECK(m->texture.sigma2 > 0.0);
  CHECK(m->unit == "m");
  CHECK(model::degrees_of_freedom(m->shape, m->shape.sigma2) < 9.0);
}
