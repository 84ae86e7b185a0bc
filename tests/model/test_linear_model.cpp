// The PCA / PPCA slice of the paper's sec. 3, checked against closed forms and independent computations.
// Tolerances: float32 bases, so reconstructions are compared relative to the data's scale at 1e-4.
#include <catch2/catch.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>

#include "rmorph/model/linear_model.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;
using namespace rmorph::model;

namespace {
MatrixXf gaussian_data(Eigen::Index d, Eigen::Index m, std::uint64_t seed, double scale = 1.0) {
  synth::Rng rng(seed);
  MatrixXf x(d, m);
  for (Eigen::Index j = 0; j < m; ++j)
    for (Eigen::Index i = 0; i < d; ++i) x(i, j) = static_cast<float>(scale * rng.gaussian() + 0.1 * i);
  return x;
}
double rel(const VectorXf& a, const VectorXf& b) {
  return (a - b).cast<double>().norm() / std::max(1e-30, b.cast<double>().norm());
}
}  // namespace

TEST_CASE("PCA: Gram and SVD routes agree and match the sample covariance", "[model][pca]") {
  for (auto [d, m] : {std::pair<Eigen::Index, Eigen::Index>{80, 7}, {12, 9}}) {  // Gram (m <= d/4), SVD
    CAPTURE(d, m);
    const MatrixXf x = gaussian_data(d, m, 42);
    auto model = build_pca(x);
    REQUIRE(model.ok());
    REQUIRE(model->check().ok());
    CHECK(model->components() == std::min(d, m - 1));
    // Independent: eigenvalues of the sample covariance (1/(m−1)) Σ (x − x̄)(x − x̄)ᵀ, d×d.
    const MatrixXd xc = x.cast<double>().colwise() - x.cast<double>().rowwise().mean();
    const MatrixXd cov = xc * xc.transpose() / static_cast<double>(m - 1);
    const VectorXd ev = Eigen::SelfAdjointEigenSolver<MatrixXd>(cov).eigenvalues().reverse();
    for (Eigen::Index i = 0; i < model->components(); ++i) {
      CHECK(model->w[i] * model->w[i] == Approx(ev[i]).epsilon(1e-5));
      // Columns of C are orthogonal with norm wᵢ and are eigenvectors of the covariance.
      const VectorXd c = model->basis.col(i).cast<double>();
      CHECK(c.norm() == Approx(model->w[i]).epsilon(1e-5));
      CHECK((cov * c - ev[i] * c).norm() <= 1e-4 * ev[i] * c.norm());
    }
    // Training coefficients at σ² = 0 have identity sample covariance (α ~ N(0, I)).
    MatrixXd a(model->components(), m);
    for (Eigen::Index j = 0; j < m; ++j) a.col(j) = coefficients(*model, x.col(j), 0.0);
    const MatrixXd acov = a * a.transpose() / static_cast<double>(m - 1);
    CHECK((acov - MatrixXd::Identity(acov.rows(), acov.cols())).cwiseAbs().maxCoeff() < 1e-4);
  }
}

TEST_CASE("PCA refuses unusable input", "[model][pca]") {
  CHECK(build_pca(MatrixXf(10, 1)).status().code() == StatusCode::kInvalidArgument);
  MatrixXf x = gaussian_data(10, 4, 1);
  x(3, 2) = std::nanf("");
  CHECK(build_pca(x).status().message() == "PCA examples contain a non-finite value");
  PcaOptions two;
  two.max_components = 2;
  CHECK(build_pca(gaussian_data(10, 6, 1), two)->components() == 2);
}

TEST_CASE("eq. 6: reconstruction limits and the brute-force ridge solve", "[model][eq6]") {
  const MatrixXf x = gaussian_data(90, 8, 7, 3.0);
  const LinearModel model = *build_pca(x);
  SECTION("σ² → 0 returns a training example") {
    for (Eigen::Index j = 0; j < x.cols(); ++j) CHECK(rel(reconstruct(model, x.col(j), 0.0), x.col(j)) < 1e-5);
  }
  SECTION("σ² → ∞ returns the mean") {
    const VectorXf r = reconstruct(model, x.col(3), 1e12);
    CHECK(rel(r, model.mean) < 1e-6);
  }
  SECTION("equals (CᵀC + σ²I)⁻¹Cᵀ(x − x̄) solved directly") {
    const VectorXf probe = gaussian_data(90, 1, 99, 3.0).col(0);  // not a training example
    const MatrixXd c = model.basis.cast<double>();
    for (double s2 : {0.0, 0.01, 1.0, 30.0, 1e4}) {
      CAPTURE(s2);
      const MatrixXd a = c.transpose() * c + s2 * MatrixXd::Identity(c.cols(), c.cols());
      const VectorXd brute = a.ldlt().solve(c.transpose() * (probe - model.mean).cast<double>());
      const VectorXd ours = coefficients(model, probe, s2);
      CHECK((ours - brute).norm() <= 1e-5 * std::max(1.0, brute.norm()));
    }
  }
}

TEST_CASE("eq. 7: df(σ²) is k at 0 and decreases monotonically", "[model][eq7]") {
  const LinearModel model = *build_pca(gaussian_data(60, 11, 3));
  CHECK(degrees_of_freedom(model, 0.0) == Approx(10.0));
  double previous = degrees_of_freedom(model, 0.0);
  for (double s2 = 1e-4; s2 < 1e6; s2 *= 1.7) {
    const double df = degrees_of_freedom(model, s2);
    CHECK(df < previous);
    previous = df;
  }
  CHECK(previous < 1e-3);
  // Closed form for a single component: w²/(w² + σ²).
  LinearModel one = model;
  one.basis = model.basis.leftCols(1);
  one.w = model.w.head(1);
  const double w2 = one.w[0] * one.w[0];
  CHECK(degrees_of_freedom(one, w2) == Approx(0.5));
  CHECK(variance_sum(model) == Approx(model.w.squaredNorm()));
}

TEST_CASE("eq. 8: partial inference equals the ridge solve on the observed rows", "[model][eq8]") {
  const MatrixXf x = gaussian_data(120, 10, 5, 2.0);
  const LinearModel model = *build_pca(x);
  const VectorXf probe = gaussian_data(120, 1, 77, 2.0).col(0);
  MaskX observed = MaskX::Ones(120);
  for (Eigen::Index i = 0; i < 120; ++i) observed[i] = (i % 3 == 0 || i > 90) ? 0 : 1;
  auto inf = PartialInference::create(model, observed, probe);
  REQUIRE(inf.ok());
  // Independent: gather C' and d' explicitly.
  std::vector<Eigen::Index> rows;
  for (Eigen::Index i = 0; i < 120; ++i)
    if (observed[i]) rows.push_back(i);
  CHECK(inf->observed_count() == static_cast<Eigen::Index>(rows.size()));
  MatrixXd cp(rows.size(), model.components());
  VectorXd dp(rows.size());
  for (std::size_t r = 0; r < rows.size(); ++r) {
    cp.row(static_cast<Eigen::Index>(r)) = model.basis.row(rows[r]).cast<double>();
    dp[static_cast<Eigen::Index>(r)] = probe[rows[r]] - model.mean[rows[r]];
  }
  for (double s2 : {0.0, 0.1, 4.0, 1e3}) {
    CAPTURE(s2);
    const MatrixXd a = cp.transpose() * cp + s2 * MatrixXd::Identity(cp.cols(), cp.cols());
    const VectorXd brute = a.ldlt().solve(cp.transpose() * dp);
    CHECK((inf->coefficients(s2) - brute).norm() <= 1e-6 * std::max(1.0, brute.norm()));
    CHECK(inf->observed_residual2(s2) == Approx((dp - cp * brute).squaredNorm()).epsilon(1e-6));
    if (s2 > 0) {
      const MatrixXd post = s2 * a.inverse();
      CHECK((inf->posterior_covariance(s2) - post).norm() <= 1e-6 * post.norm());
    }
    const Eigen::JacobiSVD<MatrixXd> svd(cp);
    const VectorXd w2 = svd.singularValues().array().square();
    CHECK(inf->degrees_of_freedom(s2) == Approx((w2.array() / (w2.array() + s2)).sum()).epsilon(1e-9));
  }
  // With everything observed, eq. 8 is eq. 6.
  auto full = PartialInference::create(model, MaskX::Ones(120), probe);
  CHECK((full->coefficients(0.5) - coefficients(model, probe, 0.5)).norm() < 1e-6);
  // Bad input.
  CHECK_FALSE(PartialInference::create(model, MaskX::Zero(120), probe).ok());
  CHECK_FALSE(PartialInference::create(model, MaskX::Ones(7), probe).ok());
}

namespace {
/// eq. 8 by brute force on the explicitly gathered observed rows (the pseudo-inverse at σ² = 0, through
/// an SVD that drops singular values below 1e-6·s₀): checks coefficients and the residual at several σ².
void check_against_gathered_rows(const LinearModel& model, const MaskX& observed, const VectorXf& x) {
  auto inf = PartialInference::create(model, observed, x);
  REQUIRE(inf.ok());
  std::vector<Eigen::Index> rows;
  for (Eigen::Index i = 0; i < observed.size(); ++i)
    if (observed[i]) rows.push_back(i);
  MatrixXd cp(rows.size(), model.components());
  VectorXd dp(rows.size());
  for (std::size_t r = 0; r < rows.size(); ++r) {
    cp.row(static_cast<Eigen::Index>(r)) = model.basis.row(rows[r]).cast<double>();
    dp[static_cast<Eigen::Index>(r)] = x[rows[r]] - model.mean[rows[r]];
  }
  for (double s2 : {0.0, 1e-4, 0.1, 10.0}) {
    CAPTURE(s2);
    VectorXd brute;
    if (s2 > 0) {
      const MatrixXd a = cp.transpose() * cp + s2 * MatrixXd::Identity(cp.cols(), cp.cols());
      brute = a.ldlt().solve(cp.transpose() * dp);
    } else {
      Eigen::JacobiSVD<MatrixXd> svd(cp, Eigen::ComputeThinU | Eigen::ComputeThinV);
      svd.setThreshold(1e-6);
      brute = svd.solve(dp);
    }
    CHECK((inf->coefficients(s2) - brute).norm() <= 1e-6 * std::max(1.0, brute.norm()));
    CHECK(inf->observed_residual2(s2) == Approx((dp - cp * brute).squaredNorm()).epsilon(1e-6).margin(1e-9));
  }
}
}  // namespace

TEST_CASE("eq. 8: the Gram's sum over several blocks of rows, an odd row count and a component count that fills no tile", "[model][eq8]") {
  // accumulate_observed sums the Gram over blocks of 1,024 gathered rows (in wasm with tiles of 4 × 2
  // components, two rows at a time): here 2,161 missing rows (complement: three blocks, the last odd) and
  // 2,881 observed (direct: three blocks, the last odd), with k = 13.
  const Eigen::Index d = 3 * 2401;
  const LinearModel pca = *build_pca(gaussian_data(d, 14, 5, 1.0));
  REQUIRE(pca.components() == 13);
  const VectorXf x = gaussian_data(d, 1, 17, 1.0).col(0);
  for (double f : {0.3, 0.6}) {
    CAPTURE(f);
    MaskX m = MaskX::Ones(d);
    for (Eigen::Index i = 0; i < d; ++i) m[i] = (static_cast<double>((i * 37) % d) < f * static_cast<double>(d)) ? 0 : 1;
    check_against_gathered_rows(pca, m, x);
  }
}

TEST_CASE("eq. 8: the Gram as D minus the missing rows agrees with the direct sum, and is not used where it would mislead", "[model][eq8]") {
  // PartialInference::create takes C'ᵀC' = diag(‖cⱼ‖²) − C_mᵀC_m when C's columns are orthogonal and
  // fewer rows are missing than observed; otherwise (or where a column keeps < 1 % of its energy in the
  // observed rows) the direct sum. Every case must agree with the gathered rows to 1e-6.
  const Eigen::Index d = 300;
  const LinearModel pca = *build_pca(gaussian_data(d, 13, 8, 1.5));  // orthogonal columns, k = 12
  const VectorXf x = gaussian_data(d, 1, 91, 1.5).col(0);
  auto pattern = [&](double fraction_missing) {
    MaskX m = MaskX::Ones(d);
    for (Eigen::Index i = 0; i < d; ++i) m[i] = (static_cast<double>((i * 37) % d) < fraction_missing * d) ? 0 : 1;
    return m;
  };
  for (double f : {0.1, 0.25, 0.49, 0.6}) {  // complement path, then (0.6) the direct one
    CAPTURE(f);
    check_against_gathered_rows(pca, pattern(f), x);
  }
  SECTION("a basis whose columns are not orthogonal takes the direct sum") {
    LinearModel skew = pca;
    synth::Rng rng(3);
    MatrixXf mix = MatrixXf::Identity(skew.components(), skew.components());
    for (Eigen::Index j = 1; j < mix.cols(); ++j) mix(j - 1, j) = static_cast<float>(0.3 * rng.gaussian());
    skew.basis = pca.basis * mix;
    check_against_gathered_rows(skew, pattern(0.25), x);
  }
  SECTION("a column carried only by missing rows: at σ² = 0 it gets the pseudo-inverse's 0") {
    MaskX observed = pattern(0.25);
    LinearModel local = pca;
    // Replace the last column by one supported on missing rows only, orthogonal to the others.
    VectorXd c = VectorXd::Zero(d);
    for (Eigen::Index i = 0; i < d; ++i)
      if (!observed[i]) c[i] = std::sin(0.3 * static_cast<double>(i));
    // c ⊥ cⱼ needs only c ⊥ (cⱼ on the missing rows): project those out, and c stays zero where observed.
    MatrixXd others = pca.basis.leftCols(pca.components() - 1).cast<double>();
    for (Eigen::Index i = 0; i < d; ++i)
      if (observed[i]) others.row(i).setZero();
    c -= others * (others.transpose() * others).ldlt().solve(others.transpose() * c);
    local.basis.col(local.components() - 1) = (0.5 * c / c.norm()).cast<float>();
    check_against_gathered_rows(local, observed, x);
    CHECK(std::abs(PartialInference::create(local, observed, x)->coefficients(0.0)[local.components() - 1]) < 1e-9);
  }
}

TEST_CASE("eq. 9: held-out σ² recovers the noise of data drawn from the PPCA model", "[model][eq9]") {
  // Data from eq. 5 with a known C (d = 400, k = 4) and σ² = 0.04; the model keeps the true 4 components.
  const Eigen::Index d = 400, k = 4;
  const double true_sigma2 = 0.04;
  synth::Rng rng(2024);
  MatrixXd c(d, k);
  for (Eigen::Index i = 0; i < d; ++i)
    for (Eigen::Index j = 0; j < k; ++j) c(i, j) = (3.0 - j) * rng.gaussian() * 0.2;
  auto draw = [&](Eigen::Index count) {
    MatrixXf x(d, count);
    for (Eigen::Index s = 0; s < count; ++s) {
      VectorXd a(k);
      for (Eigen::Index j = 0; j < k; ++j) a[j] = rng.gaussian();
      VectorXd v = c * a;
      for (Eigen::Index i = 0; i < d; ++i) v[i] += std::sqrt(true_sigma2) * rng.gaussian() + 1.0;
      x.col(s) = v.cast<float>();
    }
    return x;
  };
  PcaOptions opts;
  opts.max_components = static_cast<int>(k);
  const LinearModel model = *build_pca(draw(300), opts);
  auto s2 = estimate_sigma2_heldout(model, draw(200));
  REQUIRE(s2.ok());
  CHECK(*s2 == Approx(true_sigma2).epsilon(0.05));
  // It is a fixed point: reconstructing at σ² gives back σ² by eq. 9.
  const MatrixXf test = draw(50);
  const double fixed = *estimate_sigma2_heldout(model, test);
  double tr = 0.0;
  for (Eigen::Index j = 0; j < test.cols(); ++j) {
    const VectorXd z = (test.col(j) - model.mean).cast<double>();
    const VectorXd zhat = (reconstruct(model, test.col(j), fixed) - model.mean).cast<double>();
    tr += z.dot(z) - zhat.dot(z);
  }
  CHECK(tr / static_cast<double>(d * test.cols()) == Approx(fixed).epsilon(1e-3));
  CHECK_FALSE(estimate_sigma2_heldout(model, MatrixXf(3, 2)).ok());
}

TEST_CASE("eq. 8 with a model of the mean alone (0 components) infers nothing and keeps the data as residual", "[model][eq8]") {
  model::LinearModel m;
  m.mean = VectorXf::Constant(6, 1.0f);
  m.basis = MatrixXf::Zero(6, 0);
  VectorXf x = VectorXf::Constant(6, 3.0f);
  MaskX observed = MaskX::Ones(6);
  observed[4] = 0;
  const auto p = model::PartialInference::create(m, observed, x);
  REQUIRE(p.ok());
  CHECK(p->coefficients(0.5).size() == 0);
  CHECK(p->observed_residual2(0.5) == Approx(5 * 4.0));  // five observed coordinates, each 3 − 1
  CHECK(p->degrees_of_freedom(0.5) == 0.0);
}
