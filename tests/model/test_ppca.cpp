// PPCA by EM with missing data, σ² by held-out data and cross-validation, predictive variance and the
// uses of the model (paper sec. 3). Tolerances are stated per check; sizes are small so the suite stays
// fast under wasm.
#include <catch2/catch.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <cmath>

#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/ppca.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "model/ppca_data.hpp"

using namespace rmorph;
using namespace rmorph::model;
using namespace rmorph::test;

namespace {

/// Largest principal angle between the column spans of a and b (radians).
double largest_angle(const MatrixXd& a, const MatrixXd& b) {
  const MatrixXd qa = Eigen::HouseholderQR<MatrixXd>(a).householderQ() * MatrixXd::Identity(a.rows(), a.cols());
  const MatrixXd qb = Eigen::HouseholderQR<MatrixXd>(b).householderQ() * MatrixXd::Identity(b.rows(), b.cols());
  // sin θ_max = ‖(I − QaQaᵀ)Qb‖₂ (accurate for small angles).
  const MatrixXd r = qb - qa * (qa.transpose() * qb);
  return std::asin(std::min(1.0, Eigen::JacobiSVD<MatrixXd>(r).singularValues()[0]));
}

void check_non_decreasing(const std::vector<double>& ll) {
  for (std::size_t t = 1; t < ll.size(); ++t) {
    CAPTURE(t, ll[t - 1], ll[t]);
    // Tolerance 1e-8 relative: rounding of the log-likelihood at convergence (seen up to 3.4e-9 under
    // wasm, where the missing-row Grams are prefix-sum differences); a real EM fault is far larger.
    CHECK(ll[t] >= ll[t - 1] - 1e-8 * std::abs(ll[t - 1]));
  }
}

}  // namespace

TEST_CASE("EM without missing data converges to the PCA subspace and variances", "[model][em]") {
  const Truth t = make_truth(20, 3, 0.01, 7);
  const ExampleData data = draw(t, 40, Missing::kNone, 0.0, 8);
  EmOptions o;
  o.components = 3;
  o.tolerance = 1e-14;
  o.max_iterations = 3000;
  auto em = fit_ppca(data, o);
  REQUIRE(em.ok());
  REQUIRE(em->model.check().ok());
  check_non_decreasing(em->log_likelihood);
  auto pca = build_pca(data.values);
  REQUIRE(pca.ok());
  const double angle = largest_angle(em->model.basis.cast<double>(), pca->basis.leftCols(3).cast<double>());
  CAPTURE(em->iterations, angle);
  CHECK(angle < 1e-4);
  // ML PPCA (Tipping & Bishop eq. 7–8): wᵢ² + σ² are the sample variances with 1/m, and σ² the mean of the
  // discarded ones over d − k directions.
  const double m = 40.0;
  for (Eigen::Index i = 0; i < 3; ++i) {
    CHECK(em->model.w[i] * em->model.w[i] + em->model.sigma2 ==
          Approx(pca->w[i] * pca->w[i] * (m - 1) / m).epsilon(1e-4));
  }
  const double discarded = pca->w.tail(pca->w.size() - 3).squaredNorm() * (m - 1) / m / (60.0 - 3.0);
  CHECK(em->model.sigma2 == Approx(discarded).epsilon(1e-4));
  CHECK((em->model.mean - pca->mean).cwiseAbs().maxCoeff() < 1e-4f);
}

TEST_CASE("EM recovers a known PPCA with 30 % of vertices missing — held-out and CV σ²", "[model][em][eq9]") {
  const Truth t = make_truth(60, 4, 0.04, 11, 20.0);
  for (Missing missing : {Missing::kRandom, Missing::kBlocks}) {
    CAPTURE(missing == Missing::kRandom ? "random" : "blocks");
    const ExampleData data = draw(t, 300, missing, 0.3, missing == Missing::kRandom ? 12 : 13);
    CHECK(data.missing_fraction() == Approx(0.3).margin(0.02));
    EmOptions o;
    o.components = 4;
    // Capped: with 30 % missing this EM (missing values latent) converges slowly; at 100 iterations it is
    // not converged by EmOptions::tolerance (the gains still decay geometrically, ρ close to 1), but the
    // estimates are within the tolerances below.
    o.max_iterations = 100;
    auto em = fit_ppca(data, o);
    REQUIRE(em.ok());
    check_non_decreasing(em->log_likelihood);
    CAPTURE(em->iterations, em->model.sigma2);
    CHECK(em->model.sigma2 == Approx(t.sigma2).epsilon(0.05));
    CHECK(largest_angle(em->model.basis.cast<double>(), t.c) < 0.05);

    // Held-out (eq. 9 with eq. 8 reconstructions): model from 240, test on the other 60.
    std::vector<Eigen::Index> train, test;
    for (Eigen::Index j = 0; j < 300; ++j) (j < 240 ? train : test).push_back(j);
    const ExampleData tr = data.subset(train);
    auto em_train = fit_ppca(tr, o);
    REQUIRE(em_train.ok());
    auto heldout = estimate_sigma2_heldout(em_train->model, data.subset(test));
    REQUIRE(heldout.ok());
    CAPTURE(*heldout);
    CHECK(*heldout == Approx(t.sigma2).epsilon(0.10));

    CrossValidationOptions cv;
    cv.em = o;
    cv.em.max_iterations = 60;
    if (missing == Missing::kBlocks) cv.folds = 5;  // the 10-fold default runs on the random case
    auto s2cv = estimate_sigma2_cv(data, cv);
    REQUIRE(s2cv.ok());
    CAPTURE(*s2cv);
    CHECK(*s2cv == Approx(t.sigma2).epsilon(0.10));
  }
}

TEST_CASE("CV σ² ignores vertices that no training example of a fold observes", "[model][em][eq9]") {
  // A complete reference among partial examples: vertices 0–14 are observed by example 0 alone. In the
  // fold that holds example 0 out, no model exists there (EM leaves those coordinates at 0); before this
  // was handled, they entered eq. 9 with the example's whole coordinates as the "residual" and σ² came out
  // at 0.153 here against the true 0.04 (on the default model's data: 14.3 mm² against 0.084).
  const Truth t = make_truth(60, 4, 0.04, 21, 20.0);
  ExampleData data = draw(t, 120, Missing::kNone, 0.0, 22);
  synth::Rng rng(23);
  data.observed = VertexMask::Ones(data.num_vertices(), data.count());
  for (Eigen::Index j = 1; j < data.count(); ++j)
    for (Eigen::Index v = 0; v < data.num_vertices(); ++v)
      if (v < 15 || rng.uniform() < 0.1) data.observed(v, j) = 0;
  CrossValidationOptions cv;
  cv.folds = 5;
  cv.em.components = 4;
  cv.em.max_iterations = 60;
  auto s2 = estimate_sigma2_cv(data, cv);
  REQUIRE(s2.ok());
  CAPTURE(*s2, t.sigma2);
  CHECK(*s2 == Approx(t.sigma2).epsilon(0.10));
}

TEST_CASE("EM and CV σ² on data without variation (a scanner's constant vertex colour) with holes", "[model][em][eq9]") {
  // Issue 17 item 3: real registered faces whose vertex colours were one grey everywhere made
  // `build --sigma2 cv` fail with "fold 0: partial inference: observed coordinate 156 is not finite": with
  // no variance, σ²'s floor was 0 and EM's k×k systems singular. Colours constant, 40 % of vertices
  // missing at random, a few vertices varying slightly and a few exactly constant per channel.
  const Truth t = make_truth(50, 3, 0.01, 31);
  for (const double spread : {0.0, 1e-4}) {
    ExampleData data = draw(t, 24, Missing::kRandom, 0.4, 32);
    synth::Rng rng(33);
    for (Eigen::Index j = 0; j < data.count(); ++j)
      for (Eigen::Index i = 0; i < data.dim(); ++i) data.values(i, j) = static_cast<float>(0.6 + spread * rng.gaussian());
    CAPTURE(spread);
    EmOptions em;
    em.components = 4;
    em.max_iterations = 40;
    auto r = fit_ppca(data, em);
    REQUIRE(r.ok());
    CHECK(r->model.mean.allFinite());
    CHECK(r->model.basis.allFinite());
    CHECK((r->model.mean.array() - 0.6f).abs().maxCoeff() < 1e-3f);  // the mean is the constant
    CrossValidationOptions cv;
    cv.folds = 4;
    cv.em = em;
    auto s2 = estimate_sigma2_cv(data, cv);
    REQUIRE(s2.ok());
    CHECK(std::isfinite(*s2));
    CHECK(*s2 >= 0.0);
    CHECK(*s2 <= 4.0 * spread * spread + 1e-12);  // no more than the data's own variance (none, or spread²)
  }
}

TEST_CASE("unobserved_vertices lists the vertices no example observes", "[model][em]") {
  ExampleData data;
  data.values = MatrixXf::Zero(3 * 5, 3);
  CHECK(data.unobserved_vertices().empty());  // no mask: complete
  data.observed = VertexMask::Ones(5, 3);
  data.observed.row(1).setZero();
  data.observed.row(4).setZero();
  data.observed(4, 2) = 1;  // vertex 4: one example is enough
  data.observed.row(3).setZero();
  CHECK(data.unobserved_vertices() == std::vector<Eigen::Index>{1, 3});
  CHECK(data.subset({0, 1}).unobserved_vertices() == std::vector<Eigen::Index>{1, 3, 4});
}

TEST_CASE("EM is stepped, honours k = m − 1 by default, cancels, and refuses bad input", "[model][em]") {
  const Truth t = make_truth(10, 2, 0.01, 3);
  const ExampleData data = draw(t, 8, Missing::kRandom, 0.2, 4);
  auto em = PpcaEm::create(data);
  REQUIRE(em.ok());
  const EmStepReport r1 = em->step();
  const EmStepReport r2 = em->step();
  CHECK(r1.iteration == 1);
  CHECK(r2.log_likelihood >= r1.log_likelihood);
  CHECK(em->model().components() == 7);
  CancelToken cancel;
  cancel.cancel();
  CHECK(fit_ppca(data, {}, nullptr, &cancel).status().code() == StatusCode::kCancelled);
  EmOptions bad;
  bad.components = 8;
  CHECK(PpcaEm::create(data, bad).status().code() == StatusCode::kInvalidArgument);
  ExampleData empty = data;
  empty.observed.col(2).setZero();
  CHECK(PpcaEm::create(empty).status().message() == "example 2 has no observed vertex");
}

TEST_CASE("predictive variance equals the brute-force posterior", "[model][eq8]") {
  const Truth t = make_truth(12, 5, 0.01, 21);
  const ExampleData data = draw(t, 30, Missing::kNone, 0.0, 22);
  auto model = build_pca(data.values);
  REQUIRE(model.ok());
  const ExampleData probe = draw(t, 1, Missing::kRandom, 0.4, 23);
  const MaskX mask = probe.coordinate_mask(0);
  VectorXf x = probe.values.col(0);
  for (Eigen::Index i = 0; i < x.size(); ++i)
    if (mask[i] == 0) x[i] = 0.0f;
  auto p = PartialInference::create(*model, mask, x);
  REQUIRE(p.ok());
  for (double s2 : {0.0, 0.01, 0.5}) {
    CAPTURE(s2);
    // Brute force: posterior of α ∝ N(α; 0, I)·N(x'; x̄' + C'α, σ²I): Σ = (I + C'ᵀC'/σ²)⁻¹ = σ²(C'ᵀC' + σ²I)⁻¹.
    const MatrixXd c = model->basis.cast<double>();
    MatrixXd co(mask.cast<int>().sum(), c.cols());
    for (Eigen::Index i = 0, o = 0; i < c.rows(); ++i)
      if (mask[i] != 0) co.row(o++) = c.row(i);
    const Eigen::Index k = c.cols();
    const MatrixXd sigma = s2 > 0 ? MatrixXd(s2 * (co.transpose() * co + s2 * MatrixXd::Identity(k, k)).inverse())
                                  : MatrixXd::Zero(k, k);
    const VectorXd brute = (c * sigma * c.transpose()).diagonal();
    const VectorXd fast = p->predictive_variance(*model, s2);
    CHECK((fast - brute).cwiseAbs().maxCoeff() <= 1e-9 + 1e-6 * brute.cwiseAbs().maxCoeff());
    CHECK((p->posterior_covariance(s2) - sigma).cwiseAbs().maxCoeff() <= 1e-9 + 1e-6 * sigma.cwiseAbs().maxCoeff());
  }
}

TEST_CASE("uses: caricature, anti-face, morph, polymorph, sampling", "[model][eq10]") {
  std::vector<mesh::Mesh> faces;
  synth::SimpleFaceOptions fo{16, 16, 0.0, 0.0};
  for (std::uint64_t s = 0; s < 6; ++s) faces.push_back(synth::random_simple_face(100 + s, fo));
  auto model = build_model(faces);
  REQUIRE(model.ok());
  auto r = Reconstructor::create(*model, faces[2]);
  REQUIRE(r.ok());
  const VectorXd a = r->shape_coefficients(0.0), b = r->texture_coefficients(0.0);
  const mesh::Mesh same = caricature(*model, a, b, 1.0);
  const double scale = faces[2].positions.cwiseAbs().maxCoeff();
  CHECK((same.positions - faces[2].positions).cwiseAbs().maxCoeff() <= 1e-5 * scale);  // factor 1 = the example
  CHECK((same.colors - faces[2].colors).cwiseAbs().maxCoeff() <= 1e-5);
  const mesh::Mesh anti = caricature(*model, a, b, -1.0);
  const Matrix3Xf mean = unflatten(model->shape.mean);
  CHECK(((anti.positions + same.positions) / 2 - mean).cwiseAbs().maxCoeff() <= 1e-5 * scale);
  const mesh::Mesh car = caricature(*model, a, b, 2.0);
  CHECK(((car.positions - mean) - 2 * (same.positions - mean)).cwiseAbs().maxCoeff() <= 1e-5 * scale);

  auto r0 = Reconstructor::create(*model, faces[0]);
  REQUIRE(r0.ok());
  const mesh::Mesh m0 = morph(*model, r0->shape_coefficients(0), r0->texture_coefficients(0), a, b, 0.0);
  const mesh::Mesh m1 = morph(*model, r0->shape_coefficients(0), r0->texture_coefficients(0), a, b, 1.0);
  CHECK((m0.positions - faces[0].positions).cwiseAbs().maxCoeff() <= 1e-5 * scale);
  CHECK((m1.positions - faces[2].positions).cwiseAbs().maxCoeff() <= 1e-5 * scale);

  // eq. 1 = eq. 10: Σ aᵢSᵢ over the training examples.
  MatrixXd alphas(model->shape.components(), 6), betas(model->texture.components(), 6);
  for (int i = 0; i < 6; ++i) {
    auto ri = Reconstructor::create(*model, faces[static_cast<std::size_t>(i)]);
    REQUIRE(ri.ok());
    alphas.col(i) = ri->shape_coefficients(0);
    betas.col(i) = ri->texture_coefficients(0);
  }
  VectorXd w(6);
  w << 0.1, 0.2, 0.3, 0.15, 0.05, 0.2;
  auto poly = polymorph(*model, alphas, betas, w, w);
  REQUIRE(poly.ok());
  Matrix3Xf direct = Matrix3Xf::Zero(3, faces[0].num_vertices());
  for (int i = 0; i < 6; ++i) direct += static_cast<float>(w[i]) * faces[static_cast<std::size_t>(i)].positions;
  CHECK((poly->positions - direct).cwiseAbs().maxCoeff() <= 1e-5 * scale);
  VectorXd bad = w;
  bad[0] = 1.5;
  CHECK(polymorph(*model, alphas, betas, bad, w).status().code() == StatusCode::kInvalidArgument);

  const mesh::Mesh s1 = sample(*model, 5), s2 = sample(*model, 5), s3 = sample(*model, 6);
  CHECK(s1.positions == s2.positions);
  CHECK(s1.positions != s3.positions);
}

namespace {

/// A face-class example with real holes: the true face of a simulated scan (synth::make_scan), in
/// reference topology, with Gaussian noise of `noise_m` per coordinate; a reference vertex is observed
/// when a scan vertex samples a reference triangle it is a corner of, so the scan's holes (eyes, nostrils,
/// under the chin, cut boundaries, dropouts) become missing vertices.
struct SynthExample {
  mesh::Mesh truth;    // complete, noise-free
  mesh::Mesh partial;  // noisy, with valid = observed
};

SynthExample synth_example(const synth::FaceClass& fc, std::uint64_t seed, double noise_m, double missing) {
  synth::ScanOptions so;
  so.min_vertices = 1500;
  so.max_vertices = 2000;
  so.missing = missing;
  auto scan = synth::make_scan(fc, so, seed);
  REQUIRE(scan.ok());
  SynthExample e;
  e.truth = scan->face;
  e.partial = scan->face;
  e.partial.valid = MaskX::Zero(fc.num_vertices());
  for (std::int32_t t : scan->ref_triangle)
    for (int c = 0; c < 3; ++c) e.partial.valid[fc.reference.triangles(c, t)] = 1;
  synth::Rng rng(seed ^ 0x5eedULL);
  for (Eigen::Index i = 0; i < e.partial.positions.size(); ++i)
    e.partial.positions.data()[i] += static_cast<float>(noise_m * rng.gaussian());
  return e;
}

}  // namespace

TEST_CASE("on synth face-class data with holes the CV-regularized model completes held-out faces better, "
          "with lower df", "[model][em][eq8][synth]") {
  // The paper's "less complex but as powerful": 30 noisy training faces (12 true modes, k = m − 1 = 29
  // components) with scan holes; 8 held-out, very partial faces are completed from their observed vertices
  // and compared with the noise-free truth on the missing ones.
  auto fc = synth::procedural_face_class({24, 24});
  REQUIRE(fc.ok());
  const double noise = 2e-3;  // 2 mm per coordinate
  std::vector<mesh::Mesh> train;
  for (std::uint64_t s = 0; s < 30; ++s) train.push_back(synth_example(*fc, 100 + s, noise, 0.25).partial);
  auto data = example_data(train, false);
  REQUIRE(data.ok());
  CAPTURE(data->missing_fraction());
  CHECK(data->missing_fraction() > 0.05);
  CHECK(data->missing_fraction() < 0.6);
  auto em = fit_ppca(*data);
  REQUIRE(em.ok());
  check_non_decreasing(em->log_likelihood);
  CAPTURE(em->iterations, em->converged);
  auto s2 = estimate_sigma2_cv(*data);  // 10-fold
  REQUIRE(s2.ok());
  CAPTURE(*s2, noise * noise);
  CHECK(*s2 > 0.0);
  MorphableModel mm;
  mm.shape = em->model;
  mm.triangles = fc->reference.triangles;
  double err_reg = 0.0, err_plain = 0.0;
  Eigen::Index hidden = 0;
  for (std::uint64_t s = 0; s < 8; ++s) {
    // A scan with 60 % of its vertices in holes and cuts, of which every 10th vertex is kept: a very
    // partial example (as from sparse feature points), where eq. 8's fit at σ² = 0 overfits the noise.
    SynthExample e = synth_example(*fc, 900 + s, noise, 0.6);
    for (Eigen::Index v = 0; v < e.partial.num_vertices(); ++v)
      if (v % 10 != 0) e.partial.valid[v] = 0;
    auto r = Reconstructor::create(mm, e.partial);
    REQUIRE(r.ok());
    const mesh::Mesh reg = r->at(*s2, 0.0), plain = r->at(0.0, 0.0);
    for (Eigen::Index v = 0; v < e.truth.num_vertices(); ++v) {
      if (e.partial.valid[v] != 0) continue;
      ++hidden;
      err_reg += (reg.positions.col(v) - e.truth.positions.col(v)).squaredNorm();
      err_plain += (plain.positions.col(v) - e.truth.positions.col(v)).squaredNorm();
    }
  }
  REQUIRE(hidden > 0);
  const double rms_reg = std::sqrt(err_reg / static_cast<double>(hidden));
  const double rms_plain = std::sqrt(err_plain / static_cast<double>(hidden));
  const double df_reg = degrees_of_freedom(mm.shape, *s2), df_plain = degrees_of_freedom(mm.shape, 0.0);
  CAPTURE(rms_reg, rms_plain, df_reg, df_plain);
  CHECK(rms_reg < rms_plain);
  CHECK(df_reg < df_plain);
  CHECK(df_plain == Approx(29.0).epsilon(1e-9));
}
