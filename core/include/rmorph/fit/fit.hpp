// Fitting a morphable model to a scan: the MAP estimate of the paper's sec. 4, step 4, by stochastic
// Newton descent (Blanz & Vetter 1999, sec. 4; Romdhani & Vetter 2005 for the stochastic subsets).
//
// Unknowns: shape coefficients α (k), the rigid pose ρ of the model in the scan's frame (rotation,
// translation, scale: x_scan = s·R·x_model + t) and texture coefficients β. The energy (DESIGN.md §1)
//
//   E = E_data / σ_R² + ‖α‖² + ‖β‖² + Σ (ρ − ρ̄)² / σ_ρ²
//
// (with an expression part, model::MorphableModel::expression, also + ‖γ‖²: the expression coefficients
// are fitted with α, since real scans are not neutral)
//
// is minimised with E_data measured in 3D, point-to-plane, on the overlap only: for model vertex i at
// y_i = s·R·(s̄_i + C_i α) + t, its closest point q_i on the scan and the scan normal n_i there give the
// residual r_i = n_iᵀ(y_i − q_i). Why 3D and not the paper's cylindrical image difference: a scan arrives
// in any pose, so its cylindrical image changes with ρ and would have to be re-rasterised per iteration;
// point-to-plane residuals are exact for any pose, converge fast along the normal, and the overlap is a
// per-vertex test (no match within the distance gate, a closest point on the scan's boundary or a normal
// more than 60° off → the vertex does not count). Colour does not move the correspondence here (the flow
// of core/flow uses it); β is then the eq. 8 inference on the matched vertices' scan colours.
//
// Each iteration draws a random subset of model vertices (the stochastic part), finds their matches,
// weights residuals robustly (Huber on a MAD scale) and takes one Gauss–Newton step on
// (α_active, ρ) with the prior's exact Hessian. Schedule, coarse to fine: the subset grows
// geometrically, the number of active components grows from `components_first` to k over the first
// two thirds of the iterations, and the distance gate shrinks from `max_distance_first` to a multiple of
// the residuals' robust scale. σ_R² is max(model σ²_shape, current robust residual variance): bad early
// correspondences weigh little, and at convergence the noise level is the model's own (eq. 5).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rmorph/align/align.hpp"
#include "rmorph/align/similarity.hpp"
#include "rmorph/common/eigen.hpp"
#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/mesh/scan_matcher.hpp"
#include "rmorph/mesh/surface_index.hpp"
#include "rmorph/model/morphable_model.hpp"

namespace rmorph::fit {

/// The rigid pose ρ of the fit: the model-to-scan similarity, x_scan = scale · rotation · x_model + translation
/// (translation in scan units).
using Pose = align::Similarity;

struct FitOptions {
  int iterations = 40;         ///< Gauss–Newton steps (default 40), >= 1
  int samples_first = 400;     ///< model vertices drawn at the first iteration (default 400)
  int samples_last = 6000;     ///< ... at the last (default 6000); geometric in between
  /// Shape components fitted at first (default 1: the pose and the largest component settle before the
  /// finer ones can trade shape for pose; with 4, the real scan ../shared/data/scans/james slid, its
  /// landmarks 25 mm off against 4.5 mm); all k after 2/3 of the iterations.
  int components_first = 1;
  /// Shape components (with an expression part: shape and expression components, largest first) fitted
  /// at most; -1 (default) all of the model's.
  int max_components = -1;
  /// σ_R² floor in model unit² (0, default: the model's σ²_shape; if that is 0 too, 1e-8 of the total
  /// variance Σwᵢ²).
  double sigma2_data = 0.0;
  /// Distance gate of the first iteration as a fraction of the mean face's bounding-box diagonal
  /// (default 0.1); it shrinks towards `gate_robust_factor` robust residual scales (default 4), but not
  /// below 3 σ_R.
  double max_distance_first = 0.1;
  double gate_robust_factor = 4.0;
  double max_normal_angle_deg = 60.0;  ///< model and scan normals further apart do not match (default 60°)
  double huber_k = 2.0;                ///< Huber threshold in robust scales (default 2)
  /// Pose prior around the initial pose ρ̄ (σ_ρ): rotation (degrees, default 30), translation of the
  /// face centre (fraction of the face diagonal, default 0.5), log-scale (default 0.3).
  double prior_rotation_deg = 30.0;
  double prior_translation = 0.5;
  double prior_log_scale = 0.3;
  bool fit_texture = true;            ///< estimate β from the matched scan colours (default true)
  std::uint64_t seed = 1;             ///< the random subsets (same seed → same fit)
  /// Workers for each step's closest-point queries (0, default: all cores; 1 in wasm). Every sample's
  /// match is computed alone and the matched ones are kept in sample order, so the fit is the same on
  /// any count.
  int threads = 0;
  /// Initial pose (model → scan). Absent (default): the landmark-free alignment of the scan to the mean
  /// shape (core/align: unit guess, several starts, trimmed ICP with scale), inverted; the model's unit is
  /// taken from the model, the scan's guessed unless `align.scan_unit` says it.
  std::optional<Pose> initial_pose;
  /// Options of that alignment (coarse_iterations at least 30; reference_unit is not read: the model's).
  align::AlignOptions align;
  /// FitResult::warnings: fewer than warn_matched (default 0.3) of the model's vertices matched; an RMS
  /// residual over the matched vertices above warn_rms (default 0.01, 3 mm on a 0.3 m face) of the mean
  /// face's diagonal; the initial alignment's scale within 2 % of the bound of its search; the fitted
  /// scale farther than the alignment's bound (AlignReport::max_scale_change) from the scale of the
  /// unit its start came from (AlignReport::hypothesis_scale), or from the alignment's scale where that
  /// came from the size rule (AlignReport::scale_from_size).
  double warn_matched = 0.3;
  double warn_rms = 0.01;
  /// finish() refuses the scan as not a face (kInvalidData) when the mean squared shape coefficient
  /// ‖α‖²/k exceeds this (default 16, i.e. 4 standard deviations per component, where N(0, I) gives 1;
  /// what real scans, generated faces and a box give with the default model is in the README, "On real
  /// scans"); 0 never refuses.
  double refuse_mean_alpha2 = 16.0;
};

/// Checks ranges; kInvalidArgument naming the option.
Status validate(const FitOptions& options);

/// What one iteration did.
struct FitStepReport {
  int iteration = 0;
  int components = 0;          ///< active shape components
  int samples = 0;             ///< model vertices drawn
  int matched = 0;             ///< of them, with a valid match on the scan
  double rms = 0.0;            ///< RMS point-to-plane residual of the matches before the step, scan units
  double robust_scale = 0.0;   ///< 1.4826·MAD of the residuals, scan units
  double gate = 0.0;           ///< distance gate used, scan units
  double sigma2_data = 0.0;    ///< σ_R² used, model unit²
  double energy_data = 0.0;    ///< E_data/σ_R², scaled to all model vertices
  double energy_prior = 0.0;   ///< ‖α‖² + pose prior
  double step_norm = 0.0;      ///< ‖Δα‖ of this step
};

/// The outcome of a fit. Meshes are in model topology and the MODEL's frame and unit (map them into the
/// scan's frame with `to_scan_frame`).
struct FitResult {
  VectorXd alpha;               ///< k shape coefficients of the SND approximation (~N(0, 1))
  /// k_e expression coefficients (~N(0, 1)), fitted with α under the same energy (empty without an
  /// expression part); the approximation is s̄ + C_s α + C_e γ.
  VectorXd gamma;
  VectorXd beta;                ///< texture coefficients (eq. 8 on the matched colours; empty without texture)
  Pose pose;                    ///< model → scan
  Pose initial_pose;            ///< ρ̄, where the fit started
  std::optional<align::AlignReport> alignment;  ///< the initial alignment, when it ran
  mesh::Mesh approximation;     ///< instance(α, β): the SND approximation, every vertex valid
  /// The scan resampled into model topology by the final matches: vertex i is the scan point matched to
  /// approximation vertex i, mapped into the model frame, with its colour; `valid` 0 where none matched.
  mesh::Mesh warped;
  VectorXd distance;            ///< n: |closest distance| of each approximation vertex to the scan (scan units; +inf unmatched)
  double matched_fraction = 0;  ///< of the model's vertices
  double observed_rms = 0;      ///< RMS distance approximation → scan over the matched vertices, scan units
  std::vector<FitStepReport> steps;
  /// Why this fit may be poor, one sentence each (empty when nothing is suspect; see FitOptions::warn_*):
  /// little of the model matched, a large residual, the alignment's scale at its bound.
  std::vector<std::string> warnings;
  /// The scan's triangles wind clockwise seen from outside (its normals point inwards); the fit took its
  /// normals reversed (decided by a vote of normal agreement at the initial pose).
  bool scan_inside_out = false;
};

/// The part of fitting that depends on the model alone, built once and shared by any number of fits (the
/// page's refits, batch fitting, the learning loop's examples): the shape basis copied row-major (a
/// vertex's 3×k block contiguous, which the per-sample evaluation and Jacobian read), the mean shape's
/// normals, centroid and size, and the alignment reference (the mean's surface index). Building it costs
/// about 0.4 s at 50,000 vertices × 100 components, mostly the first touch of the copy's 60 MB. Holds a
/// pointer to the model, which must outlive it.
class PreparedModel {
 public:
  /// Errors: kInvalidArgument for a model whose unit is not m, cm or mm, whose mean shape has zero size
  /// or no triangle to align to.
  static StatusOr<std::shared_ptr<const PreparedModel>> create(const model::MorphableModel& model);
  [[nodiscard]] const model::MorphableModel& model() const { return *model_; }

 private:
  friend class Fitter;
  PreparedModel() = default;
  const model::MorphableModel* model_ = nullptr;
  /// C_s row-major (3n × k, float32 as the model's): the one copy of the basis a fit reads; with an
  /// expression part [C_s | C_e] (3n × (k_s + k_e)), columns ordered by wᵢ descending.
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> basis_rows_;
  /// Per column of basis_rows_: j ≥ 0 is shape component j, −1 − j expression component j.
  std::vector<int> column_source_;
  Matrix3Xf mean_normals_;                    // model frame, of the mean shape
  Vector3d model_center_ = Vector3d::Zero();  // centroid of the mean shape, model frame
  double model_diagonal_ = 1.0;               // of the mean shape, model unit
  std::optional<align::Aligner> aligner_;     // reference: the mean shape, in the model's unit
};

/// Stepped form (the page runs one step per message so it can show progress and be cancelled).
/// Holds pointers to the model and scan, which must outlive it.
class Fitter {
 public:
  /// The same with a model prepared once (see PreparedModel); the fit keeps the preparation alive.
  static StatusOr<Fitter> create(std::shared_ptr<const PreparedModel> prepared, const mesh::Mesh& scan,
                                 const FitOptions& options = {}, const std::string& scan_name = "scan",
                                 ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);
  /// Errors: kInvalidArgument for bad options, a model without shape components, or a scan with no
  /// triangles with three valid, finite vertices (the message names the scan as `scan_name`); the
  /// alignment's errors; kCancelled. The initial alignment (when no initial pose is given) runs here and
  /// reports progress phase "align".
  static StatusOr<Fitter> create(const model::MorphableModel& model, const mesh::Mesh& scan,
                                 const FitOptions& options = {}, const std::string& scan_name = "scan",
                                 ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);
  /// One Gauss–Newton iteration. kInvalidArgument when done() already, kInvalidData when no model
  /// vertex matches the scan (the message says the initial pose is probably wrong).
  StatusOr<FitStepReport> step();
  [[nodiscard]] bool done() const { return iteration_ >= options_.iterations; }
  [[nodiscard]] int iteration() const { return iteration_; }
  [[nodiscard]] double progress() const { return static_cast<double>(iteration_) / options_.iterations; }
  /// The fitted coefficients so far: α alone, or with an expression part α and γ interleaved in the
  /// fitted basis' order (finish() splits them).
  [[nodiscard]] const VectorXd& alpha() const { return alpha_; }
  [[nodiscard]] const Pose& pose() const { return pose_; }
  /// The final dense matching of every model vertex and the outputs (may be called at any time; the
  /// usual caller calls it once done()). Errors: kInvalidData when nothing matches, or when the scan does
  /// not look like a face (FitOptions::refuse_mean_alpha2).
  [[nodiscard]] StatusOr<FitResult> finish() const;

 private:
  Fitter() = default;
  [[nodiscard]] Vector3d model_point(Eigen::Index vertex, int components) const;  // model frame
  [[nodiscard]] mesh::ScanMatch match(const Vector3d& y, const Vector3d& model_normal, double gate) const;
  /// +1, or −1 when the scan's normals point inwards (see FitResult::scan_inside_out).
  [[nodiscard]] double winding_sign() const;

  const model::MorphableModel* model_ = nullptr;
  const mesh::Mesh* scan_ = nullptr;
  FitOptions options_;
  std::string scan_name_;  // for messages
  std::optional<mesh::ScanMatcher> matcher_;  // the scan's index, normals, boundary and normal sign
  std::shared_ptr<const PreparedModel> prepared_;
  double sigma2_floor_ = 0.0;
  Pose pose_;
  Pose initial_pose_;
  VectorXd alpha_;
  int components_ = 0;
  int iteration_ = 0;
  double robust_scale_ = -1.0;  // scan units; < 0 before the first step
  std::uint64_t rng_state_ = 0;
  std::vector<FitStepReport> steps_;
  std::optional<align::AlignReport> alignment_;
};

/// One-off form: create, step until done (reporting progress, checking `cancel` between steps), finish.
StatusOr<FitResult> fit(const model::MorphableModel& model, const mesh::Mesh& scan, const FitOptions& options = {},
                        const std::string& scan_name = "scan", ProgressSink* progress = nullptr,
                        const CancelToken* cancel = nullptr);
/// The same with a model prepared once for many scans.
StatusOr<FitResult> fit(std::shared_ptr<const PreparedModel> prepared, const mesh::Mesh& scan,
                        const FitOptions& options = {}, const std::string& scan_name = "scan",
                        ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);

/// Metres per unit of a model's unit name ("m", "cm", "mm"), or 0 for any other name.
double meters_per_unit(const std::string& unit);

/// `mesh` (model frame) mapped into the scan's frame by `pose`; normals are not stored, so only positions change.
mesh::Mesh to_scan_frame(const mesh::Mesh& mesh, const Pose& pose);

/// Metres per scan unit as the fitted pose implies it (model metres per unit / pose.scale), snapped to the
/// nearest (in log scale) of m, cm, mm and inch: what a GLB in the scan's frame declares, so that it
/// overlays the scan (a unitless photoscan gets the unit its found size is closest to).
double nearest_scan_meters_per_unit(const std::string& model_unit, const Pose& pose);

}  // namespace rmorph::fit
