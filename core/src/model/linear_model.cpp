// PCA and regularized inference of the paper's sec. 3: eq. 5 (the model), eq. 6 (inference from complete
// data), eq. 7 (effective degrees of freedom), eq. 8 (inference from the observed part) and eq. 9 (σ² on
// held-out data). PCA via SVD, Y = UWVᵀ, C = UW; PPCA after Tipping & Bishop, "Probabilistic principal
// component analysis", J. R. Statist. Soc. B 61(3), 1999. Ridge effective degrees of freedom after
// Hastie, Tibshirani & Friedman, "The Elements of Statistical Learning", sec. 3.4.1.
#include "rmorph/model/linear_model.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>

#if defined(__wasm_simd128__)
#include <wasm_simd128.h>
#endif

namespace rmorph::model {

Status LinearModel::check() const {
  const Eigen::Index d = mean.size();
  if (basis.rows() != d) {
    return invalid_argument("basis has " + std::to_string(basis.rows()) + " rows but the mean has " +
                            std::to_string(d));
  }
  if (w.size() != basis.cols()) {
    return invalid_argument("basis has " + std::to_string(basis.cols()) + " columns but there are " +
                            std::to_string(w.size()) + " singular values");
  }
  for (Eigen::Index i = 0; i < w.size(); ++i) {
    if (!std::isfinite(w[i]) || w[i] < 0.0) return invalid_argument("singular value " + std::to_string(i) + " is not a finite non-negative number");
    if (i > 0 && w[i] > w[i - 1] * (1.0 + 1e-6)) return invalid_argument("singular values are not in descending order at " + std::to_string(i));
  }
  if (!std::isfinite(sigma2) || sigma2 < 0.0) return invalid_argument("sigma2 must be a finite number >= 0");
  if (!mean.allFinite() || !basis.allFinite()) return invalid_argument("mean or basis has a non-finite entry");
  return ok_status();
}

namespace {

/// Keeps the leading components (singular values `s` of the centred, scaled data, descending) allowed by
/// the options.
Eigen::Index kept_components(const VectorXd& s, Eigen::Index available, const PcaOptions& options) {
  Eigen::Index k = std::min<Eigen::Index>(available, s.size());
  if (options.max_components >= 0) k = std::min<Eigen::Index>(k, options.max_components);
  const double floor = s.size() > 0 ? options.relative_tolerance * s[0] * s[0] : 0.0;
  while (k > 0 && !(s[k - 1] * s[k - 1] > floor)) --k;
  return k;
}

}  // namespace

StatusOr<LinearModel> build_pca(const MatrixXf& examples, const PcaOptions& options) {
  const Eigen::Index d = examples.rows();
  const Eigen::Index m = examples.cols();
  if (m < 2) return invalid_argument("PCA needs at least 2 examples, got " + std::to_string(m));
  if (d == 0) return invalid_argument("PCA examples have dimension 0");
  if (!examples.allFinite()) return invalid_argument("PCA examples contain a non-finite value");

  LinearModel model;
  const VectorXd mean = examples.cast<double>().rowwise().mean();
  model.mean = mean.cast<float>();
  // Y / sqrt(m − 1), so that wᵢ² are sample variances (see the header).
  const MatrixXd y = (examples.cast<double>().colwise() - mean) / std::sqrt(static_cast<double>(m - 1));
  const Eigen::Index rank_bound = std::min(d, m - 1);  // centring removes one dimension

  if (m <= d / 4) {
    // Gram route: YᵀY = V W² Vᵀ (m×m), then C = UW = Y V.
    Eigen::SelfAdjointEigenSolver<MatrixXd> eig(y.transpose() * y);
    if (eig.info() != Eigen::Success) return internal_error("PCA: eigen-decomposition of the Gram matrix failed");
    const VectorXd lambda = eig.eigenvalues().reverse().cwiseMax(0.0);
    const MatrixXd v = eig.eigenvectors().rowwise().reverse();
    const VectorXd s = lambda.cwiseSqrt();
    const Eigen::Index k = kept_components(s, rank_bound, options);
    model.w = s.head(k);
    model.basis = (y * v.leftCols(k)).cast<float>();
  } else {
    Eigen::BDCSVD<MatrixXd> svd(y, Eigen::ComputeThinU);
    const VectorXd s = svd.singularValues();
    const Eigen::Index k = kept_components(s, rank_bound, options);
    model.w = s.head(k);
    model.basis = (svd.matrixU().leftCols(k) * s.head(k).asDiagonal()).cast<float>();
  }
  return model;
}

VectorXd coefficients(const LinearModel& model, const VectorXf& x, double sigma2) {
  assert(x.size() == model.dim() && sigma2 >= 0.0);
  const VectorXd proj = model.basis.cast<double>().transpose() * (x - model.mean).cast<double>();  // Cᵀ(x − x̄)
  VectorXd alpha(model.components());
  for (Eigen::Index i = 0; i < alpha.size(); ++i) {
    const double denom = model.w[i] * model.w[i] + sigma2;  // eq. 6: (W² + σ²I)⁻¹ W Uᵀ(x − x̄)
    alpha[i] = denom > 0.0 ? proj[i] / denom : 0.0;
  }
  return alpha;
}

void synthesize_to(const LinearModel& model, const VectorXd& alpha, Eigen::Map<VectorXf> out) {
  assert(alpha.size() <= model.components() && out.size() == model.dim());
  const Eigen::Index k = std::min<Eigen::Index>(alpha.size(), model.components());
  const Eigen::Index d = model.dim();
  const VectorXf a = alpha.head(k).cast<float>();
  auto rows = [&](Eigen::Index r0, Eigen::Index r1) {
    out.segment(r0, r1 - r0) = model.mean.segment(r0, r1 - r0);
    if (k > 0) out.segment(r0, r1 - r0).noalias() += model.basis.block(r0, 0, r1 - r0, k) * a;
  };
#ifndef __EMSCRIPTEN__
  // One pass over C (d·k floats) is memory-bound; two or more cores draw more bandwidth than one.
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int parts = d * k >= (Eigen::Index{1} << 20) ? std::min(hw, 8) : 1;
  if (parts > 1) {
    std::vector<std::thread> pool;
    auto bound = [&](int p) { return p == parts ? d : (d / 3) * p / parts * 3; };  // whole vertices per part
    for (int p = 1; p < parts; ++p) pool.emplace_back([&, p] { rows(bound(p), bound(p + 1)); });
    rows(0, bound(1));
    for (auto& t : pool) t.join();
    return;
  }
#endif
  rows(0, d);
}

VectorXf synthesize(const LinearModel& model, const VectorXd& alpha) {
  VectorXf out(model.dim());
  synthesize_to(model, alpha, Eigen::Map<VectorXf>(out.data(), out.size()));
  return out;
}

VectorXf reconstruct(const LinearModel& model, const VectorXf& x, double sigma2) {
  return synthesize(model, coefficients(model, x, sigma2));
}

double degrees_of_freedom(const LinearModel& model, double sigma2) {
  double df = 0.0;  // eq. 7
  for (Eigen::Index i = 0; i < model.w.size(); ++i) {
    const double w2 = model.w[i] * model.w[i];
    if (w2 > 0.0) df += w2 / (w2 + sigma2);
  }
  return df;
}

double variance_sum(const LinearModel& model) { return model.w.squaredNorm(); }

namespace {

/// y₁ += a₁·c, y₂ += a₂·c over d entries (c in float, the sums in double).
void axpy2(const float* c, double a1, double a2, double* y1, double* y2, Eigen::Index d) {
  for (Eigen::Index i = 0; i < d; ++i) {
    const double x = static_cast<double>(c[i]);
    y1[i] += a1 * x;
    y2[i] += a2 * x;
  }
}

/// (c·y₁, c·y₂) over d entries, in double, each as two partial sums (even and odd entries) added at the
/// end: the two lanes of f64x2 in wasm, two scalars natively (the same sums in the same order).
std::pair<double, double> dot2(const float* c, const double* y1, const double* y2, Eigen::Index d) {
  const Eigen::Index pairs = d / 2 * 2;
  double s1[2] = {0.0, 0.0}, s2[2] = {0.0, 0.0};
#if defined(__wasm_simd128__)
  v128_t a1 = wasm_f64x2_splat(0.0), a2 = wasm_f64x2_splat(0.0);
  for (Eigen::Index i = 0; i < pairs; i += 2) {
    const v128_t x = wasm_f64x2_promote_low_f32x4(wasm_v128_load64_zero(c + i));
    a1 = wasm_f64x2_add(a1, wasm_f64x2_mul(x, wasm_v128_load(y1 + i)));
    a2 = wasm_f64x2_add(a2, wasm_f64x2_mul(x, wasm_v128_load(y2 + i)));
  }
  s1[0] = wasm_f64x2_extract_lane(a1, 0);
  s1[1] = wasm_f64x2_extract_lane(a1, 1);
  s2[0] = wasm_f64x2_extract_lane(a2, 0);
  s2[1] = wasm_f64x2_extract_lane(a2, 1);
#else
  for (Eigen::Index i = 0; i < pairs; i += 2) {
    for (int l = 0; l < 2; ++l) {
      const double x = static_cast<double>(c[i + l]);
      s1[l] += x * y1[i + l];
      s2[l] += x * y2[i + l];
    }
  }
#endif
  if (pairs < d) {
    const double x = static_cast<double>(c[pairs]);
    s1[0] += x * y1[pairs];
    s2[0] += x * y2[pairs];
  }
  return {s1[0] + s1[1], s2[0] + s2[1]};
}

/// Whether C's columns are orthogonal to within float32 rounding: with s a ±1 probe, v = D^-½ s and
/// R = D^-½ CᵀC D^-½ (the columns' cosines; D = diag(‖cⱼ‖²), `norms2`), ‖(R − I)s‖ ≤ 1e-7·‖s‖ for two
/// probes. An orthogonal basis rounded to float32 gives about 1e-9 here (50,176 vertices × 199); the
/// 16-bit targets of a compact model GLB give 3e-7 to 5e-5 (growing with k) and take the direct sum: on
/// that model dropping their cosines would move reconstructions by 0.012 mm, where float32's 1e-9 moves
/// them by 1.5e-5 mm. A basis that is not orthogonal fails at the first probe with near certainty.
/// O(d·k) per probe, in double.
bool orthogonal_columns(const MatrixXf& basis, const VectorXd& norms2) {
  const Eigen::Index d = basis.rows(), k = basis.cols();
  // Both probes at once, in two passes over C: y = C v (one axpy per column), then z = Cᵀy.
  MatrixXd s(k, 2), v(k, 2);
  for (int probe = 0; probe < 2; ++probe) {
    std::uint32_t state = 0x9e3779b9u * static_cast<std::uint32_t>(probe + 1);
    for (Eigen::Index j = 0; j < k; ++j) {
      state = state * 1664525u + 1013904223u;  // LCG: a fixed ±1 pattern, the same on every run
      s(j, probe) = norms2[j] > 0.0 ? ((state >> 31) != 0 ? 1.0 : -1.0) : 0.0;
      v(j, probe) = norms2[j] > 0.0 ? s(j, probe) / std::sqrt(norms2[j]) : 0.0;
    }
  }
  VectorXd y1 = VectorXd::Zero(d), y2 = VectorXd::Zero(d);
  for (Eigen::Index j = 0; j < k; ++j) axpy2(basis.col(j).data(), v(j, 0), v(j, 1), y1.data(), y2.data(), d);
  MatrixXd z(k, 2);
  for (Eigen::Index j = 0; j < k; ++j) std::tie(z(j, 0), z(j, 1)) = dot2(basis.col(j).data(), y1.data(), y2.data(), d);
  for (int probe = 0; probe < 2; ++probe) {
    double off2 = 0.0;
    for (Eigen::Index j = 0; j < k; ++j) {
      if (norms2[j] == 0.0) continue;
      const double e = z(j, probe) / std::sqrt(norms2[j]) - s(j, probe);
      off2 += e * e;
    }
    if (!(off2 <= 1e-14 * s.col(probe).squaredNorm())) return false;
  }
  return true;
}

/// gram += Bᵀ B on the lower triangle, B = `block`'s first `rows` rows (rows × k, column-major, double).
/// Natively Eigen's rank update (its blocked, vectorised product). In wasm Eigen 3.4 has no vector
/// kernels and its scalar product was the largest part of eq. 8's set-up for a big model (the figures
/// are in the README, "Big models"); there tiles of 4 × 2 columns are summed over the rows two at a time
/// in f64x2 lanes (SIMD128) and added to the Gram once per tile. Both sum in double and differ only in
/// the order of the additions, that is in rounding.
void add_gram_lower(const MatrixXd& block, Eigen::Index rows, MatrixXd& gram) {
#if defined(__wasm_simd128__)
  const Eigen::Index k = block.cols(), ld = block.rows();
  const double* b = block.data();
  constexpr Eigen::Index kRowChunk = 256;  // 256 rows × k columns (k ≤ 200: 400 kB) stay in cache over the tiles
  for (Eigen::Index r0 = 0; r0 < rows; r0 += kRowChunk) {
    const Eigen::Index r1 = std::min(rows, r0 + kRowChunk);
    const Eigen::Index pairs_end = r0 + ((r1 - r0) / 2) * 2;
    for (Eigen::Index j0 = 0; j0 < k; j0 += 2) {
      const Eigen::Index nj = std::min<Eigen::Index>(2, k - j0);
      for (Eigen::Index i0 = j0; i0 < k; i0 += 4) {  // tiles on or below the diagonal
        const Eigen::Index ni = std::min<Eigen::Index>(4, k - i0);
        if (ni == 4 && nj == 2) {
          const double* ci[4] = {b + i0 * ld, b + (i0 + 1) * ld, b + (i0 + 2) * ld, b + (i0 + 3) * ld};
          const double* cj[2] = {b + j0 * ld, b + (j0 + 1) * ld};
          v128_t acc[4][2];
          for (auto& row : acc) row[0] = row[1] = wasm_f64x2_splat(0.0);
          for (Eigen::Index r = r0; r < pairs_end; r += 2) {
            const v128_t y0 = wasm_v128_load(cj[0] + r), y1 = wasm_v128_load(cj[1] + r);
            for (int a = 0; a < 4; ++a) {
              const v128_t x = wasm_v128_load(ci[a] + r);
              acc[a][0] = wasm_f64x2_add(acc[a][0], wasm_f64x2_mul(x, y0));
              acc[a][1] = wasm_f64x2_add(acc[a][1], wasm_f64x2_mul(x, y1));
            }
          }
          for (int a = 0; a < 4; ++a) {
            for (int c = 0; c < 2; ++c) {
              double sum = wasm_f64x2_extract_lane(acc[a][c], 0) + wasm_f64x2_extract_lane(acc[a][c], 1);
              if (pairs_end < r1) sum += ci[a][pairs_end] * cj[c][pairs_end];  // an odd last row
              if (i0 + a >= j0 + c) gram(i0 + a, j0 + c) += sum;
            }
          }
          continue;
        }
        for (Eigen::Index a = 0; a < ni; ++a) {  // the last, narrower tiles
          for (Eigen::Index c = 0; c < nj; ++c) {
            if (i0 + a < j0 + c) continue;
            const double* x = b + (i0 + a) * ld;
            const double* y = b + (j0 + c) * ld;
            double sum = 0.0;
            for (Eigen::Index r = r0; r < r1; ++r) sum += x[r] * y[r];
            gram(i0 + a, j0 + c) += sum;
          }
        }
      }
    }
  }
#else
  gram.selfadjointView<Eigen::Lower>().rankUpdate(block.topRows(rows).transpose());
#endif
}

/// cⱼ·diff in double (C'ᵀ(x' − x̄')'s entry j: `diff` is zero on the missing rows).
double column_dot(const LinearModel& model, Eigen::Index j, const VectorXd& diff) {
  return model.basis.col(j).cast<double>().dot(diff);
}

/// ‖cⱼ‖² in double.
double column_norm2(const LinearModel& model, Eigen::Index j) {
  return model.basis.col(j).cast<double>().squaredNorm();
}

/// Gathers rows idx[0, rows) of C into `block` (in double) and adds their Gram to `gram`'s lower triangle.
void add_gram_block(const LinearModel& model, const Eigen::Index* idx, Eigen::Index rows, MatrixXd& block,
                    MatrixXd& gram) {
  for (Eigen::Index j = 0; j < model.components(); ++j) {
    const float* col = model.basis.col(j).data();
    double* out = block.col(j).data();
    for (Eigen::Index i = 0; i < rows; ++i) out[i] = static_cast<double>(col[idx[i]]);
  }
  add_gram_lower(block, rows, gram);
}

/// The sums of PartialInference::create over the rows of C: C'ᵀ(x' − x̄') and ‖x' − x̄'‖² over the observed
/// rows, and the Gram's lower triangle over the observed rows (C'ᵀC') or, with `complement`, over the
/// missing rows (C_mᵀC_m). All in double. C is column-major (d × k), so it is read a column at a time:
/// C'ᵀ(x' − x̄') as k dot products with the masked difference, and the Gram's rows gathered column by
/// column into blocks of 1024 (C' is never copied whole) that each add a rank update.
Status accumulate_observed(const LinearModel& model, const MaskX& observed, const VectorXf& x, bool complement,
                           MatrixXd& gram, VectorXd& ctd, double& data_norm2, Eigen::Index& observed_count) {
  const Eigen::Index d = model.dim(), k = model.components();
  gram = MatrixXd::Zero(k, k);
  ctd = VectorXd::Zero(k);
  data_norm2 = 0.0;
  observed_count = 0;
  VectorXd diff = VectorXd::Zero(d);  // x − x̄ on the observed rows, 0 elsewhere
  std::vector<Eigen::Index> gram_rows;  // the rows the Gram sums over, ascending
  gram_rows.reserve(static_cast<std::size_t>(d));
  for (Eigen::Index r = 0; r < d; ++r) {
    if (observed[r] == 0) {
      if (complement) gram_rows.push_back(r);
      continue;
    }
    diff[r] = static_cast<double>(x[r]) - static_cast<double>(model.mean[r]);
    if (!std::isfinite(diff[r])) {
      return invalid_argument("partial inference: observed coordinate " + std::to_string(r) + " is not finite");
    }
    data_norm2 += diff[r] * diff[r];
    ++observed_count;
    if (!complement) gram_rows.push_back(r);
  }
  if (k == 0) return ok_status();  // Eigen's products bind a reference to the data of an empty matrix (UB)
  for (Eigen::Index j = 0; j < k; ++j) ctd[j] = column_dot(model, j, diff);
  constexpr std::size_t kBlock = 1024;
  MatrixXd block(static_cast<Eigen::Index>(std::min(kBlock, gram_rows.size())), k);
  for (std::size_t b0 = 0; b0 < gram_rows.size(); b0 += kBlock) {
    const auto rows = static_cast<Eigen::Index>(std::min(kBlock, gram_rows.size() - b0));
    add_gram_block(model, gram_rows.data() + b0, rows, block, gram);
  }
  return ok_status();
}

}  // namespace

BasisGram BasisGram::of(const LinearModel& model) {
  BasisGram g;
  g.dim = model.dim();
  const Eigen::Index k = model.components();
  g.norms2.resize(k);
  for (Eigen::Index j = 0; j < k; ++j) g.norms2[j] = column_norm2(model, j);
  g.orthogonal = k > 0 && orthogonal_columns(model.basis, g.norms2);
  return g;
}

StatusOr<PartialInference> PartialInference::create(const LinearModel& model, const MaskX& observed,
                                                    const VectorXf& x, const BasisGram* basis) {
  const Eigen::Index d = model.dim();
  if (observed.size() != d || x.size() != d) {
    return invalid_argument("partial inference: expected " + std::to_string(d) + " coordinates and flags, got " +
                            std::to_string(x.size()) + " and " + std::to_string(observed.size()));
  }
  const Eigen::Index k = model.components();
  const Eigen::Index missing = d - static_cast<Eigen::Index>((observed.array() != 0).count());
  // C'ᵀC' over the observed rows costs (d − missing)·k²/2. When fewer rows are missing than observed and
  // C's columns are orthogonal (LinearModel's invariant, checked by BasisGram's probes since the model may
  // come from any file; the caller's BasisGram, or probed here), C'ᵀC' = CᵀC − C_mᵀC_m = D − C_mᵀC_m with D = diag(‖cⱼ‖²) and C_m the missing rows, at
  // missing·k²/2: a third of the cost with a quarter of the face missing. Both sums are in double.
  if (basis && (basis->norms2.size() != k || basis->dim != d)) return invalid_argument("partial inference: the basis Gram is of another model");
  bool complement = false;
  BasisGram probed;
  if (k > 0 && missing < d - missing) {
    if (!basis) {
      probed = BasisGram::of(model);
      basis = &probed;
    }
    complement = basis->orthogonal;
  }
  MatrixXd gram;  // C'ᵀC' (lower triangle)
  VectorXd ctd;   // C'ᵀ(x' − x̄')
  PartialInference p;
  RMORPH_RETURN_IF_ERROR(accumulate_observed(model, observed, x, complement, gram, ctd, p.data_norm2_, p.observed_count_));
  if (complement) {
    // D − C_mᵀC_m. The off-diagonal cosines the probes allow (≲ 1e-6) are relative to ‖cᵢ‖‖cⱼ‖; where a
    // column keeps under 1 % of its energy in the observed rows they would be large against what is left
    // of it, so such an example takes the direct sum instead.
    gram = -gram;
    gram.diagonal() += basis->norms2;
    bool kept = true;
    for (Eigen::Index j = 0; j < k; ++j) kept = kept && gram(j, j) >= 0.01 * basis->norms2[j];
    if (!kept) {
      RMORPH_RETURN_IF_ERROR(accumulate_observed(model, observed, x, false, gram, ctd, p.data_norm2_, p.observed_count_));
    }
  }
  if (p.observed_count_ == 0) return invalid_argument("partial inference: no coordinate is observed");
  gram = gram.selfadjointView<Eigen::Lower>();
  if (k == 0) {  // a model of the mean alone: nothing to infer (Eigen's solver does not take 0×0)
    p.eigenvalues_.resize(0);
    p.eigenvectors_.resize(0, 0);
    p.projection_.resize(0);
    return p;
  }

  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram);  // C'ᵀC' = V'W'²V'ᵀ
  if (eig.info() != Eigen::Success) return internal_error("partial inference: eigen-decomposition failed");
  p.eigenvalues_ = eig.eigenvalues().reverse().cwiseMax(0.0);
  p.eigenvectors_ = eig.eigenvectors().rowwise().reverse();
  p.projection_ = p.eigenvectors_.transpose() * ctd;  // V'ᵀC'ᵀ(x' − x̄') = W'U'ᵀ(x' − x̄')
  return p;
}

namespace {
/// 1 / (λᵢ + σ²) with the σ² = 0 pseudo-inverse cut-off of the header (relative 1e-12).
VectorXd shrink(const VectorXd& lambda, double sigma2) {
  VectorXd out(lambda.size());
  const double cut = lambda.size() > 0 ? 1e-12 * lambda[0] : 0.0;
  for (Eigen::Index i = 0; i < lambda.size(); ++i) {
    const double denom = lambda[i] + sigma2;
    out[i] = (lambda[i] > cut || sigma2 > 0.0) && denom > 0.0 ? 1.0 / denom : 0.0;
  }
  return out;
}
}  // namespace

VectorXd PartialInference::coefficients(double sigma2) const {
  // eq. 8: α̂ = V' (W'² + σ²I)⁻¹ W'U'ᵀ(x' − x̄')
  return eigenvectors_ * shrink(eigenvalues_, sigma2).cwiseProduct(projection_);
}

MatrixXd PartialInference::posterior_covariance(double sigma2) const {
  return sigma2 * eigenvectors_ * shrink(eigenvalues_, sigma2).asDiagonal() * eigenvectors_.transpose();
}

double PartialInference::degrees_of_freedom(double sigma2) const {
  double df = 0.0;
  const VectorXd inv = shrink(eigenvalues_, sigma2);
  for (Eigen::Index i = 0; i < eigenvalues_.size(); ++i) df += eigenvalues_[i] * inv[i];
  return df;
}

double PartialInference::observed_residual2(double sigma2) const {
  // In the V' basis, with p = W'U'ᵀd and γ = p/(λ + σ²):  ‖d − C'α‖² = ‖d‖² − 2 γ·p + Σ λ γ².
  const VectorXd gamma = shrink(eigenvalues_, sigma2).cwiseProduct(projection_);
  const double r2 = data_norm2_ - 2.0 * gamma.dot(projection_) + gamma.cwiseProduct(gamma).dot(eigenvalues_);
  return std::max(r2, 0.0);
}

double PartialInference::heldout_term(double sigma2) const {
  const VectorXd inv = shrink(eigenvalues_, sigma2);
  return data_norm2_ - projection_.cwiseProduct(projection_).dot(inv);  // z'ᵀz' − z'ᵀẑ' (eq. 9)
}

VectorXd PartialInference::predictive_variance(const LinearModel& model, double sigma2) const {
  assert(model.components() == eigenvectors_.rows());
  // Σ_α = V' diag(σ²/(λᵢ + σ²)) V'ᵀ, so diag(CΣ_αCᵀ) = row norms² of C V' diag(√(σ²/(λ + σ²))).
  const VectorXd scale = (sigma2 * shrink(eigenvalues_, sigma2)).cwiseSqrt();
  const MatrixXd f = eigenvectors_ * scale.asDiagonal();
  VectorXd out(model.dim());
  constexpr Eigen::Index kRows = 4096;
  for (Eigen::Index r0 = 0; r0 < model.dim(); r0 += kRows) {
    const Eigen::Index rows = std::min(kRows, model.dim() - r0);
    out.segment(r0, rows) = (model.basis.middleRows(r0, rows).cast<double>() * f).rowwise().squaredNorm();
  }
  return out;
}

double sigma2_fixed_point(const std::function<double(double)>& f) {
  double s2 = f(0.0);
  for (int it = 0; it < 200; ++it) {
    const double next = f(s2);
    const bool done = std::abs(next - s2) <= 1e-9 * std::max(next, 1e-300);
    s2 = next;
    if (done) break;
  }
  return s2;
}

StatusOr<double> estimate_sigma2_heldout(const LinearModel& model, const MatrixXf& test) {
  if (test.rows() != model.dim()) {
    return invalid_argument("held-out examples have dimension " + std::to_string(test.rows()) + ", the model " +
                            std::to_string(model.dim()));
  }
  if (test.cols() == 0) return invalid_argument("no held-out example to estimate sigma2 on");
  if (!test.allFinite()) return invalid_argument("held-out examples contain a non-finite value");
  const MatrixXd z = test.cast<double>().colwise() - model.mean.cast<double>();
  const MatrixXd proj = model.basis.cast<double>().transpose() * z;  // k×t, Cᵀz
  const double ztz = z.squaredNorm();                                   // tr(ZZᵀ)
  const double denom = static_cast<double>(z.rows()) * static_cast<double>(z.cols());
  VectorXd w2 = model.w.array().square();
  // ẑ = C(CᵀC + σ²)⁻¹Cᵀz, so tr(ẐZᵀ) = Σᵢ ‖(Cᵀz)ᵢ‖² / (wᵢ² + σ²) (C's columns are orthogonal).
  VectorXd proj2 = proj.rowwise().squaredNorm();
  auto step = [&](double s2) {
    double fit = 0.0;
    for (Eigen::Index i = 0; i < w2.size(); ++i) {
      if (w2[i] + s2 > 0.0) fit += proj2[i] / (w2[i] + s2);
    }
    return std::max(ztz - fit, 0.0) / denom;
  };
  return sigma2_fixed_point(step);
}

}  // namespace rmorph::model
