// The iterative learning algorithm of the paper's sec. 4 (steps 1–9): correspondence and morphable model
// learnt together from raw scans with holes.
//
//   1  the model is set to a reference scan M_k (its own triangles become the reference topology K; the
//      model's frame and unit are the reference's), A₁ = ∅
//   2  while A_j ≠ {1..m} (and at most `iterations` times):
//   3    for every example i ∉ A_j, in parallel:
//   4–6    correspond it to the current model (core/fit: fit, then the correspondence method, missing
//          vertices marked). At the first iteration the model is the reference alone (no components), so
//          step 4 is only a rigid alignment; the paper then flows against the reference (method
//          reference-flow). rmorph's default for every iteration is fit+refine: the fit (rigid only at
//          the first iteration), then the reference's or the approximation's surface deformed onto the scan
//          by non-rigid ICP (fit/refine.hpp). With closest points (closest-mean, fit-only) the caricatures
//          fold, so step 7 rejects nearly every example and the loop never grows past the two it must
//          take; the refinement's smooth deformation folds far less. The
//          README's learning table has the figures. Every method stays selectable.
//   7    select A_{j+1} ⊇ A_j: every new candidate's caricature (factor 2) and anti-face (factor −1) are
//        scored for correspondence artefacts (selection.hpp); those at or below the threshold are accepted,
//        at most `max_new_per_iteration` of them (lowest scores first) except at the last iteration; the
//        person's `accept` / `reject` lists override the score. A model needs two examples: when A would
//        hold fewer, the unrejected example with the lowest score is taken even over the threshold.
//   8    rebuild shape and texture models from {M'_i | i ∈ A_{j+1}} by PPCA-EM with missing data
//   9    σ² by eq. 9 on the examples not in A_{j+1}; by 10-fold cross-validation on A_{j+1} at the loop's
//        last iteration (all in, or `iterations` reached: where the paper's loop would go on, rmorph
//        stops with the examples it trusts and cross-validates on them).
//
// Plain mode (the classic pipeline the paper compares against): one pass, flow against the reference for
// every example, every example accepted unless rejected by the person (scores are still reported), plain
// PCA of the examples with their missing vertices filled with the per-vertex mean of the examples that
// have them (no missing-data handling), σ² = 0. Its noise estimate by 10-fold cross-validation is
// reported (`noise_cv`) for the paper's comparison, but not stored in the model.
//
// Determinism: the fit of example i at iteration j is seeded from (seed, j, i); examples are processed
// in any order on any number of threads and written to their own slots, so the per-example work does not
// depend on the thread count, and a run resumed from a checkpoint (checkpoint.hpp) equals an
// uninterrupted run bitwise (tests/learn, resumed on 1 thread after 2). One caveat: core/model's EM splits
// its row blocks over `threads` once d·m·k ≥ 2²² and sums the per-thread parts, so on such problems a
// different thread count can change the last bits; resume with the same --threads to be bitwise equal.
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/fit/correspond.hpp"
#include "rmorph/learn/selection.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/ppca.hpp"

namespace rmorph::learn {

/// How σ² is estimated at step 9.
enum class Sigma2Mode {
  kPaper,  ///< default: eq. 9 on the examples not in the subset; 10-fold CV at the last iteration
  kCv,     ///< 10-fold CV on the subset at every iteration (slow: `folds` EM fits per iteration)
  kFixed,  ///< `sigma2_fixed` (model unit², texture: `sigma2_texture_fixed`)
};

struct LearnOptions {
  /// Iterations of the loop at most (default 3), >= 1. The loop ends earlier when every example is in.
  int iterations = 3;
  /// Reference scan index; -1 (default) chooses automatically (`choose_reference`).
  int reference = -1;
  /// Correspondence from the second iteration on: fit+refine (default), fit-only or fit+flow (the paper's
  /// literal step 5). See the file comment for why.
  fit::CorrespondMethod method = fit::CorrespondMethod::kFitRefine;
  /// Correspondence while the model has no components (the first iteration): fit+refine (default: rigid
  /// alignment, then the reference deformed onto the scan), closest-mean or reference-flow (the paper's);
  /// another model-fit method is an error. Plain mode always uses reference-flow.
  fit::CorrespondMethod first_method = fit::CorrespondMethod::kFitRefine;
  /// Options of every correspondence (method overridden per iteration; fit.seed derived per (iteration,
  /// example)). Default: core/fit's defaults with 20 fit iterations (the learning loop refits every
  /// iteration) and no "not a face" refusal (a few examples' model is no measure of a face; step 7 judges).
  fit::CorrespondOptions correspond = default_correspond_options();
  /// Shape and texture components of the rebuilt model; -1 (default) = |A| − 1, else min(this, |A| − 1).
  int components = -1;
  Sigma2Mode sigma2_mode = Sigma2Mode::kPaper;
  double sigma2_fixed = 0.0;          ///< kFixed: shape σ², model unit²
  double sigma2_texture_fixed = 0.0;  ///< kFixed: texture σ²
  int cv_folds = 10;                  ///< folds of the cross-validation (default 10, the paper's)
  /// EM of step 8 (and of the CV folds). Default: core/model's, at most 200 iterations.
  model::EmOptions em = default_em_options();
  /// Subset selection (step 7): the score's limits; `threshold` scales all of them (default 1).
  SelectionOptions selection;
  /// New examples accepted per iteration at most, lowest scores first; -1 (default) = ceil((m − 1) /
  /// iterations), so the training set grows over the iterations; 0 = no cap. The last iteration has no cap.
  int max_new_per_iteration = -1;
  /// Example indices always accepted (when their correspondence succeeds) / never accepted: the paper's
  /// supervisor. A rejected reference is an error.
  std::vector<int> accept;
  std::vector<int> reject;
  bool plain = false;      ///< the classic pipeline (see the file comment)
  bool texture = true;     ///< learn a texture model when every scan has colours (default true)
  /// Worker threads for the per-example work natively (0, default: hardware concurrency); 1 in wasm.
  int threads = 0;
  std::uint64_t seed = 1;  ///< seeds every fit (see the file comment)

  static fit::CorrespondOptions default_correspond_options();
  static model::EmOptions default_em_options();
};

/// Checks ranges (iterations >= 1, folds >= 2, σ² >= 0, ...); kInvalidArgument naming the option.
Status validate(const LearnOptions& options);

/// One example's state in the loop.
struct ExampleState {
  bool processed = false;      ///< has a correspondence (from the latest iteration that processed it)
  bool accepted = false;       ///< in the training subset A
  int accepted_iteration = 0;  ///< 1-based iteration it got in (0: not in)
  /// The example in reference topology, in the model's frame and unit, `valid` marking found vertices;
  /// triangles are the model's. Empty until processed.
  mesh::Mesh warped;
  fit::Pose pose;              ///< model → scan, of the latest correspondence
  double found_fraction = 0.0;
  SelectionScore score;        ///< of the latest correspondence
  /// Why it is not in A (empty when it is): the score's reasons, "rejected by the supervisor", the
  /// correspondence's error message, "not among the N best this iteration".
  std::string reason;
};

/// What one iteration of the loop did.
struct IterationReport {
  int iteration = 0;                 ///< 1-based
  std::string method;                ///< correspondence method used (`first_method` at the first)
  std::vector<int> processed;        ///< examples corresponded this iteration
  std::vector<int> newly_accepted;   ///< examples that got into A at this iteration
  std::vector<int> accepted;         ///< A_{j+1}, ascending
  int components = 0;                ///< shape components of the rebuilt model
  double sigma2_shape = 0.0;         ///< model unit² (the model's: 0 in plain mode)
  double sigma2_texture = 0.0;
  std::string sigma2_source;         ///< "heldout", "cv", "fixed", "em" (EM's own: nothing to hold out), "plain"
  double df_shape = 0.0;             ///< eq. 7 at sigma2_shape
  double variance_sum_shape = 0.0;   ///< Σ wᵢ², model unit²
  /// The 10-fold CV noise estimate when it ran (the last iteration): the regularized model's σ², or in
  /// plain mode that of the plain model's data (not stored in the model, whose σ² is 0), and df at it —
  /// the paper's comparison. NaN otherwise.
  double noise_cv = std::numeric_limits<double>::quiet_NaN();
  double df_at_noise_cv = std::numeric_limits<double>::quiet_NaN();
  int em_iterations = 0;             ///< of the shape EM (0 in plain mode)
  bool final = false;                ///< the loop's last iteration
  double seconds_correspond = 0.0;   ///< wall time per stage
  double seconds_select = 0.0;
  double seconds_build = 0.0;
  double seconds_sigma2 = 0.0;
};

/// The stepped loop. Owns the scans.
class Learner {
 public:
  /// `scans`: m >= 2 scans in any tessellation, pose and unit (holes allowed); `names` (m, or empty for
  /// "scan 0", ...) name them in messages. Chooses the reference when options.reference is -1
  /// (`choose_reference`, progress phase "reference"). Errors: kInvalidArgument for bad options, fewer
  /// than 2 scans, names of the wrong count, a reference index out of range, a reference with missing
  /// vertices or an unknown unit, indices in accept/reject out of range or in both, the reference
  /// rejected; a scan failing mesh::validate (named); kCancelled.
  static StatusOr<Learner> create(std::vector<mesh::Mesh> scans, std::vector<std::string> names,
                                  const LearnOptions& options = {}, ProgressSink* progress = nullptr,
                                  const CancelToken* cancel = nullptr);

  /// One iteration (steps 3–9). Progress phases "correspond" (fraction = examples done), "select",
  /// "build" (EM), "sigma2". On kCancelled (checked between examples and inside the EM and CV) the state
  /// is unchanged. kInvalidArgument when done(). An example whose correspondence fails is not accepted
  /// and its error is its `reason`; the step fails (kInvalidData) only when fewer than 2 examples are
  /// in A after selection at the last iteration.
  StatusOr<IterationReport> step(ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);

  [[nodiscard]] bool done() const { return done_; }
  [[nodiscard]] int iteration() const { return iteration_; }  ///< iterations completed
  [[nodiscard]] int reference() const { return reference_; }
  [[nodiscard]] const model::MorphableModel& model() const { return model_; }
  [[nodiscard]] const std::vector<ExampleState>& examples() const { return examples_; }
  [[nodiscard]] const std::vector<IterationReport>& reports() const { return reports_; }
  [[nodiscard]] const std::vector<mesh::Mesh>& scans() const { return scans_; }
  [[nodiscard]] const std::vector<std::string>& names() const { return names_; }
  [[nodiscard]] const LearnOptions& options() const { return options_; }

  /// The whole state after the last completed iteration as bytes (format in learn.cpp; "RMLEARN1").
  [[nodiscard]] std::vector<std::uint8_t> serialize() const;
  /// A learner continuing from `serialize()` bytes, with the same scans and names. `options` must agree
  /// with the saved run in what shapes the result (plain, method, reference, components, σ² mode, seed;
  /// `iterations` may differ). Errors (kInvalidData, naming `name`): not a checkpoint, truncated, another
  /// version, another set of scans (count, names or vertex counts), options that disagree.
  static StatusOr<Learner> restore(std::span<const std::uint8_t> bytes, const std::string& name,
                                   std::vector<mesh::Mesh> scans, std::vector<std::string> names,
                                   const LearnOptions& options = {});

 private:
  Learner() = default;
  /// Steps 8–9 from the examples marked accepted.
  Status rebuild(IterationReport& report, bool final, ProgressSink* progress, const CancelToken* cancel);

  std::vector<mesh::Mesh> scans_;
  std::vector<std::string> names_;
  LearnOptions options_;
  int reference_ = 0;
  double reference_scale_ = 1.0;  ///< model → reference scan scale (1 unless its unit was converted)
  model::MorphableModel model_;
  std::vector<ExampleState> examples_;
  std::vector<IterationReport> reports_;
  int iteration_ = 0;
  bool done_ = false;
};

/// The automatic reference: the most complete and most typical scan. Completeness is the surface area in
/// m² (each scan's unit guessed by core/align); candidates are the scans with at least 90 % of the largest
/// area (at most 3, largest first); typicality is the median trimmed RMS (in metres) of up to 8 other
/// scans (evenly spaced indices) rigidly aligned to the candidate; the candidate with the smallest median
/// wins (ties: the larger area). Scans with missing vertices are not candidates. The alignments of one
/// candidate run on `threads` workers (0: hardware concurrency; 1 in wasm); the choice does not depend
/// on it. Errors: no candidate (every scan has missing vertices or an unknown unit), the alignment's;
/// kCancelled.
StatusOr<int> choose_reference(const std::vector<mesh::Mesh>& scans, ProgressSink* progress = nullptr,
                               const CancelToken* cancel = nullptr, int threads = 0);

struct LearnResult {
  model::MorphableModel model;
  std::vector<ExampleState> examples;
  std::vector<IterationReport> reports;
  int reference = 0;
};

/// One-off: create, step until done. Errors: those of create and step.
StatusOr<LearnResult> learn(std::vector<mesh::Mesh> scans, std::vector<std::string> names,
                            const LearnOptions& options = {}, ProgressSink* progress = nullptr,
                            const CancelToken* cancel = nullptr);

}  // namespace rmorph::learn
