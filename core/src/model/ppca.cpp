// PPCA by EM with missing data and the σ² estimators of the paper's sec. 3 (eq. 5, eq. 8, eq. 9).
// Papers: Tipping & Bishop, "Probabilistic principal component analysis", JRSS B 61(3), 1999 (EM, sec. 3.2
// and appendix A.5); Ilin & Raiko, "Practical approaches to principal component analysis in the presence
// of missing values", JMLR 11, 2010 (sec. 3: the per-example posterior over the observed rows); Basso,
// Vetter & Blanz (the paper) eq. 8 and eq. 9.
//
// EM here (complete data = observed x, missing x, α): with C_o the observed rows of C for example j,
//   E-step:  Mⱼ = C_oᵀC_o + σ²I,  ᾱⱼ = Mⱼ⁻¹ C_oᵀ(x_o − x̄_o),  Σⱼ = σ² Mⱼ⁻¹   (posterior of α)
//            missing x_i: E[x_i] = x̄_i + c_iᵀᾱⱼ, E[x_i α̃ᵀ] = c̃_iᵀ E[α̃α̃ᵀ]   (α̃ = [α; 1], c̃ = [c; x̄_i])
//   M-step:  [C x̄] = B A⁻¹ with A = Σⱼ E[α̃ⱼα̃ⱼᵀ], B = Σⱼ E[xⱼ α̃ⱼᵀ];
//            σ² = (Σⱼ E‖xⱼ‖² − tr([C x̄]ᵀ B)) / (d·m).
// Structure: C_oᵀC_o = CᵀC − C_mᵀC_m (C_m the missing rows) when few are missing, so an example costs
// O(|missing|·k² + k³) and the big products are one blocked pass over the data each.
#include "rmorph/model/ppca.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

namespace rmorph::model {

double ExampleData::missing_fraction() const {
  if (observed.size() == 0) return 0.0;
  const auto seen = observed.cast<Eigen::Index>().sum();
  return 1.0 - static_cast<double>(seen) / static_cast<double>(observed.size());
}

MaskX ExampleData::coordinate_mask(Eigen::Index j) const {
  MaskX out(dim());
  for (Eigen::Index v = 0; v < num_vertices(); ++v) out.segment<3>(3 * v).setConstant(is_observed(v, j) ? 1 : 0);
  return out;
}

ExampleData ExampleData::subset(const std::vector<Eigen::Index>& columns) const {
  ExampleData out;
  out.values.resize(values.rows(), static_cast<Eigen::Index>(columns.size()));
  if (observed.size() != 0) out.observed.resize(observed.rows(), out.values.cols());
  for (std::size_t c = 0; c < columns.size(); ++c) {
    const auto cc = static_cast<Eigen::Index>(c);
    out.values.col(cc) = values.col(columns[c]);
    if (observed.size() != 0) out.observed.col(cc) = observed.col(columns[c]);
  }
  return out;
}

Status ExampleData::check() const {
  if (values.rows() == 0 || values.rows() % 3 != 0) {
    return invalid_argument("example dimension " + std::to_string(values.rows()) + " is not 3 × vertices");
  }
  if (observed.size() != 0 && (observed.rows() != num_vertices() || observed.cols() != count())) {
    return invalid_argument("the observed mask is " + std::to_string(observed.rows()) + "×" +
                            std::to_string(observed.cols()) + ", expected " + std::to_string(num_vertices()) + "×" +
                            std::to_string(count()));
  }
  for (Eigen::Index j = 0; j < count(); ++j) {
    Eigen::Index seen = 0;
    for (Eigen::Index v = 0; v < num_vertices(); ++v) {
      if (!is_observed(v, j)) continue;
      ++seen;
      if (!values.col(j).segment<3>(3 * v).allFinite()) {
        return invalid_argument("example " + std::to_string(j) + ": observed vertex " + std::to_string(v) +
                                " is not finite");
      }
    }
    if (seen == 0) return invalid_argument("example " + std::to_string(j) + " has no observed vertex");
  }
  return ok_status();
}

namespace {

constexpr Eigen::Index kRowBlock = 2048;  // rows per blocked pass (a multiple of 3)

/// Missing coordinate indices of example j.
std::vector<Eigen::Index> missing_rows(const ExampleData& data, Eigen::Index j) {
  std::vector<Eigen::Index> out;
  if (data.observed.size() == 0) return out;
  for (Eigen::Index v = 0; v < data.num_vertices(); ++v) {
    if (data.observed(v, j) == 0) {
      out.push_back(3 * v);
      out.push_back(3 * v + 1);
      out.push_back(3 * v + 2);
    }
  }
  return out;
}

}  // namespace

StatusOr<PpcaEm> PpcaEm::create(const ExampleData& data, const EmOptions& options) {
  RMORPH_RETURN_IF_ERROR(data.check());
  const Eigen::Index d = data.dim();
  const Eigen::Index m = data.count();
  if (m < 2) return invalid_argument("EM needs at least 2 examples, got " + std::to_string(m));
  const Eigen::Index k = options.components < 0 ? m - 1 : options.components;
  if (k < 1 || k > m - 1 || k > d) {
    return invalid_argument("EM: components must be in [1, " + std::to_string(std::min(m - 1, d)) + "], got " +
                            std::to_string(k));
  }
  if (options.max_iterations < 1 || !(options.tolerance >= 0.0) || !(options.sigma2_floor > 0.0)) {
    return invalid_argument("EM: max_iterations must be >= 1, tolerance >= 0 and sigma2_floor > 0");
  }
  PpcaEm em;
  em.data_ = &data;
  em.options_ = options;
  // Offset: the observed mean per coordinate (a coordinate never observed gets 0).
  em.offset_ = VectorXd::Zero(d);
  VectorXd seen = VectorXd::Zero(d);
  for (Eigen::Index j = 0; j < m; ++j) {
    for (Eigen::Index v = 0; v < data.num_vertices(); ++v) {
      if (!data.is_observed(v, j)) continue;
      em.offset_.segment<3>(3 * v) += data.values.col(j).segment<3>(3 * v).cast<double>();
      seen.segment<3>(3 * v).array() += 1.0;
    }
  }
  em.offset_ = em.offset_.cwiseQuotient(seen.cwiseMax(1.0));
  em.mean_ = VectorXd::Zero(d);
  // Initial C: PCA of the mean-imputed data Y (missing = offset), via the m×m Gram YᵀY, blocked.
  // Rows [r0, r0 + rows) of Y, centred on the offset, missing entries 0.
  auto imputed_rows = [&](Eigen::Index r0, Eigen::Index rows) {
    MatrixXd y = data.values.middleRows(r0, rows).cast<double>().colwise() - em.offset_.segment(r0, rows);
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index r = 0; r < rows; ++r)
        if (!data.is_observed((r0 + r) / 3, j)) y(r, j) = 0.0;
    return y;
  };
  MatrixXd gram = MatrixXd::Zero(m, m);
  double total = 0.0;
  for (Eigen::Index r0 = 0; r0 < d; r0 += kRowBlock) {
    const Eigen::Index rows = std::min(kRowBlock, d - r0);
    const MatrixXd y = imputed_rows(r0, rows);
    gram.selfadjointView<Eigen::Lower>().rankUpdate(y.transpose());
    total += y.squaredNorm();
  }
  gram = gram.selfadjointView<Eigen::Lower>();
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram);
  if (eig.info() != Eigen::Success) return internal_error("EM: initial eigen-decomposition failed");
  const VectorXd lambda = (eig.eigenvalues().reverse() / static_cast<double>(m)).cwiseMax(0.0);
  const MatrixXd v = eig.eigenvectors().rowwise().reverse().leftCols(k);
  const double observed_count = 3.0 * static_cast<double>(data.observed.size() == 0
                                                              ? data.num_vertices() * m
                                                              : data.observed.cast<Eigen::Index>().sum());
  const double mean_variance = total / observed_count;
  em.floor_ = options.sigma2_floor * std::max(mean_variance, std::numeric_limits<double>::min());
  const double discarded = lambda.tail(lambda.size() - k).sum() / static_cast<double>(d - k > 0 ? d - k : 1);
  em.sigma2_ = std::max({discarded, 1e-2 * mean_variance, em.floor_});
  // C = Y V / √m = U Λ^{1/2}, the PCA of the imputed data (EM then corrects the scale to (Λ − σ²)^{1/2}).
  em.basis_.resize(d, k);
  for (Eigen::Index r0 = 0; r0 < d; r0 += kRowBlock) {
    const Eigen::Index rows = std::min(kRowBlock, d - r0);
    const MatrixXd y = imputed_rows(r0, rows);
    em.basis_.middleRows(r0, rows).noalias() = y * v / std::sqrt(static_cast<double>(m));
  }
  return em;
}

EmStepReport PpcaEm::step() {
  const ExampleData& data = *data_;
  const Eigen::Index d = data.dim();
  const Eigen::Index m = data.count();
  const Eigen::Index k = basis_.cols();
  const double s2 = sigma2_;

  // Pass 1 (blocked over rows): Bp = Cᵀ r̃ⱼ for all j (r̃ = x − x̄ on observed rows, 0 on missing) and ‖r̃ⱼ‖².
  MatrixXd proj = MatrixXd::Zero(k, m);
  VectorXd rnorm2 = VectorXd::Zero(m);
  double observed_sq = 0.0;  // Σ over observed (x − offset)², for E‖x‖² of the M-step
  for (Eigen::Index r0 = 0; r0 < d; r0 += kRowBlock) {
    const Eigen::Index rows = std::min(kRowBlock, d - r0);
    MatrixXd y = data.values.middleRows(r0, rows).cast<double>().colwise() - offset_.segment(r0, rows);
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index r = 0; r < rows; ++r)
        if (!data.is_observed((r0 + r) / 3, j)) y(r, j) = 0.0;
    observed_sq += y.squaredNorm();
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index r = 0; r < rows; ++r)
        if (data.is_observed((r0 + r) / 3, j)) y(r, j) -= mean_[r0 + r];
    proj.noalias() += basis_.middleRows(r0, rows).transpose() * y;
    rnorm2 += y.colwise().squaredNorm().transpose();
  }

  // E-step per example, with the missing-row parts of the M-step's statistics.
  const MatrixXd full_gram = basis_.transpose() * basis_;  // CᵀC
  MatrixXd a = MatrixXd::Zero(k + 1, k + 1);                // Σ E[α̃α̃ᵀ]
  MatrixXd b = MatrixXd::Zero(d, k + 1);                    // Σ E[(x − offset) α̃ᵀ]
  MatrixXd alpha(k, m);                                     // ᾱⱼ
  double expected_sq = observed_sq;                          // Σ E‖x − offset‖²
  double ll = 0.0;
  const double log2pi = std::log(2.0 * std::numbers::pi);
  for (Eigen::Index j = 0; j < m; ++j) {
    const std::vector<Eigen::Index> miss = missing_rows(data, j);
    const auto nm = static_cast<Eigen::Index>(miss.size());
    MatrixXd cm(nm, k);
    for (Eigen::Index r = 0; r < nm; ++r) cm.row(r) = basis_.row(miss[static_cast<std::size_t>(r)]);
    MatrixXd gram_o(k, k);
    if (2 * nm <= d) {
      gram_o = full_gram;  // C_oᵀC_o = CᵀC − C_mᵀC_m
      if (nm > 0) gram_o.selfadjointView<Eigen::Lower>().rankUpdate(cm.transpose(), -1.0);
    } else {
      gram_o.setZero();
      std::vector<char> is_missing(static_cast<std::size_t>(d), 0);
      for (Eigen::Index r : miss) is_missing[static_cast<std::size_t>(r)] = 1;
      MatrixXd co(d - nm, k);
      Eigen::Index o = 0;
      for (Eigen::Index r = 0; r < d; ++r)
        if (!is_missing[static_cast<std::size_t>(r)]) co.row(o++) = basis_.row(r);
      gram_o.selfadjointView<Eigen::Lower>().rankUpdate(co.transpose());
    }
    MatrixXd mj = gram_o.selfadjointView<Eigen::Lower>();
    mj.diagonal().array() += s2;
    const Eigen::LLT<MatrixXd> llt(mj);
    const VectorXd mean_alpha = llt.solve(proj.col(j));
    const MatrixXd minv = llt.solve(MatrixXd::Identity(k, k));
    const MatrixXd cov = s2 * minv;  // Σⱼ
    alpha.col(j) = mean_alpha;
    // Observed-data log-likelihood of example j (matrix determinant lemma, Woodbury).
    const double d_o = static_cast<double>(d - nm);
    const double logdet = 2.0 * llt.matrixLLT().diagonal().array().log().sum();
    const double quad = std::max(rnorm2[j] - proj.col(j).dot(mean_alpha), 0.0) / s2;
    ll += -0.5 * (d_o * log2pi + (d_o - static_cast<double>(k)) * std::log(s2) + logdet + quad);
    // A.
    a.topLeftCorner(k, k) += cov + mean_alpha * mean_alpha.transpose();
    a.topRightCorner(k, 1) += mean_alpha;
    a.bottomLeftCorner(1, k) += mean_alpha.transpose();
    a(k, k) += 1.0;
    // Missing rows: B gets c_iᵀΣⱼ (the x̂ᵢᾱ̃ᵀ part comes in pass 2); E‖x‖² gets c_iᵀΣⱼc_i + σ².
    if (nm > 0) {
      const MatrixXd cms = cm * cov;
      for (Eigen::Index r = 0; r < nm; ++r) b.row(miss[static_cast<std::size_t>(r)]).head(k) += cms.row(r);
      expected_sq += cms.cwiseProduct(cm).sum() + static_cast<double>(nm) * s2;
    }
  }

  // Pass 2 (blocked): B += X̂ α̃̄ᵀ with X̂ the data, imputed on missing rows by x̄ + Cᾱ.
  MatrixXd alpha1(k + 1, m);
  alpha1.topRows(k) = alpha;
  alpha1.row(k).setOnes();
  for (Eigen::Index r0 = 0; r0 < d; r0 += kRowBlock) {
    const Eigen::Index rows = std::min(kRowBlock, d - r0);
    MatrixXd xhat = basis_.middleRows(r0, rows) * alpha;
    xhat.colwise() += mean_.segment(r0, rows);
    const MatrixXd y = data.values.middleRows(r0, rows).cast<double>().colwise() - offset_.segment(r0, rows);
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index r = 0; r < rows; ++r) {
        if (data.is_observed((r0 + r) / 3, j)) {
          xhat(r, j) = y(r, j);
        } else {
          expected_sq += xhat(r, j) * xhat(r, j);
        }
      }
    b.middleRows(r0, rows).noalias() += xhat * alpha1.transpose();
  }

  // M-step: [C x̄] = B A⁻¹, σ² = (E‖x‖² − tr([C x̄]ᵀB)) / (d·m).
  const MatrixXd w = a.llt().solve(b.transpose()).transpose();
  const double fit = w.cwiseProduct(b).sum();
  const double new_sigma2 = std::max((expected_sq - fit) / (static_cast<double>(d) * static_cast<double>(m)), floor_);
  // Rotation-invariant parameter change: σ², the spectrum of CᵀC, and the mean relative to ‖C‖_F.
  const VectorXd spectrum_old = Eigen::SelfAdjointEigenSolver<MatrixXd>(full_gram, Eigen::EigenvaluesOnly).eigenvalues();
  const MatrixXd new_gram = w.leftCols(k).transpose() * w.leftCols(k);
  const VectorXd spectrum_new = Eigen::SelfAdjointEigenSolver<MatrixXd>(new_gram, Eigen::EigenvaluesOnly).eigenvalues();
  const double c_norm = std::sqrt(std::max(spectrum_new.sum(), 1e-300));
  const double param_change =
      std::max({std::abs(new_sigma2 - sigma2_) / sigma2_,
                (spectrum_new - spectrum_old).norm() / std::max(spectrum_new.norm(), 1e-300),
                (w.col(k) - mean_).norm() / c_norm});
  sigma2_ = new_sigma2;
  basis_ = w.leftCols(k);
  mean_ = w.col(k);

  EmStepReport report;
  report.iteration = ++iteration_;
  report.log_likelihood = ll;
  report.sigma2 = sigma2_;
  report.relative_change = iteration_ == 1 ? std::numeric_limits<double>::infinity()
                                           : std::abs(ll - last_ll_) / std::max(std::abs(ll), 1e-300);
  report.parameter_change = param_change;
  converged_ = iteration_ > 1 && (report.relative_change <= options_.tolerance ||
                                  param_change <= options_.parameter_tolerance);
  report.converged = converged_;
  last_ll_ = ll;
  return report;
}

LinearModel PpcaEm::model() const {
  LinearModel out;
  out.mean = (offset_ + mean_).cast<float>();
  // Rotate C to orthogonal columns: CᵀC = VΛVᵀ, C V has column norms √λ (descending).
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(basis_.transpose() * basis_);
  const VectorXd lambda = eig.eigenvalues().reverse().cwiseMax(0.0);
  const MatrixXd v = eig.eigenvectors().rowwise().reverse();
  out.basis = (basis_ * v).cast<float>();
  out.w = lambda.cwiseSqrt();
  out.sigma2 = sigma2_;
  return out;
}

StatusOr<EmResult> fit_ppca(const ExampleData& data, const EmOptions& options, ProgressSink* progress,
                            const CancelToken* cancel) {
  RMORPH_ASSIGN_OR_RETURN(PpcaEm em, PpcaEm::create(data, options));
  EmResult result;
  for (int it = 0; it < options.max_iterations; ++it) {
    if (is_cancelled(cancel)) return cancelled();
    const EmStepReport r = em.step();
    result.log_likelihood.push_back(r.log_likelihood);
    report_progress(progress, "em", static_cast<double>(r.iteration) / options.max_iterations,
                    "iteration " + std::to_string(r.iteration));
    if (r.converged) break;
  }
  report_progress(progress, "em", 1.0);
  result.model = em.model();
  result.iterations = em.iterations();
  result.converged = em.converged();
  return result;
}

namespace {

/// The fixed point of eq. 9 over a set of factorised held-out examples (see the header).
double heldout_fixed_point(const std::vector<PartialInference>& parts) {
  double count = 0.0;
  for (const auto& p : parts) count += static_cast<double>(p.observed_count());
  auto map = [&](double s2) {
    double sum = 0.0;
    for (const auto& p : parts) sum += p.heldout_term(s2);
    return std::max(sum, 0.0) / count;
  };
  return sigma2_fixed_point(map);
}

Status add_parts(const LinearModel& model, const ExampleData& test, std::vector<PartialInference>* parts) {
  for (Eigen::Index j = 0; j < test.count(); ++j) {
    RMORPH_ASSIGN_OR_RETURN(PartialInference p,
                            PartialInference::create(model, test.coordinate_mask(j), test.values.col(j)));
    parts->push_back(std::move(p));
  }
  return ok_status();
}

}  // namespace

StatusOr<double> estimate_sigma2_heldout(const LinearModel& model, const ExampleData& test) {
  if (test.dim() != model.dim()) {
    return invalid_argument("held-out examples have dimension " + std::to_string(test.dim()) + ", the model " +
                            std::to_string(model.dim()));
  }
  if (test.count() == 0) return invalid_argument("no held-out example to estimate sigma2 on");
  RMORPH_RETURN_IF_ERROR(test.check());
  std::vector<PartialInference> parts;
  RMORPH_RETURN_IF_ERROR(add_parts(model, test, &parts));
  return heldout_fixed_point(parts);
}

StatusOr<double> estimate_sigma2_cv(const ExampleData& data, const CrossValidationOptions& options,
                                    ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_RETURN_IF_ERROR(data.check());
  const Eigen::Index m = data.count();
  if (m < 3) return invalid_argument("cross-validation needs at least 3 examples, got " + std::to_string(m));
  if (options.folds < 2) return invalid_argument("cross-validation needs at least 2 folds");
  const Eigen::Index folds = std::min<Eigen::Index>(options.folds, m);
  std::vector<PartialInference> parts;
  for (Eigen::Index f = 0; f < folds; ++f) {
    if (is_cancelled(cancel)) return cancelled();
    report_progress(progress, "cv", static_cast<double>(f) / static_cast<double>(folds),
                    "fold " + std::to_string(f + 1) + " of " + std::to_string(folds));
    std::vector<Eigen::Index> train, test;
    for (Eigen::Index j = 0; j < m; ++j) (j % folds == f ? test : train).push_back(j);
    const ExampleData tr = data.subset(train);
    const ExampleData te = data.subset(test);
    const auto mt = static_cast<int>(train.size());
    LinearModel model;
    if (tr.missing_fraction() == 0.0 && (options.em.components < 0 || options.em.components == mt - 1)) {
      RMORPH_ASSIGN_OR_RETURN(model, build_pca(tr.values));
    } else {
      EmOptions em = options.em;
      if (em.components > mt - 1) em.components = mt - 1;
      RMORPH_ASSIGN_OR_RETURN(EmResult r, fit_ppca(tr, em, nullptr, cancel));
      model = std::move(r.model);
    }
    RMORPH_RETURN_IF_ERROR(add_parts(model, te, &parts).with_context("fold " + std::to_string(f)));
  }
  report_progress(progress, "cv", 1.0);
  return heldout_fixed_point(parts);
}

}  // namespace rmorph::model
