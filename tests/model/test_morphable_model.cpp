// The morphable model of eq. 10 on generated faces: building, instances, partial reconstruction.
#include <catch2/catch.hpp>

#include <cmath>

#include "rmorph/model/morphable_model.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;
using namespace rmorph::model;

namespace {
const synth::SimpleFaceOptions kSmall{24, 28, 0.0003, 0.01};
std::vector<mesh::Mesh> faces(int count, std::uint64_t seed) {
  std::vector<mesh::Mesh> out;
  for (int i = 0; i < count; ++i) out.push_back(synth::random_simple_face(seed + i, kSmall));
  return out;
}
double rms_on(const Matrix3Xf& a, const Matrix3Xf& b, const MaskX& mask, bool where_missing) {
  double sum = 0;
  int count = 0;
  for (Eigen::Index i = 0; i < a.cols(); ++i) {
    if ((mask[i] == 0) != where_missing) continue;
    sum += (a.col(i) - b.col(i)).squaredNorm();
    ++count;
  }
  return std::sqrt(sum / std::max(count, 1));
}
}  // namespace

TEST_CASE("build_model makes shape and texture models on the first example's triangles", "[model]") {
  const auto train = faces(12, 100);
  auto m = build_model(train);
  REQUIRE(m.ok());
  CHECK(m->check().ok());
  CHECK(m->num_vertices() == 24 * 28);
  CHECK(m->shape.components() == 11);
  CHECK(m->texture.components() == 11);
  CHECK(m->num_examples == 12);
  CHECK(m->triangles == train[0].triangles);
  // Instances: mean at zero coefficients, a training face at its own coefficients.
  const mesh::Mesh mean = mean_mesh(*m);
  CHECK(mean.positions.isApprox(unflatten(m->shape.mean)));
  const VectorXd a = coefficients(m->shape, flatten(train[4].positions), 0.0);
  const VectorXd b = coefficients(m->texture, flatten(train[4].colors), 0.0);
  const mesh::Mesh again = instance(*m, a, b);
  CHECK((again.positions - train[4].positions).cwiseAbs().maxCoeff() < 1e-5f);
  CHECK((again.colors - train[4].colors).cwiseAbs().maxCoeff() < 1e-4f);
}

TEST_CASE("build_model names the example at fault", "[model]") {
  auto train = faces(4, 1);
  train[2] = synth::random_simple_face(9, synth::SimpleFaceOptions{20, 28});
  CHECK(build_model(train).status().message() == "example 2 has 560 vertices, expected 672");
  train = faces(4, 1);
  train[1].valid = MaskX::Ones(train[1].num_vertices());
  train[1].valid[5] = 0;
  CHECK(build_model(train).status().message() ==
        "example 1 has 1 missing vertices; building from incomplete examples needs the EM model");
  CHECK_FALSE(build_model(faces(1, 1)).ok());
  train = faces(3, 1);
  train[2].colors.resize(3, 0);
  CHECK(build_model(train)->has_texture() == false);
}

TEST_CASE("partial held-out faces are completed better than by the mean", "[model][eq8]") {
  const MorphableModel m = *build_model(faces(30, 300));
  // Pooled over three held-out faces: a face close to the mean leaves little to gain (seen: ratio 0.54
  // for one, 0.08 for another), so one face alone says little.
  double rec2 = 0, mean2 = 0;
  for (std::uint64_t seed : {9999, 10000, 10001}) {
    mesh::Mesh heldout = synth::random_simple_face(seed, kSmall);
    const mesh::Mesh truth = heldout;
    heldout.valid = synth::demo_hole_mask(heldout);
    REQUIRE(heldout.num_vertices() - heldout.num_valid() > heldout.num_vertices() / 10);
    for (Eigen::Index i = 0; i < heldout.num_vertices(); ++i)
      if (!heldout.valid[i]) heldout.positions.col(i).setConstant(1e6f);  // never read
    auto rec = reconstruct(m, heldout, 1e-7, 1e-4);
    REQUIRE(rec.ok());
    CHECK(rec->num_valid() == rec->num_vertices());
    rec2 += std::pow(rms_on(rec->positions, truth.positions, heldout.valid, true), 2);
    mean2 += std::pow(rms_on(unflatten(m.shape.mean), truth.positions, heldout.valid, true), 2);
    // σ² → ∞ returns the mean, also with missing data.
    auto inf = reconstruct(m, heldout, 1e9, 1e9);
    CHECK((inf->positions - unflatten(m.shape.mean)).cwiseAbs().maxCoeff() < 1e-6f);
  }
  CHECK(std::sqrt(rec2 / mean2) < 0.5);  // seen: 0.24
  // Errors.
  mesh::Mesh heldout = synth::random_simple_face(9999, kSmall);
  CHECK(reconstruct(m, heldout, -1.0, 0.0).status().message() == "sigma2 must be >= 0");
  heldout.valid = MaskX::Zero(heldout.num_vertices());
  CHECK(reconstruct(m, heldout, 0.0, 0.0).status().message() == "the example has no observed vertex");
  CHECK_FALSE(reconstruct(m, synth::random_simple_face(1), 0.0, 0.0).ok());
}

TEST_CASE("Reconstructor: one factorisation, many σ², same answers as reconstruct", "[model][eq8]") {
  const MorphableModel m = *build_model(faces(16, 500));
  mesh::Mesh partial = synth::random_simple_face(4242, kSmall);
  partial.valid = synth::demo_hole_mask(partial);
  auto r = Reconstructor::create(m, partial);
  REQUIRE(r.ok());
  for (double s2 : {0.0, 1e-8, 1e-6, 1e-3}) {
    CAPTURE(s2);
    const mesh::Mesh a = r->at(s2, 1e-3);
    const mesh::Mesh b = *reconstruct(m, partial, s2, 1e-3);
    CHECK((a.positions - b.positions).cwiseAbs().maxCoeff() < 1e-7f);
    CHECK((a.colors - b.colors).cwiseAbs().maxCoeff() < 1e-6f);
    // observed_rms against a direct computation over the observed vertices.
    CHECK(r->observed_rms(s2) == Approx(rms_on(a.positions, partial.positions, partial.valid, false)).epsilon(1e-3));
  }
  // More regularization, a worse fit to the observed part (monotone in σ²).
  CHECK(r->observed_rms(1e-8) < r->observed_rms(1e-5));
  CHECK(r->observed_rms(1e-5) < r->observed_rms(1e-2));
  // Through a shared Synthesizer: the same positions to float rounding; one made for another model is refused.
  const auto synth = std::make_shared<const Synthesizer>(m.shape);
  auto rs = Reconstructor::create(m, partial, synth);
  REQUIRE(rs.ok());
  for (double s2 : {0.0, 1e-6}) {
    const mesh::Mesh a = rs->at(s2, 1e-3), b = r->at(s2, 1e-3);
    CHECK((a.positions - b.positions).cwiseAbs().maxCoeff() < 1e-6f);
    CHECK(a.colors == b.colors);
    CHECK(a.triangles == b.triangles);
  }
  const MorphableModel other = *build_model(faces(6, 900));
  CHECK(Reconstructor::create(other, synth::random_simple_face(1, kSmall), synth).status().message() ==
        "the shape synthesizer was made for another model");
  mesh::Mesh bad = partial;
  bad.positions(0, 100) = std::nanf("");
  bad.valid[100] = 1;
  CHECK(Reconstructor::create(m, bad).status().message().find("not finite") != std::string::npos);
}

TEST_CASE("Reconstructor: a shared InferenceBasis gives the same reconstruction, bit for bit", "[model][eq8]") {
  // The probes of C's orthogonality, made once per model, decide the same sum as when each example probes
  // for itself: the same coefficients, colours and observed RMS exactly, on an orthogonal model (the
  // complement sum D − C_mᵀC_m) and on one whose columns are not orthogonal (the direct sum).
  MorphableModel m = *build_model(faces(16, 500));
  MorphableModel skew = m;
  skew.shape.basis.col(1) += 0.3f * skew.shape.basis.col(0);  // not orthogonal: the direct sum
  for (const MorphableModel* model : {&m, &skew}) {
    const auto basis = InferenceBasis::make(*model, true);
    CHECK(basis->shape.orthogonal == (model == &m));
    CHECK(basis->texture.orthogonal);
    for (const std::uint64_t seed : {4242u, 77u}) {
      mesh::Mesh partial = synth::random_simple_face(seed, kSmall);
      partial.valid = synth::demo_hole_mask(partial);
      auto plain = Reconstructor::create(*model, partial);
      auto shared = Reconstructor::create(*model, partial, basis);
      REQUIRE(plain.ok());
      INFO(shared.status().message());
      REQUIRE(shared.ok());
      for (double s2 : {0.0, 1e-6}) {
        CHECK(shared->shape_coefficients(s2) == plain->shape_coefficients(s2));
        CHECK(shared->texture_coefficients(s2) == plain->texture_coefficients(s2));
        CHECK(shared->observed_rms(s2) == plain->observed_rms(s2));
      }
    }
  }
  // One made for another model is refused, and so is none.
  const MorphableModel other = *build_model(faces(6, 900));
  CHECK(Reconstructor::create(other, synth::random_simple_face(1, kSmall), InferenceBasis::make(m, false)).status().message() ==
        "the inference basis was made for another model");
  CHECK(!Reconstructor::create(m, synth::random_simple_face(1, kSmall), std::shared_ptr<const InferenceBasis>()).ok());
}
