// Bringing a scan into the reference (model) frame without landmarks — step 1 of the paper's algorithm
// (sec. 4): a unit guess from the scan's size, centroids, principal axes, a documented set of starting
// orientations, each refined by trimmed (Chetverikov et al., "The trimmed iterative closest point
// algorithm", ICPR 2002) point-to-plane ICP (Chen & Medioni 1992) with the scale estimated, and the best
// start kept by its trimmed residual. Landmarks, when a user has them, replace the starts (Umeyama).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "rmorph/align/similarity.hpp"
#include "rmorph/common/eigen.hpp"
#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/mesh/surface_index.hpp"

namespace rmorph::align {

/// How `guess_unit` decides.
struct UnitOptions {
  /// Expected size of a head or face, metres (default 0.2).
  double expected_size_m = 0.2;
  /// The caller's answer: units per metre (1000 for millimetres, ...). When set it is returned as is
  /// (the `--unit` override of the CLI). Must be > 0 and finite.
  std::optional<double> units_per_metre;
  /// Consider inches (39.37 units per metre) besides m, cm and mm (default true).
  bool allow_inch = true;
};

struct UnitGuess {
  double units_per_metre = 1.0;  ///< 1 (m), 39.37007874 (inch), 100 (cm) or 1000 (mm), or the override
  std::string unit = "m";        ///< "m", "inch", "cm", "mm", or "given" for an override
  double size = 0.0;             ///< the measured size in the mesh's units (see `guess_unit`)
};

/// Units per metre of a scan from its size. Size = the largest extent of the observed vertices along
/// their principal axes, between the 0.5 % and 99.5 % quantiles (rotation-invariant; stray points and
/// spikes do not count). Rule: the unit u ∈ {m, inch, cm, mm} whose size in metres, size / u, is nearest
/// to `expected_size_m` in log distance |ln(size / u) − ln(expected)|. With the default 0.2 m that is:
/// mm above 63.2 units, cm from 12.5 to 63.2, inch from 1.25 to 12.5, m below 1.25 (without inches: cm
/// from 4.47 to 63.2, m below 4.47). A partial face still reads right (its largest extent stays within
/// a factor 1.6 of 0.2 m) except between cm and inch, which differ by only 2.54: override when known.
/// Errors (kInvalidArgument): an override or expected size that is not > 0, fewer than 3 observed finite
/// vertices, or a size of 0.
StatusOr<UnitGuess> guess_unit(const mesh::Mesh& mesh, const UnitOptions& options = {});

/// Trimmed point-to-plane ICP with a similarity (scan → reference).
struct IcpOptions {
  int max_iterations = 50;       ///< iterations of the final refinement (default 50)
  double trim_fraction = 0.8;    ///< fraction of the sampled scan points kept per iteration, the nearest (default 0.8), (0, 1]
  /// Stop when an iteration moves the sampled points by less than this RMS, as a fraction of the
  /// reference's bounding-box diagonal (default 5e-5: 15 µm on a 0.3 m face, well below scanner noise).
  double tolerance = 5e-5;
  /// Scan vertices sampled, evenly over the vertex list (default 1500), >= 10; the fit refines the pose
  /// anyway. The final refinements cost in proportion (README, "On real scans").
  int max_points = 1500;
  bool estimate_scale = true;    ///< similarity (default) or rigid
  /// The scale stays within [s₀ / f, s₀ · f] of the starting scale s₀ (default f = 1.6): without a bound a
  /// shrinking scan would trade overlap for a small residual.
  double max_scale_change = 1.6;
  /// Pairs farther apart than this are not used, as a fraction of the reference's bounding-box diagonal
  /// (default 0.15); in the trimmed residual they count at this distance.
  double max_distance = 0.15;
  /// Weight of the point-to-point term beside point-to-plane (default 0.01): it keeps the tangential
  /// directions determined on flat or cylindrical parts. Larger values slow convergence (the point-to-
  /// point term converges linearly) and bias the result towards the closest points.
  double point_weight = 0.01;
  /// From an iteration's second step on, closest points are only searched within this multiple of the
  /// previous step's trim distance (the distance of the last kept pair), clamped to
  /// [min_gate, max_distance] (default 3; 0 searches max_distance every step). Far points cost a long
  /// search and are trimmed anyway; near convergence this makes a step several times cheaper.
  double adaptive_gate = 3.0;
  /// Lower bound of the adaptive gate, fraction of the reference's diagonal (default 0.01: 3 mm on a 0.3 m
  /// face, over ten times scanner noise).
  double min_gate = 0.01;
  /// From a step's second on, closest points are searched first within this multiple of the previous
  /// step's trim distance, and within the gate only if fewer than the trimmed count were found there
  /// (default 1.25; 0: the gate at once). It changes no result, only the cost: a point beyond the first
  /// radius is rejected early instead of searched for across the gate.
  double first_radius = 1.25;
};

/// Corresponding landmark points, when a user has them: 3×k each, k >= 3, same order.
struct Landmarks {
  Eigen::Matrix3Xd scan;       ///< in the scan's frame and unit
  Eigen::Matrix3Xd reference;  ///< in the reference's frame and unit
  VectorXd weights;            ///< k weights >= 0, or empty (all 1)
};

struct AlignOptions {
  UnitOptions scan_unit;       ///< the scan's unit (guessed by default)
  UnitOptions reference_unit;  ///< the reference's unit (guessed by default; a model records its unit)
  IcpOptions icp;
  /// ICP iterations given to every start before the best one is refined with icp.max_iterations
  /// (default 12).
  int coarse_iterations = 12;
  /// Successive halving of the starts: every start first gets screen_iterations (default 6, at most
  /// coarse_iterations); only the `survivors` with the smallest trimmed RMS (default 3) go on to
  /// coarse_iterations. A start that is wrong by 90° or 180° is far behind after a few steps.
  int screen_iterations = 6;
  int survivors = 3;
  /// A first round of that screening: with more than prescreen_keep starts (default 8), every start
  /// gets prescreen_iterations (default 2; 0 = one round) and only the prescreen_keep best (at least
  /// `survivors`) go on to screen_iterations, continued from where they stopped. The 28 whole-scan starts
  /// and up to 192 region starts of a head-and-shoulders scan cost about half as many closest-point
  /// queries.
  int prescreen_iterations = 2;
  int prescreen_keep = 8;
  /// Worker threads for the screening of the starts and for the closest-point queries of each ICP step
  /// after it (the survivors' and the final refinements; default 0: the machine's cores; always 1 under
  /// Emscripten). The result is the same for any count. Callers that already run alignments in
  /// parallel (the learning loop) pass 1.
  int threads = 0;
  /// Scan points used in the coarse iterations, a subset of the icp.max_points samples (default 500):
  /// enough to rank the starts. Fewer are 10-15 % faster on real scans but less robust: at 250 the top
  /// third of a face (tests/web/warnings.test.mjs) went so wrong that fewer than 10 model vertices
  /// matched, and at 250 points with 4 screening iterations a half-missing scan of the fit tests settled
  /// 178° off.
  int coarse_points = 500;
  /// Overlap counts the sampled scan points within this distance of the reference after alignment, as a
  /// fraction of the reference's bounding-box diagonal (default 0.02: 6 mm on a 0.3 m face).
  double overlap_distance = 0.02;
  /// When set, the landmarks' Umeyama similarity is the only start (refined by ICP unless
  /// refine_landmarks is false).
  std::optional<Landmarks> landmarks;
  bool refine_landmarks = true;
  /// Region search, for scans much larger than the reference (head and shoulders, a backdrop): when the
  /// scan's size (UnitGuess::size, in reference units at the unit scale) exceeds region_size_ratio × the
  /// reference's (default 1.4; 0 = never), the starts are also tried on regions of the scan — balls of
  /// half the reference's bounding-box diagonal around up to max_regions centres (default 24) spread by
  /// farthest-point sampling at region_spacing × that radius (default 0.5) — each with the eight starts
  /// of its own centroid and axes, screened on region_coarse_points of its samples (default 60) and
  /// ranked by how well the scan covers the reference, reference → scan, so that scan parts the face lacks
  /// do not count: the truncated chamfer distance, mean over reference vertices (500 to rank, 1,500 to
  /// decide) of min(d, od)² / od², d the distance to the nearest scan point, od = overlap_distance (0 for
  /// a perfect cover, 1 for none). The best region wins over the whole-scan alignment when its value is
  /// lower by more than region_margin (default 0.05).
  double region_size_ratio = 1.4;
  int max_regions = 24;
  double region_spacing = 0.5;
  int region_coarse_points = 60;
  double region_margin = 0.05;
  /// Scale search, for scans in no standard unit or one the size rule misreads (photogrammetry, a
  /// unitless bust, a head and shoulders): when the scan's unit is not given and the unit guess's
  /// alignment leaves more than scale_search_cover of the reference uncovered (the truncated chamfer
  /// distance above; default 0.6, so that a partial face, which covers half the reference, does not
  /// trigger it; 0 = never) or ends with its scale at the search's bound, the search is run again with the scan scaled to the
  /// reference's size and to scale_search_ratio times it (default 2.5: a head and shoulders, which the
  /// region search then takes apart), skipping scales within a factor sqrt(icp.max_scale_change) of one
  /// tried. The best cover wins; it beats the unit guess only by more than region_margin.
  double scale_search_cover = 0.6;
  double scale_search_ratio = 2.5;
  /// ... but not when the unit guess's scale ended inside its bound, the scan at that scale is at least
  /// 1 / scale_search_ratio of the reference's size, and at least scale_search_overlap (default 0.95;
  /// above 1 = never skip) of the scan's samples lie within overlap_distance of the reference:
  /// the whole scan then lies on the face at that scale, and it covers little of the reference because it
  /// is a small part of a face (the 80-120 mm face crops of the real scans matched 32-56 % of the default
  /// model), not because of its scale. A scan in the wrong unit ends at the bound (seen: Demosthenes, 2.7 units tall, read as inches,
  /// lay whole on the face at the bound), mostly off the reference, or small (seen: a 120 mm face crop in
  /// no unit read as inches lay whole on the face inside its bound at 0.12 of the face's size).
  double scale_search_overlap = 0.95;
};

/// Result of `Aligner::align`.
struct AlignReport {
  Similarity transform;        ///< scan → reference frame and unit: x_ref = s R x_scan + t
  double rms = 0.0;            ///< trimmed RMS distance of the sampled scan points to the reference, reference units
  double overlap = 0.0;        ///< fraction of sampled scan points within overlap_distance of the reference
  int iterations = 0;          ///< ICP iterations of the winning start (coarse and final)
  bool converged = false;      ///< the final refinement met the tolerance before max_iterations
  int start = -1;              ///< index of the winning start in start_names
  std::vector<std::string> start_names;  ///< the starts tried, in order
  std::vector<double> start_rms;         ///< their trimmed RMS after the screening iterations
  std::vector<int> survivors;            ///< indices of the starts that went on to coarse_iterations
  UnitGuess scan_unit;
  UnitGuess reference_unit;
  /// Where the starting scale came from: "unit guess", "given unit", "size x1" (the scan as large as the
  /// reference) or "size x2.5" (see AlignOptions::scale_search_cover). transform.scale is the scale found.
  std::string scale_source;
  /// The centre of the scale bound the result was found in (reference units per scan unit): that
  /// hypothesis's starting scale, or the scale it was continued from when it ended at its bound; the scale
  /// stayed within [start_scale / f, start_scale · f], f = icp.max_scale_change.
  double start_scale = 1.0;
  /// The winning hypothesis' own starting scale (reference units per scan unit) before any recentring:
  /// what scale_source names (the unit's scale, or the size rule's).
  double hypothesis_scale = 1.0;
  /// The winning hypothesis is a size rule ("size x1", "size x2.5"), not a unit: a weak prior on the
  /// scale (a face crop is smaller than the reference, a bust larger), so the scale found from it
  /// (transform.scale) is the one a later drift is measured from (fit's warnings).
  bool scale_from_size = false;
  int hypotheses = 1;  ///< scale hypotheses searched: 1 (the unit's only) or more (AlignOptions::scale_search_cover)
  double max_scale_change = 1.6;  ///< that f
  /// The truncated chamfer distance reference → scan of the result (0: the scan covers every reference
  /// vertex closely, 1: none within overlap_distance); 1 − uncovered is the reference's weighted cover.
  double uncovered = 1.0;
};

/// One ICP run's outcome.
struct IcpResult {
  Similarity transform;
  double rms = 0.0;      ///< trimmed RMS distance (reference units)
  int iterations = 0;
  bool converged = false;
  double gate = 0.0;     ///< the search distance the next step would use (reference units)
};

/// The reference side of alignment, built once and reused for many scans: the closest-point index, the
/// vertex normals, centroid and principal axes of the reference. Queries are const but not thread-safe
/// (the surface index keeps a visit stamp); use one Aligner per thread.
class Aligner {
 public:
  /// Errors: kInvalidArgument for a reference without a triangle of three observed finite vertices, for
  /// options out of range (trim_fraction ∉ (0, 1], max_points or coarse_points < 10, iterations < 0,
  /// max_scale_change < 1,
  /// max_distance, tolerance or overlap_distance not > 0) or a bad unit override.
  static StatusOr<Aligner> create(const mesh::Mesh& reference, const AlignOptions& options = {});

  /// Aligns `scan` to the reference. Starts, in this order (S = unit scale s₀ = u_ref / u_scan, centroids
  /// matched): the 24 rotations that map the axes onto themselves — "identity" (the scan's own axes, most
  /// scanners give +Y up), "yaw 90", "yaw 180", "yaw 270" (rotations about +Y), then "up +Z yaw 0" … "up -Y
  /// yaw 270" (a scan lying Z-up, facing ±X, …) — and "pca", "pca flip xy", "pca flip xz", "pca flip yz"
  /// (the scan's principal axes onto the reference's, with the four sign patterns of det +1). When the
  /// unit scale leaves the reference poorly covered, other scales are tried (AlignOptions::
  /// scale_search_cover; AlignReport::scale_source says which won). Every start gets
  /// screen_iterations of ICP on coarse_points of the samples, the `survivors` best continue to
  /// coarse_iterations, and the one with the smallest trimmed RMS is refined on all samples. A scan much
  /// larger than the reference (AlignOptions::region_size_ratio) also gets the region search, whose starts
  /// are named "region k identity" … "region k pca flip yz"; its winner is refined twice more on the
  /// samples it places within the reference's ball, and replaces the whole-scan result when it covers the
  /// reference better (rms and iterations are then that refinement's). With landmarks, the one
  /// start "landmarks". Progress phase "align"; cancel between iterations. Errors: kInvalidArgument for a
  /// scan with fewer than 10 observed finite vertices or bad landmarks (see `umeyama`), kCancelled.
  StatusOr<AlignReport> align(const mesh::Mesh& scan, ProgressSink* progress = nullptr,
                              const CancelToken* cancel = nullptr) const;
  /// The same with other options for this one scan (e.g. its landmarks); the reference's unit stays the
  /// one create() settled (options.reference_unit is not read). Errors as create's for bad options.
  StatusOr<AlignReport> align(const mesh::Mesh& scan, const AlignOptions& options, ProgressSink* progress = nullptr,
                              const CancelToken* cancel = nullptr) const;

  /// Trimmed point-to-plane ICP of the points (3×m, scan frame) from `start` for at most `iterations`
  /// steps with the scale kept within [lo, hi] (see IcpOptions). `gate` is the first step's search
  /// distance (reference units; 0: max_distance), e.g. a previous run's IcpResult::gate when continuing
  /// it. Errors: kCancelled.
  StatusOr<IcpResult> refine(const Eigen::Matrix3Xd& points, const Similarity& start, int iterations,
                             double scale_lo, double scale_hi, const CancelToken* cancel = nullptr,
                             double gate = 0.0) const;

  /// The trimmed RMS distance (reference units) of the points under `transform` (pairs beyond
  /// max_distance counted at max_distance). `radius` (reference units; 0: max_distance) is where the
  /// search looks first: it changes the cost, not the result (the same bits).
  [[nodiscard]] double trimmed_rms(const Eigen::Matrix3Xd& points, const Similarity& transform,
                                   double radius = 0.0) const;

  [[nodiscard]] double reference_diagonal() const { return diagonal_; }
  [[nodiscard]] const AlignOptions& options() const { return options_; }

 private:
  /// `threads`: workers for each step's closest-point queries (1 inside the screening's own parallel
  /// loop); the pairs are kept in sample order, so the result does not depend on it.
  StatusOr<IcpResult> refine(const IcpOptions& icp, const Eigen::Matrix3Xd& points, const Similarity& start,
                             int iterations, double scale_lo, double scale_hi, const CancelToken* cancel,
                             double gate, int threads = 1) const;
  [[nodiscard]] double trimmed_rms(const IcpOptions& icp, const Eigen::Matrix3Xd& points,
                                   const Similarity& transform, double radius = 0.0) const;
  Aligner() = default;
  AlignOptions options_;
  mesh::Mesh reference_;
  std::optional<mesh::SurfaceIndex> index_;
  Matrix3Xf normals_;           // reference vertex normals
  Matrix3Xf face_normals_;
  Vector3d centroid_ = Vector3d::Zero();
  Eigen::Matrix3d axes_ = Eigen::Matrix3d::Identity();  // principal axes as columns, decreasing variance
  double diagonal_ = 1.0;
  Eigen::Matrix3Xd reference_points_;  // observed reference vertices (the region search's chamfer measure)
  UnitGuess unit_;
};

/// One-off: `Aligner::create(reference, options)` then `align(scan)`.
StatusOr<AlignReport> align_to_reference(const mesh::Mesh& scan, const mesh::Mesh& reference,
                                         const AlignOptions& options = {}, ProgressSink* progress = nullptr,
                                         const CancelToken* cancel = nullptr);

}  // namespace rmorph::align
