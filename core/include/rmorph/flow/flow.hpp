// Coarse-to-fine, gradient-based, multi-channel optical flow between two cylindrical images: the
// registration of the paper's sec. 2.2 (eq. 2 for the correspondence it yields, eq. 3 for the data term
// E(v) = Σ_p Σ_c w_c (I₂,c(p + v(p)) − I₁,c(p))²), after Bergen & Hingorani 1990 and Bergen, Anandan,
// Hanna & Hingorani 1992 (hierarchical model-based motion estimation): a mask-aware Gaussian or
// Laplacian pyramid (rmorph/flow/pyramid.hpp), I₂ pre-warped by the current flow at every level, a
// Gaussian-weighted local least-squares (Lucas–Kanade) solve per pixel, a few iterations per level.
//
// Only pixels where BOTH images are valid enter the data term: p covered in I₁ and the four bilinear taps
// of p + v(p) covered in I₂ (the paper's sec. 4, step 5: the sum runs over the overlap only, so the
// boundary of a partial scan cannot drag the flow). Pixels whose window holds too little overlap take
// the update of their neighbourhood (push-pull interpolation), never one made up from absent data.
//
// Convention: the flow lives on I₁'s grid and I₂(p + v(p)) ≈ I₁(p); u is the column (x) displacement and
// v the row (y) displacement, in pixels of the full-resolution image.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/flow/pyramid.hpp"
#include "rmorph/param/image.hpp"

namespace rmorph::flow {

/// A dense flow field on I₁'s grid, row-major (index y·width + x).
struct FlowField {
  int width = 0;
  int height = 0;
  std::vector<float> u;  ///< height·width column displacements, pixels
  std::vector<float> v;  ///< height·width row displacements (rows grow downwards), pixels
  /// height·width flags: 1 where the flow rests on data — p covered in I₁, p + v(p) covered in I₂ (all four
  /// bilinear taps) and the finest level's window held at least `min_valid_weight` of overlap; 0 where it
  /// was propagated from neighbours or leads outside I₂'s data.
  std::vector<std::uint8_t> valid;
  /// height·width values in [0, 1): how well the data pins the flow down at the finest level, λ_min / (λ_min
  /// + λ) with λ_min the smaller eigenvalue of the window's normalised structure tensor and λ the
  /// regularisation (0 where `valid` is 0; near 0 on flat or one-dimensional texture).
  std::vector<float> confidence;

  /// A width × height zero flow, all invalid.
  static FlowField zeros(int width, int height);
  [[nodiscard]] std::size_t pixels() const {
    return static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  }
};

struct FlowOptions {
  /// Pyramid levels including full resolution; 0 (default) = as many as keep the coarsest side ≥
  /// `min_level_size`. Larger values are clamped to that count for min side 2.
  int levels = 0;
  int min_level_size = 16;  ///< coarsest side for levels = 0 (default 16 px); ≥ 2
  int iterations = 2;       ///< warp + solve iterations at every level (default 2); ≥ 1
  /// Standard deviation of the Gaussian least-squares window, in pixels of each level (default 4; in
  /// [0.5, 64]; a recursive Gaussian, so its cost does not grow with σ). Larger is smoother and more
  /// robust, smaller follows finer deformation.
  double window_sigma = 4.0;
  /// w_c of eq. 3, one per channel, each finite and ≥ 0, not all 0; empty (default) = 1 for every channel.
  /// Channels carry their own units (r in the scan's unit, colours in [0, 1]): the weights make them
  /// commensurate.
  std::vector<double> channel_weights;
  /// Tikhonov term of each 2×2 solve, relative to the level's mean structure-tensor eigenvalue (½ trace)
  /// over the overlap (default 1e-3); ≥ 0. It keeps flat and one-dimensional texture from amplifying
  /// noise: there the update tends to 0 along the unconstrained direction.
  double regularization = 1e-3;
  /// A pixel is solved for when the overlap holds at least this fraction of its window's weight (default
  /// 0.2, below the 0.25 an image corner keeps; in [0, 1]); the others take the push-pull interpolation
  /// of their neighbours' updates.
  double min_valid_weight = 0.2;
  /// Standard deviation (pixels of each level) of a Gaussian smoothing of the flow after every update;
  /// 0 = none (default 0). It damps the drift of the per-pixel solves along weakly textured directions.
  double smoothing_sigma = 0.0;
  /// Gaussian (default) or Laplacian (band-pass: insensitive to slowly varying offsets between the images,
  /// the paper's "often better to use their gradient").
  PyramidKind pyramid = PyramidKind::kGaussian;
};

/// What one pyramid level did (the correspond command's report). Energies are eq. 3 at this level's
/// resolution, Σ_c w_c (I₂,c(p + v) − I₁,c(p))² averaged over the overlap pixels of that moment.
struct LevelReport {
  int level = 0;  ///< 0 = full resolution
  int width = 0;
  int height = 0;
  int iterations = 0;
  double energy_before = 0.0;  ///< with the flow this level started from
  double energy_after = 0.0;   ///< with the flow it ends with
  /// Overlap pixels after the level / pixels covered in I₁ at this level, in [0, 1].
  double valid_fraction = 0.0;
  double solved_fraction = 0.0;  ///< pixels solved from data at the last iteration / all pixels of the level
};

struct FlowReport {
  std::vector<LevelReport> levels;  ///< coarsest first, as processed
};

/// Reusable solver: keeps the pyramids and working buffers of the last image size, so repeated calls at
/// one size allocate nothing once warmed up (the learning loop flows every example at every iteration).
/// Not thread-safe; one solver per thread.
class FlowSolver {
 public:
  explicit FlowSolver(FlowOptions options = {});
  ~FlowSolver();
  FlowSolver(FlowSolver&&) noexcept;
  FlowSolver& operator=(FlowSolver&&) noexcept;

  [[nodiscard]] const FlowOptions& options() const;
  void set_options(FlowOptions options);

  /// Flow from I₁ = `image1` to I₂ = `image2` (the paper's eq. 3 minimised over the overlap, sec. 2.2),
  /// written to `*out` (resized to image1's size). `initial` (may be null; may alias `out`) is a starting
  /// flow of the same size: the pyramid refines it, keeping its fine detail. `report` (may be null) gets
  /// one entry per level. Reports phase "flow" to `progress` and checks `cancel` between levels (returns
  /// kCancelled and leaves `*out` untouched).
  /// Errors (kInvalidArgument): images of different sizes or channel counts, an empty image or one with
  /// a side below 2, data or mask sizes that do not match, options out of range, channel_weights of the
  /// wrong length, an initial flow of another size; (kInvalidData): a NaN or infinite value at a covered
  /// pixel of either image or in the initial flow, naming the image, channel and pixel.
  Status compute(const param::Image& image1, const param::Image& image2, const FlowField* initial,
                 FlowField* out, FlowReport* report = nullptr, ProgressSink* progress = nullptr,
                 const CancelToken* cancel = nullptr);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// One-off flow (a fresh FlowSolver); see FlowSolver::compute for the contract.
StatusOr<FlowField> compute_flow(const param::Image& image1, const param::Image& image2,
                                 const FlowOptions& options = {}, const FlowField* initial = nullptr,
                                 FlowReport* report = nullptr, ProgressSink* progress = nullptr,
                                 const CancelToken* cancel = nullptr);

/// Checks options alone (the ranges documented on FlowOptions); `channels` is the image channel count
/// the weights must match. Errors: kInvalidArgument naming the field.
Status check_options(const FlowOptions& options, int channels);

}  // namespace rmorph::flow
