// One linear-Gaussian model of the paper's sec. 3 (eq. 5):  x = x̄ + C α + ε,  α ~ N(0, I),
// ε ~ N(0, σ² I),  x ∈ R^d (d = 3n: x y z or R G B interleaved per vertex).
//
// Scaling of C. The paper writes C = UW from the SVD of the centred data Y = UWVᵀ and calls wᵢ² "the
// variance of the i-th principal component". rmorph keeps both statements true by taking the SVD of
// Y / sqrt(m − 1): then α ~ N(0, I) holds for the training examples, the columns of C are orthogonal with
// norms wᵢ, and wᵢ² is the sample variance along principal axis i (m = number of examples).
//
// Shape and texture are two such models, each with its own σ² (DESIGN.md §1).
#pragma once

#include <functional>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"

namespace rmorph::model {

struct LinearModel {
  VectorXf mean;   ///< d: x̄, the sample average of the examples
  MatrixXf basis;  ///< d×k: C, orthogonal columns, column i has norm wᵢ (descending)
  VectorXd w;      ///< k: wᵢ, singular values of C; wᵢ² = variance along principal axis i (unit²)
  double sigma2 = 0.0;  ///< σ² of eq. 5 in unit²; 0 = the plain (unregularized) model

  [[nodiscard]] Eigen::Index dim() const { return mean.size(); }
  [[nodiscard]] Eigen::Index components() const { return basis.cols(); }
  /// Checks the invariants above (sizes agree, w finite, non-negative, descending, σ² ≥ 0).
  [[nodiscard]] Status check() const;
};

struct PcaOptions {
  /// Keep at most this many components; -1 (default) keeps all m − 1.
  int max_components = -1;
  /// Drop components whose variance wᵢ² is below `relative_tolerance · w₀²` (numerically zero; default
  /// 1e-10, so only directions the data does not span are dropped).
  double relative_tolerance = 1e-10;
};

/// Plain PCA (the paper's σ² = 0 solution, C = UW) of m ≥ 2 complete examples, the columns of the d×m
/// matrix `examples`. Uses the m×m Gram matrix when m ≤ d/4 and an SVD of the data otherwise; both
/// accumulate in float64. Returns kInvalidArgument for m < 2, d = 0 or non-finite entries.
/// The returned model has σ² = 0.
StatusOr<LinearModel> build_pca(const MatrixXf& examples, const PcaOptions& options = {});

/// The coefficients of eq. 6 for a complete vector x (size d):
///   α̂ = (CᵀC + σ²I)⁻¹ Cᵀ(x − x̄) = (W² + σ²I)⁻¹ W Uᵀ(x − x̄),
/// which, C having orthogonal columns, is α̂ᵢ = cᵢ·(x − x̄) / (wᵢ² + σ²). Components with wᵢ = 0 get 0
/// (the pseudo-inverse at σ² = 0). Requires σ² ≥ 0 and x.size() == d.
VectorXd coefficients(const LinearModel& model, const VectorXf& x, double sigma2);

/// x̄ + C α (eq. 5 without noise; eq. 10 for one of shape or texture). α may be shorter than k (the
/// remaining coefficients are 0).
/// Natively the rows are split over std::thread workers when d·k is large (the product is memory-bound:
/// one pass over the float32 C); single-threaded under Emscripten.
VectorXf synthesize(const LinearModel& model, const VectorXd& alpha);

/// synthesize() into `out` (d floats, preallocated; e.g. a mesh's 3×n positions), no temporary.
void synthesize_to(const LinearModel& model, const VectorXd& alpha, Eigen::Map<VectorXf> out);

/// The regularized reconstruction of a complete x: synthesize(coefficients(x, σ²)).
VectorXf reconstruct(const LinearModel& model, const VectorXf& x, double sigma2);

/// Effective degrees of freedom (eq. 7): df(σ²) = Σᵢ wᵢ² / (wᵢ² + σ²). Equals the number of non-zero
/// components at σ² = 0 and decreases monotonically to 0 as σ² → ∞.
double degrees_of_freedom(const LinearModel& model, double sigma2);

/// Σᵢ wᵢ², the total variance along the principal axes (the paper's sec. 5 comparison), unit².
double variance_sum(const LinearModel& model);

/// What eq. 8's Gram C'ᵀC' needs of a model's C apart from the example, made once per model (its cost, two
/// O(d·k) probes, does not depend on the example) and shared by every PartialInference of that model:
/// the column norms ‖cⱼ‖² and whether the columns are orthogonal to float32 rounding. Then C'ᵀC' =
/// CᵀC − C_mᵀC_m = D − C_mᵀC_m (D = diag ‖cⱼ‖², C_m the missing rows) costs missing·k²/2 instead of
/// observed·k²/2. Columns that are not orthogonal (a model whose targets were quantized) take the direct
/// sum over the observed rows.
struct BasisGram {
  Eigen::Index dim = 0;     ///< d of the model it was made of
  VectorXd norms2;          ///< k: ‖cⱼ‖² (double, from the float32 C)
  bool orthogonal = false;  ///< C's columns orthogonal to within float32 rounding (probed)
  /// Probes `model.basis` (O(d·k) each, two of them, in double).
  static BasisGram of(const LinearModel& model);
};

/// Inference from the observed part of an example (eq. 8). Constructed once per observation pattern; a
/// new σ² then costs O(k²) plus the O(dk) synthesis. With C' the rows of C at the observed coordinates:
///   C'ᵀC' = V' W'² V'ᵀ   (eigen-decomposition of the k×k Gram, equivalent to the SVD C' = U'W'V'ᵀ),
///   α̂ = V' (W'² + σ²I)⁻¹ W'U'ᵀ(x' − x̄') = V' (W'² + σ²I)⁻¹ V'ᵀ C'ᵀ(x' − x̄'),
/// because W'U'ᵀ = V'ᵀC'ᵀ. At σ² = 0 directions with w'ᵢ² ≤ 1e-12·w'₀² are dropped (pseudo-inverse).
class PartialInference {
 public:
  /// `observed`: d flags, one per coordinate (1 observed); `x`: d values, read only where observed.
  /// Errors: kInvalidArgument for size mismatches or no observed coordinate.
  /// `basis`: BasisGram::of(model) when the caller keeps it across examples; otherwise it is made here
  /// when the complement sum would be cheaper (fewer coordinates missing than observed).
  static StatusOr<PartialInference> create(const LinearModel& model, const MaskX& observed, const VectorXf& x,
                                           const BasisGram* basis = nullptr);

  /// α̂ of eq. 8 at this σ² (≥ 0).
  [[nodiscard]] VectorXd coefficients(double sigma2) const;
  /// Posterior covariance of α given the observed part: σ² (C'ᵀC' + σ²I)⁻¹ (k×k). Zero at σ² = 0.
  [[nodiscard]] MatrixXd posterior_covariance(double sigma2) const;
  /// df of the observed part, Σ w'ᵢ²/(w'ᵢ² + σ²).
  [[nodiscard]] double degrees_of_freedom(double sigma2) const;
  /// Squared residual ‖x' − (x̄' + C'α̂)‖² over the observed coordinates at this σ², in unit², O(k²).
  [[nodiscard]] double observed_residual2(double sigma2) const;
  /// The eq. 9 summand of this example, z'ᵀ(z' − ẑ'(σ²)) = ‖z'‖² − Σᵢ p_i²/(w'ᵢ² + σ²) with z' = x' − x̄'
  /// and p = V'ᵀC'ᵀz', in unit², O(k).
  [[nodiscard]] double heldout_term(double sigma2) const;
  /// Per-coordinate predictive variance of the reconstruction x̄ + Cα̂ under the posterior of α:
  /// diag(C Σ_α Cᵀ), Σ_α = posterior_covariance(σ²), d values in unit² (all coordinates, observed or not;
  /// add σ² for the variance of a new noisy measurement). `model` must be the one this was created from.
  /// O(d·k²). Zero at σ² = 0.
  [[nodiscard]] VectorXd predictive_variance(const LinearModel& model, double sigma2) const;
  [[nodiscard]] Eigen::Index observed_count() const { return observed_count_; }

 private:
  VectorXd eigenvalues_;  ///< k: w'ᵢ², descending
  MatrixXd eigenvectors_; ///< k×k: V'
  VectorXd projection_;   ///< k: V'ᵀ C'ᵀ (x' − x̄')
  double data_norm2_ = 0; ///< ‖x' − x̄'‖²
  Eigen::Index observed_count_ = 0;
};

/// Maximum-likelihood σ² on a held-out set (eq. 9), σ² = tr(ZZᵀ − ẐZᵀ) / (d·t) for t complete test
/// examples (the columns of `test`, centred on the model's mean inside).
///
/// Normalisation: the paper prints "/m²"; rmorph reads it as the average over the d·t coordinates, which
/// makes the estimator unbiased under eq. 5: along a principal axis E[zᵢ(zᵢ − ẑᵢ)] = σ², and along every
/// direction C does not span E[ε²] = σ². Ẑ itself is the eq. 6 reconstruction at σ², so the estimate is
/// the fixed point of σ² ← tr(ZZᵀ − Ẑ(σ²)Zᵀ)/(d·t), iterated from the plain model's value (σ² = 0) until
/// the relative change is below 1e-9 (at most 200 iterations; the map is increasing, so the iterates rise
/// monotonically to the least fixed point).
StatusOr<double> estimate_sigma2_heldout(const LinearModel& model, const MatrixXf& test);

/// The fixed point of eq. 9's map σ² ← f(σ²) (f increasing, f ≥ 0), iterated from f(0) until the relative
/// change is below 1e-9, at most 200 iterations. Shared by every eq. 9 estimator (complete and missing data).
double sigma2_fixed_point(const std::function<double(double)>& f);

}  // namespace rmorph::model
