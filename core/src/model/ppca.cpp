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
#include <utility>

#include "rmorph/common/threads.hpp"

namespace rmorph::model {

double ExampleData::missing_fraction() const {
  if (observed.size() == 0) return 0.0;
  const auto seen = observed.cast<Eigen::Index>().sum();
  return 1.0 - static_cast<double>(seen) / static_cast<double>(observed.size());
}

std::vector<Eigen::Index> ExampleData::unobserved_vertices() const {
  std::vector<Eigen::Index> out;
  if (observed.size() == 0) return out;
  for (Eigen::Index v = 0; v < num_vertices(); ++v)
    if (!observed.row(v).any()) out.push_back(v);
  return out;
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

// Vertices per blocked pass: 768 rows, so each thread's float64 work blocks are 768 × m (a few of them).
constexpr Eigen::Index kVertexBlock = 256;

/// A symmetric q×q matrix stored as its packed lower triangle, column-major: q(q+1)/2 values, column c
/// (rows c..q−1) starting at packed_column(q, c) = c·q − c(c−1)/2.
constexpr Eigen::Index packed_size(Eigen::Index q) { return q * (q + 1) / 2; }
constexpr Eigen::Index packed_column(Eigen::Index q, Eigen::Index c) { return c * q - c * (c - 1) / 2; }
static_assert(packed_column(4, 1) == 4 && packed_column(4, 3) == 9 && packed_column(4, 3) + 1 == packed_size(4));

/// [begin, end) of part p of `parts` equal slices of [0, count).
std::pair<Eigen::Index, Eigen::Index> slice(Eigen::Index count, int parts, int p) {
  return {count * p / parts, count * (p + 1) / parts};
}

/// Rows [3·v0, 3·v1) of the data minus the offset, missing entries 0 (float64).
MatrixXd centred_rows(const ExampleData& data, const VectorXd& offset, Eigen::Index v0, Eigen::Index v1) {
  const Eigen::Index r0 = 3 * v0, rows = 3 * (v1 - v0);
  MatrixXd y = data.values.middleRows(r0, rows).cast<double>().colwise() - offset.segment(r0, rows);
  if (data.observed.size() != 0) {
    for (Eigen::Index j = 0; j < data.count(); ++j)
      for (Eigen::Index v = v0; v < v1; ++v)
        if (data.observed(v, j) == 0) y.col(j).segment<3>(3 * (v - v0)).setZero();
  }
  return y;
}

}  // namespace

StatusOr<PpcaEm> PpcaEm::create(const ExampleData& data, const EmOptions& options) {
  RMORPH_RETURN_IF_ERROR(data.check());
  const Eigen::Index d = data.dim();
  const Eigen::Index n = data.num_vertices();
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
  if (n * m >= std::numeric_limits<std::int32_t>::max()) return invalid_argument("EM: too many vertices × examples");
  Eigen::initParallel();
  PpcaEm em;
  em.data_ = &data;
  em.options_ = options;
  // Threads pay off on large problems only (each step starts them three times).
  em.threads_ = d * m * k >= (Eigen::Index{1} << 22) ? thread_count(options.threads) : 1;
  // Offset: the observed mean per coordinate (a coordinate never observed gets 0).
  em.offset_ = VectorXd::Zero(d);
  VectorXd seen = VectorXd::Zero(d);
  for (Eigen::Index j = 0; j < m; ++j) {
    for (Eigen::Index v = 0; v < n; ++v) {
      if (!data.is_observed(v, j)) continue;
      em.offset_.segment<3>(3 * v) += data.values.col(j).segment<3>(3 * v).cast<double>();
      seen.segment<3>(3 * v).array() += 1.0;
    }
  }
  em.offset_ = em.offset_.cwiseQuotient(seen.cwiseMax(1.0));
  em.mean_ = VectorXd::Zero(d);
  em.observed_coordinates_ = seen.sum();
  em.missing_coordinates_ = static_cast<double>(d) * static_cast<double>(m) - em.observed_coordinates_;
  // State changes along the vertex order (CSR by vertex).
  em.event_start_.assign(static_cast<std::size_t>(n + 2), 0);
  if (data.observed.size() != 0) {
    for (Eigen::Index v = 0; v <= n; ++v) {
      em.event_start_[static_cast<std::size_t>(v)] = static_cast<std::int32_t>(em.event_example_.size());
      for (Eigen::Index j = 0; j < m; ++j) {
        const bool before = v == 0 || data.observed(v - 1, j) != 0;
        const bool now = v == n || data.observed(v, j) != 0;
        if (before != now) em.event_example_.push_back(static_cast<std::int32_t>(j));
      }
    }
  }
  em.event_start_[static_cast<std::size_t>(n + 1)] = static_cast<std::int32_t>(em.event_example_.size());
  if (data.observed.size() == 0) std::fill(em.event_start_.begin(), em.event_start_.end(), 0);

  // Initial C: PCA of the mean-imputed data Y (missing = offset) via the m×m Gram YᵀY, blocked.
  MatrixXd gram = MatrixXd::Zero(m, m);
  double total = 0.0;
  for (Eigen::Index v0 = 0; v0 < n; v0 += kVertexBlock) {
    const MatrixXd y = centred_rows(data, em.offset_, v0, std::min(n, v0 + kVertexBlock));
    gram.selfadjointView<Eigen::Lower>().rankUpdate(y.transpose());
    total += y.squaredNorm();
  }
  gram = gram.selfadjointView<Eigen::Lower>();
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram);
  if (eig.info() != Eigen::Success) return internal_error("EM: initial eigen-decomposition failed");
  const VectorXd lambda = (eig.eigenvalues().reverse() / static_cast<double>(m)).cwiseMax(0.0);
  const MatrixXd v = eig.eigenvectors().rowwise().reverse().leftCols(k);
  const double mean_variance = total / em.observed_coordinates_;
  // Data without variation (a scanner's one grey as every vertex colour) has no variance to scale the
  // floor by; then the floor is relative to the data's magnitude (1e-12 of its mean square), so that EM's
  // k×k systems WᵀW + σ²I stay positive definite (a floor of 0 made them singular and the model NaN).
  const double magnitude = em.offset_.squaredNorm() / static_cast<double>(std::max<Eigen::Index>(1, d));
  em.floor_ = options.sigma2_floor *
              std::max({mean_variance, 1e-12 * magnitude, 1e-300});
  const double discarded = lambda.tail(lambda.size() - k).sum() / static_cast<double>(d - k > 0 ? d - k : 1);
  em.sigma2_ = std::max({discarded, 1e-2 * mean_variance, em.floor_});
  // C = Y V / √m = U Λ^{1/2}, the PCA of the imputed data (EM then corrects the scale to (Λ − σ²)^{1/2}).
  em.basis_.resize(d, k);
  const MatrixXd vs = v / std::sqrt(static_cast<double>(m));
  for (Eigen::Index v0 = 0; v0 < n; v0 += kVertexBlock) {
    const Eigen::Index v1 = std::min(n, v0 + kVertexBlock);
    em.basis_.middleRows(3 * v0, 3 * (v1 - v0)) = (centred_rows(data, em.offset_, v0, v1) * vs).cast<float>();
  }
  return em;
}

EmStepReport PpcaEm::step() {
  const ExampleData& data = *data_;
  const Eigen::Index d = data.dim();
  const Eigen::Index n = data.num_vertices();
  const Eigen::Index m = data.count();
  const Eigen::Index k = basis_.cols();
  const Eigen::Index k1 = k + 1;
  const double s2 = sigma2_;
  const bool any_missing = !event_example_.empty();
  auto events = [&](Eigen::Index v) {
    return std::pair{event_start_[static_cast<std::size_t>(v)], event_start_[static_cast<std::size_t>(v + 1)]};
  };
  auto missing_at = [&](Eigen::Index v, Eigen::Index j) { return v < n && data.observed(v, j) == 0; };
  // Per example a slot of (k+1)(k+2)/2 values, a packed lower triangle (packed_column): first the Gram of
  // its missing rows (k×k), then E[α̃α̃ᵀ] ((k+1)×(k+1)). Symmetric both, so half of (k+1)² is enough.
  const Eigen::Index slot_size = packed_size(k1);
  std::vector<double> slots(any_missing ? static_cast<std::size_t>(m * slot_size) : 0, 0.0);
  auto slot = [&](Eigen::Index j) { return slots.data() + j * slot_size; };
  // Column c (rows c..q−1) of the packed q×q lower triangle in slot j.
  auto slot_column = [&](Eigen::Index j, Eigen::Index q, Eigen::Index c) {
    return Eigen::Map<VectorXd>(slot(j) + packed_column(q, c), q - c);
  };

  // Phase 1, two independent jobs run side by side:
  //  (a) the sweep: a running prefix Gram P = Σ_{rows < r} c_r c_rᵀ; where example j turns missing its slot
  //      gets −P, where it turns observed +P, so the slot ends as Σ over its runs = C_mᵀC_m; P ends as CᵀC;
  //  (b) blocked over rows: Cᵀr̃ⱼ for all j (r̃ = x − x̄ on observed rows, 0 on missing), ‖r̃ⱼ‖², Σ‖x − offset‖².
  MatrixXd full_gram = MatrixXd::Zero(k, k);
  auto sweep = [&]() {
    Eigen::Index from = 0;  // rows [3·from, 3·v) not yet in P
    MatrixXd cb;            // those rows of C in float64
    for (Eigen::Index v = 0; v <= n; ++v) {
      const auto [e0, e1] = events(v);
      if (e0 == e1 && v < n && v - from < kVertexBlock) continue;
      if (v > from) {
        cb = basis_.middleRows(3 * from, 3 * (v - from)).cast<double>();
        full_gram.selfadjointView<Eigen::Lower>().rankUpdate(cb.transpose());
        from = v;
      }
      for (auto e = e0; e < e1; ++e) {
        const Eigen::Index j = event_example_[static_cast<std::size_t>(e)];
        const double sign = missing_at(v, j) ? -1.0 : 1.0;
        for (Eigen::Index c = 0; c < k; ++c) slot_column(j, k, c) += sign * full_gram.col(c).tail(k - c);
      }
    }
  };
  const int workers = threads_;
  const int pass_parts = std::max(1, workers - 1);
  std::vector<MatrixXd> proj_part(static_cast<std::size_t>(pass_parts), MatrixXd::Zero(k, m));
  std::vector<VectorXd> rnorm_part(static_cast<std::size_t>(pass_parts), VectorXd::Zero(m));
  std::vector<double> osq_part(static_cast<std::size_t>(pass_parts), 0.0);
  auto pass1 = [&](int p) {
    const auto [va, vb] = slice(n, pass_parts, p);
    MatrixXd cb;
    for (Eigen::Index v0 = va; v0 < vb; v0 += kVertexBlock) {
      const Eigen::Index v1 = std::min(vb, v0 + kVertexBlock);
      MatrixXd y = centred_rows(data, offset_, v0, v1);
      osq_part[static_cast<std::size_t>(p)] += y.squaredNorm();
      for (Eigen::Index j = 0; j < m; ++j)
        for (Eigen::Index v = v0; v < v1; ++v)
          if (data.is_observed(v, j)) y.col(j).segment<3>(3 * (v - v0)) -= mean_.segment<3>(3 * v);
      cb = basis_.middleRows(3 * v0, y.rows()).cast<double>();
      proj_part[static_cast<std::size_t>(p)].noalias() += cb.transpose() * y;
      rnorm_part[static_cast<std::size_t>(p)] += y.colwise().squaredNorm().transpose();
    }
  };
  if (workers == 1) {
    sweep();
    pass1(0);
  } else {
    parallel_for(workers, workers, [&](int p) { p == 0 ? sweep() : pass1(p - 1); });
  }
  MatrixXd proj = proj_part[0];
  VectorXd rnorm2 = rnorm_part[0];
  double observed_sq = osq_part[0];
  for (int p = 1; p < pass_parts; ++p) {
    proj += proj_part[static_cast<std::size_t>(p)];
    rnorm2 += rnorm_part[static_cast<std::size_t>(p)];
    observed_sq += osq_part[static_cast<std::size_t>(p)];
  }

  // Phase 2, E-step per example (parallel over examples): Mⱼ = CᵀC − C_mᵀC_m + σ²I, ᾱⱼ, Σⱼ = σ²Mⱼ⁻¹,
  // the observed-data log-likelihood, and E[α̃α̃ᵀ] (into the slot, and summed into A).
  MatrixXd alpha1(k1, m);  // [ᾱⱼ; 1]
  std::vector<MatrixXd> a_part(static_cast<std::size_t>(workers), MatrixXd::Zero(k1, k1));
  std::vector<double> ll_part(static_cast<std::size_t>(workers), 0.0);
  const double log2pi = std::log(2.0 * std::numbers::pi);
  parallel_for(workers, workers, [&](int p) {
    const auto [ja, jb] = slice(m, workers, p);
    MatrixXd mj(k, k), t(k1, k1);
    for (Eigen::Index j = ja; j < jb; ++j) {
      mj = full_gram;
      if (any_missing) {  // lower triangles (the LLT reads no other)
        for (Eigen::Index c = 0; c < k; ++c) mj.col(c).tail(k - c) -= slot_column(j, k, c);
      }
      mj.diagonal().array() += s2;
      const Eigen::LLT<MatrixXd> llt(mj);
      const VectorXd mean_alpha = llt.solve(proj.col(j));
      t.topLeftCorner(k, k) = llt.solve(MatrixXd::Identity(k, k));
      const double d_o = 3.0 * static_cast<double>(data.observed.size() == 0
                                                        ? n
                                                        : data.observed.col(j).cast<Eigen::Index>().sum());
      const double logdet = 2.0 * llt.matrixLLT().diagonal().array().log().sum();
      const double quad = std::max(rnorm2[j] - proj.col(j).dot(mean_alpha), 0.0) / s2;
      ll_part[static_cast<std::size_t>(p)] +=
          -0.5 * (d_o * log2pi + (d_o - static_cast<double>(k)) * std::log(s2) + logdet + quad);
      t.topLeftCorner(k, k) *= s2;  // Σⱼ
      t.topLeftCorner(k, k).noalias() += mean_alpha * mean_alpha.transpose();
      t.topRightCorner(k, 1) = mean_alpha;
      t.bottomLeftCorner(1, k) = mean_alpha.transpose();
      t(k, k) = 1.0;
      a_part[static_cast<std::size_t>(p)] += t;
      if (any_missing) {
        for (Eigen::Index c = 0; c < k1; ++c) slot_column(j, k1, c) = t.col(c).tail(k1 - c);
      }
      alpha1.col(j).head(k) = mean_alpha;
      alpha1(k, j) = 1.0;
    }
  });
  MatrixXd a = a_part[0];
  double ll = ll_part[0];
  for (int p = 1; p < workers; ++p) {
    a += a_part[static_cast<std::size_t>(p)];
    ll += ll_part[static_cast<std::size_t>(p)];
  }
  const MatrixXd a_inv = a.llt().solve(MatrixXd::Identity(k1, k1));

  // Phase 3, M-step blocked over rows (parallel over row ranges), in place: row r of B = Σⱼ E[xⱼ α̃ⱼᵀ] is
  // Σ_{j observes r} (x − offset)ᵣⱼ ᾱ̃ⱼᵀ + c̃ᵣ Sᵣ with c̃ᵣ = [cᵣ x̄ᵣ] and Sᵣ = Σ_{j misses r} E[α̃ⱼα̃ⱼᵀ] (kept
  // along the vertex order by the same state changes), and E‖x‖² gets c̃ᵣSᵣc̃ᵣᵀ on missing rows. Then
  // [cᵣ x̄ᵣ] ← Bᵣ A⁻¹ row by row, which needs only this row's old values.
  std::vector<double> esq_part(static_cast<std::size_t>(workers), 0.0), fit_part(static_cast<std::size_t>(workers), 0.0);
  parallel_for(workers, workers, [&](int p) {
    const auto [va, vb] = slice(n, workers, p);
    MatrixXd s = MatrixXd::Zero(k1, k1);  // lower triangle only
    Eigen::Index missing_now = 0;
    auto add_slot = [&](Eigen::Index j, double sign) {
      for (Eigen::Index c = 0; c < k1; ++c) s.col(c).tail(k1 - c) += sign * slot_column(j, k1, c);
    };
    if (any_missing && va < vb) {
      for (Eigen::Index j = 0; j < m; ++j) {
        if (!missing_at(va, j)) continue;
        add_slot(j, 1.0);
        ++missing_now;
      }
    }
    auto apply_events = [&](Eigen::Index v) {
      const auto [e0, e1] = events(v);
      for (auto e = e0; e < e1; ++e) {
        const Eigen::Index j = event_example_[static_cast<std::size_t>(e)];
        if (missing_at(v, j)) {
          add_slot(j, 1.0);
          ++missing_now;
        } else {
          add_slot(j, -1.0);
          --missing_now;
        }
      }
    };
    double esq = 0.0, fit = 0.0;
    MatrixXd ct, b, w, cs;
    for (Eigen::Index v0 = va; v0 < vb; v0 += kVertexBlock) {
      const Eigen::Index v1 = std::min(vb, v0 + kVertexBlock);
      const Eigen::Index r0 = 3 * v0, rows = 3 * (v1 - v0);
      b.noalias() = centred_rows(data, offset_, v0, v1) * alpha1.transpose();
      if (any_missing) {
        ct.resize(rows, k1);
        ct.leftCols(k) = basis_.middleRows(r0, rows).cast<double>();
        ct.col(k) = mean_.segment(r0, rows);
        Eigen::Index u = v0;  // start of the current run of constant S
        for (Eigen::Index v = v0 + 1; v <= v1; ++v) {
          const bool change = v < n && events(v).first != events(v).second;
          if (v < v1 && !change) continue;
          if (missing_now > 0) {
            const Eigen::Index a0 = 3 * (u - v0), len = 3 * (v - u);
            cs.noalias() = ct.middleRows(a0, len) * s.selfadjointView<Eigen::Lower>();
            b.middleRows(a0, len) += cs;
            esq += cs.cwiseProduct(ct.middleRows(a0, len)).sum();
          }
          if (change && v < vb) apply_events(v);
          u = v;
        }
      }
      w.noalias() = b * a_inv;
      fit += w.cwiseProduct(b).sum();
      basis_.middleRows(r0, rows) = w.leftCols(k).cast<float>();
      mean_.segment(r0, rows) = w.col(k);
    }
    esq_part[static_cast<std::size_t>(p)] = esq;
    fit_part[static_cast<std::size_t>(p)] = fit;
  });
  double expected_sq = observed_sq + s2 * missing_coordinates_;  // Σⱼ E‖xⱼ − offset‖²
  double fit = 0.0;                                              // tr([C x̄]ᵀB)
  for (int p = 0; p < workers; ++p) {
    expected_sq += esq_part[static_cast<std::size_t>(p)];
    fit += fit_part[static_cast<std::size_t>(p)];
  }
  sigma2_ = std::max((expected_sq - fit) / (static_cast<double>(d) * static_cast<double>(m)), floor_);

  EmStepReport report;
  report.iteration = ++iteration_;
  report.log_likelihood = ll;
  report.sigma2 = sigma2_;
  const double inf = std::numeric_limits<double>::infinity();
  report.gain = iteration_ == 1 ? inf : (ll - last_ll_) / observed_coordinates_;
  report.remaining = inf;
  if (iteration_ >= 3 && report.gain >= 0.0 && last_gain_ > 0.0) {
    const double rho = report.gain / last_gain_;
    if (rho < 1.0) report.remaining = report.gain * rho / (1.0 - rho);
  }
  // Converged: the last gain and the extrapolated rest are below the tolerance; or the gain has stalled at
  // rounding level (|gain| tiny against the tolerance), or is negative: EM cannot decrease the likelihood
  // in exact arithmetic, so a drop means rounding (the missing-row Grams are differences of prefix sums
  // and carry about 1e-9 relative error) has taken over and further iterations only wander.
  converged_ = iteration_ >= 2 && ((report.gain <= options_.tolerance && report.remaining <= options_.tolerance) ||
                                   std::abs(report.gain) <= 1e-3 * options_.tolerance || report.gain < 0.0);
  report.converged = converged_;
  last_gain_ = iteration_ == 1 ? inf : report.gain;
  last_ll_ = ll;
  return report;
}

namespace {
/// Eigen-decomposition of CᵀC (descending; accumulated in float64 over row blocks): C V has orthogonal
/// columns with norms √λ.
std::pair<VectorXd, MatrixXd> orthogonal_rotation(const MatrixXf& basis) {
  MatrixXd gram = MatrixXd::Zero(basis.cols(), basis.cols());
  MatrixXd cb;
  for (Eigen::Index r0 = 0; r0 < basis.rows(); r0 += 3 * kVertexBlock) {
    const Eigen::Index rows = std::min<Eigen::Index>(3 * kVertexBlock, basis.rows() - r0);
    cb = basis.middleRows(r0, rows).cast<double>();
    gram.selfadjointView<Eigen::Lower>().rankUpdate(cb.transpose());
  }
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram);  // reads the lower triangle
  return {eig.eigenvalues().reverse().cwiseMax(0.0), eig.eigenvectors().rowwise().reverse()};
}

/// c ← c V in place, one row block at a time in float64.
void rotate_rows(const MatrixXd& v, MatrixXf* c) {
  MatrixXd cb;
  for (Eigen::Index r0 = 0; r0 < c->rows(); r0 += 3 * kVertexBlock) {
    const Eigen::Index rows = std::min<Eigen::Index>(3 * kVertexBlock, c->rows() - r0);
    cb = c->middleRows(r0, rows).cast<double>() * v;
    c->middleRows(r0, rows) = cb.cast<float>();
  }
}
}  // namespace

LinearModel PpcaEm::model() const { return finish(basis_); }

LinearModel PpcaEm::release_model() {
  LinearModel out = finish(std::move(basis_));
  basis_ = MatrixXf();  // the object is spent
  return out;
}

LinearModel PpcaEm::finish(MatrixXf c) const {
  LinearModel out;
  out.mean = (offset_ + mean_).cast<float>();
  const auto [lambda, v] = orthogonal_rotation(c);
  rotate_rows(v, &c);
  out.basis = std::move(c);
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
  result.iterations = em.iterations();
  result.converged = em.converged();
  result.model = em.release_model();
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
    // A vertex that no training example of this fold observes has no model there (EM leaves it at the
    // offset, 0): eq. 9 cannot use it, so it is taken as missing in the held-out examples. This happens
    // when one example alone covers a region (a complete reference scan among partial ones).
    const Eigen::Index n = data.num_vertices();
    std::vector<std::uint8_t> seen(static_cast<std::size_t>(n), tr.observed.size() == 0 ? 1 : 0);
    for (Eigen::Index i = 0; i < tr.observed.cols(); ++i)
      for (Eigen::Index v = 0; v < n; ++v) seen[static_cast<std::size_t>(v)] |= tr.observed(v, i) != 0 ? 1 : 0;
    ExampleData te_known = te;
    if (te_known.observed.size() == 0) te_known.observed = VertexMask::Ones(n, te.count());
    std::vector<Eigen::Index> keep;
    for (Eigen::Index j = 0; j < te.count(); ++j) {
      Eigen::Index left = 0;
      for (Eigen::Index v = 0; v < n; ++v) {
        if (seen[static_cast<std::size_t>(v)] == 0) te_known.observed(v, j) = 0;
        left += te_known.observed(v, j) != 0 ? 1 : 0;
      }
      if (left > 0) keep.push_back(j);
    }
    if (static_cast<Eigen::Index>(keep.size()) != te.count()) te_known = te_known.subset(keep);
    RMORPH_RETURN_IF_ERROR(add_parts(model, te_known, &parts).with_context("fold " + std::to_string(f)));
  }
  report_progress(progress, "cv", 1.0);
  return heldout_fixed_point(parts);
}

}  // namespace rmorph::model
