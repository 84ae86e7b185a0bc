// Probabilistic PCA learnt from examples with missing vertices (the paper's sec. 3, eq. 5, "an iterative
// EM-algorithm can be used to estimate both the generative matrix and the noise σ² [13]"), and the σ²
// estimators of eq. 9 on held-out examples with missing vertices and by k-fold cross-validation.
//
// Data: m examples in reference topology, d = 3n coordinates each, as one d×m float32 matrix (stored once)
// and an n×m per-vertex mask (a missing vertex removes its three coordinates).
#pragma once

#include <cstdint>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::model {

/// n×m per-vertex flags (1 observed, 0 missing), one column per example.
using VertexMask = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic>;

/// Examples with missing vertices. `values` is d×m (d = 3n, x y z interleaved), float32; entries of missing
/// vertices are never read. `observed` is n×m, or empty when every vertex is observed.
struct ExampleData {
  MatrixXf values;
  VertexMask observed;

  [[nodiscard]] Eigen::Index dim() const { return values.rows(); }
  [[nodiscard]] Eigen::Index count() const { return values.cols(); }
  [[nodiscard]] Eigen::Index num_vertices() const { return values.rows() / 3; }
  /// True when vertex v of example j is observed.
  [[nodiscard]] bool is_observed(Eigen::Index v, Eigen::Index j) const {
    return observed.size() == 0 || observed(v, j) != 0;
  }
  /// Fraction of missing vertices over all examples, in [0, 1].
  [[nodiscard]] double missing_fraction() const;
  /// The d-vector coordinate mask of example j.
  [[nodiscard]] MaskX coordinate_mask(Eigen::Index j) const;
  /// The vertices no example observes, ascending (empty for complete data). A model learnt from such data
  /// has nothing to go on there (PPCA leaves them at the origin), so user-facing builds refuse it.
  [[nodiscard]] std::vector<Eigen::Index> unobserved_vertices() const;
  /// The examples with the given column indices (in that order).
  [[nodiscard]] ExampleData subset(const std::vector<Eigen::Index>& columns) const;
  /// Checks shapes (d = 3n, mask n×m or empty), finiteness of observed entries, and that every example
  /// has at least one observed vertex. Errors (kInvalidArgument) name the example: "example 3 has no
  /// observed vertex".
  [[nodiscard]] Status check() const;
};

struct EmOptions {
  /// Number of components k; -1 (default) means m − 1. Must be ≤ m − 1.
  int components = -1;
  /// At most this many EM iterations (default 500).
  int max_iterations = 500;
  /// Converged when the log-likelihood gain of the last iteration, per observed coordinate (nats), and the
  /// gain still to come estimated from the geometric decay of the gains (EM converges linearly: remaining ≈
  /// g·ρ/(1 − ρ), ρ = g_t/g_{t−1}) are both below this (default 1e-7). Per coordinate, not relative to |L|:
  /// L shifts with the length unit and can be near 0, so |ΔL|/|L| is not a sound test.
  double tolerance = 1e-7;
  /// σ² never falls below `sigma2_floor · (mean observed variance per coordinate)` (default 1e-8; for data
  /// without variation, 1e-12 of the mean square of the per-coordinate means takes the variance's place). With
  /// k = m − 1 the likelihood grows without bound as σ² → 0 (the paper: "the estimate of σ² given by the
  /// EM-algorithm would be zero"); the floor stops that, and EM converges once σ² sits on it.
  double sigma2_floor = 1e-8;
  /// Worker threads natively (0 = std::thread::hardware_concurrency()); 1 under Emscripten and when
  /// d·m·k < 2²² (small problems, where starting threads costs more than it saves).
  int threads = 0;
};

/// What one EM iteration did.
struct EmStepReport {
  int iteration = 0;             ///< 1-based
  double log_likelihood = 0.0;   ///< of the observed data under the parameters *before* this step (nats)
  double sigma2 = 0.0;           ///< σ² after this step, unit²
  /// (L_t − L_{t−1}) / observed coordinates, nats (infinity at the first iteration; never negative in exact
  /// arithmetic: EM is monotone).
  double gain = 0.0;
  /// Estimated gain still to come per observed coordinate, gain·ρ/(1 − ρ) with ρ the ratio of the last two
  /// gains (infinity while ρ ≥ 1 or before three iterations).
  double remaining = 0.0;
  bool converged = false;
};

/// PPCA by EM with missing data: Tipping & Bishop, "Probabilistic principal component analysis", JRSS B
/// 61(3), 1999, sec. 3.2 and appendix A.5, with the missing-data E-step of Ilin & Raiko, "Practical
/// approaches to principal component analysis in the presence of missing values", JMLR 11, 2010, sec. 3.
/// Mean x̄, C and σ² are estimated jointly (the M-step treats [C x̄] as one matrix on the augmented latent
/// [α; 1]); the missing coordinates are latent too, which makes each step exact EM with one (k+1)×(k+1)
/// system for all rows, so the observed-data log-likelihood never decreases. Maximum-likelihood
/// normalisation (1/m, not 1/(m − 1)). Stepped: create(), then step() until a report says converged (or
/// call fit_ppca). Memory beyond the data: C once, in float32 (d×k, about the data's size when k = m − 1),
/// updated in place row block by row block; m·(k+1)(k+2)/2 float64 per-example statistics (symmetric,
/// packed); a few row blocks of float64 work space per thread. All arithmetic is in float64; only C's
/// storage is float32, so each M-step rounds C (relative 6e-8), which can cost a log-likelihood loss of
/// that order squared over σ² per coordinate — visible only with σ² on the floor (see
/// EmOptions::sigma2_floor).
class PpcaEm {
 public:
  /// Holds a pointer to `data`, which must outlive the object. Initialises from PCA of the mean-imputed
  /// data. Errors: kInvalidArgument from data.check(), m < 2, or k not in [1, m − 1].
  static StatusOr<PpcaEm> create(const ExampleData& data, const EmOptions& options = {});

  /// One E-step and M-step. Cost per iteration O(d·m·k + d·k² + E·k² + m·k³), E the number of places
  /// (vertex, example) where an example's observed/missing state changes along the vertex order: the
  /// Gram of each example's missing rows comes from differences of one running prefix Gram at those
  /// places, so holes (long runs of missing vertices) cost little however large they are. Threads natively.
  EmStepReport step();
  [[nodiscard]] bool converged() const { return converged_; }
  [[nodiscard]] int iterations() const { return iteration_; }
  /// The current parameters as a LinearModel: columns of C rotated to be orthogonal (C = UW), σ² = EM's.
  [[nodiscard]] LinearModel model() const;
  /// As model(), rotating C in place into the result (no second d×k copy); the object is spent.
  LinearModel release_model();

 private:
  /// The model with basis c V (c rotated in place; V from the eigen-decomposition of cᵀc).
  LinearModel finish(MatrixXf c) const;

  const ExampleData* data_ = nullptr;
  EmOptions options_;
  int threads_ = 1;
  VectorXd offset_;   ///< d: the observed mean per coordinate, subtracted from the data for precision
  VectorXd mean_;     ///< d: x̄ − offset
  MatrixXf basis_;    ///< d×k: C, stored in float32 (the data's precision), computed with in float64 blocks
  double sigma2_ = 0.0;
  double floor_ = 0.0;
  double observed_coordinates_ = 0.0;
  double missing_coordinates_ = 0.0;
  std::vector<std::int32_t> event_start_;  ///< n + 2: CSR offsets of the state changes at vertex v ∈ [0, n]
  std::vector<std::int32_t> event_example_;  ///< examples whose state at v differs from v − 1 (v = n: missing at n − 1)
  double last_ll_ = 0.0;
  double last_gain_ = 0.0;
  int iteration_ = 0;
  bool converged_ = false;
};

struct EmResult {
  LinearModel model;
  std::vector<double> log_likelihood;  ///< per iteration (non-decreasing)
  int iterations = 0;
  bool converged = false;
};

/// Runs PpcaEm to convergence or max_iterations. Reports phase "em" (fraction = iteration / max) to
/// `progress`; checks `cancel` between iterations and returns kCancelled.
StatusOr<EmResult> fit_ppca(const ExampleData& data, const EmOptions& options = {},
                            ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);

/// Eq. 9 on held-out examples with missing vertices: σ² = Σⱼ z'ⱼᵀ(z'ⱼ − ẑ'ⱼ) / Σⱼ d'ⱼ over the observed
/// coordinates z' = x' − x̄' of each test example, ẑ' the eq. 8 reconstruction at σ². As in
/// estimate_sigma2_heldout (whose normalisation this shares: the average over observed coordinates, which
/// is unbiased under eq. 5), Ẑ depends on σ², so this is the fixed point of that map, iterated from σ² = 0
/// to relative change 1e-9 (at most 200 iterations). Errors: dimension mismatch, data.check().
StatusOr<double> estimate_sigma2_heldout(const LinearModel& model, const ExampleData& test);

struct CrossValidationOptions {
  int folds = 10;   ///< k of k-fold (default 10, the paper's); clamped to m
  EmOptions em;     ///< how each fold's model is rebuilt (EM; plain PCA when the fold has no missing data
                    ///< and em.components is -1 or m_train − 1)
};

/// σ² by k-fold cross-validation: example j goes to fold j mod folds; for each fold the model is rebuilt
/// from the other folds and eq. 9 (eq. 8 reconstructions) is pooled over all held-out examples:
/// σ² = Σ_folds Σⱼ z'ⱼᵀ(z'ⱼ − ẑ'ⱼ(σ²)) / Σ d'ⱼ, iterated to its fixed point as above. A vertex that no
/// training example of a fold observes has no model in that fold and counts as missing in its held-out
/// examples (which are left out if nothing else of them is observed). Reports phase "cv".
/// Errors: m < 3, data.check(), a fold model failing; kCancelled.
StatusOr<double> estimate_sigma2_cv(const ExampleData& data, const CrossValidationOptions& options = {},
                                    ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);

}  // namespace rmorph::model
