// Dense correspondence of a scan to a model's reference topology: the paper's steps 4–6 (sec. 4) and
// sec. 2.2. The scan is fitted (step 4, fit.hpp), brought into the model's frame by the fitted pose (the
// rigid part removed, DESIGN.md §6), both the scan and the model's approximation of it are projected to
// cylindrical images (r, R, G, B) in the frame of the model's mean (param), the flow from the scan to the
// approximation is computed on their overlap only (step 5, flow), and every reference vertex p is sent to
// the scan surface point ψ⁻¹(p + v(p)) (step 6). A vertex is marked missing — never invented — when p is
// hidden in the approximation's image (another layer in front), the flow there does not rest on data, or
// p + v(p) falls outside the scan's data.
//
// For scans without useful texture the flow has nothing to follow but depth; kFitRefine instead deforms
// the approximation onto the scan by non-rigid ICP (refine.hpp) and takes closest points from that.
//
// The other methods the issue compares are options of the same function: closest points from the mean
// after the same rigid alignment, the image correspondence of the fit with zero flow, closest points from
// the fitted approximation, and the classic pipeline's flow against the reference (the mean) alone.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/fit/fit.hpp"
#include "rmorph/fit/refine.hpp"
#include "rmorph/flow/flow.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "rmorph/param/cylinder.hpp"

namespace rmorph::fit {

enum class CorrespondMethod {
  kFitFlow,        ///< fit, then flow from the scan to the approximation (the paper's way)
  kFitOnly,        ///< fit, then the closest scan point to every approximation vertex
  kFitRefine,      ///< default: fit, then non-rigid ICP of the approximation onto the scan (refine.hpp), closest points
  kZeroFlow,       ///< fit, then ψ⁻¹(p): the scan point at the approximation vertex's image position
  kClosestMean,    ///< rigid alignment only, then the closest scan point to every vertex of the mean
  kReferenceFlow,  ///< rigid alignment only, then flow from the scan to the mean's image (classic, no model fit)
};

/// "fit+flow", "fit-only", "fit+refine", "zero-flow", "closest-mean", "reference-flow".
const char* method_name(CorrespondMethod method);
/// The method of a method_name() string; false (method unchanged) for any other string.
bool parse_method(const std::string& name, CorrespondMethod& method);

struct CorrespondOptions {
  /// Default fit+refine: the best of the methods measured on the ICT class, its caricatures and the real
  /// scans, and the one that keeps the learning loop learning (README, "Correspondence" and "Learning";
  /// rmorph_bench_correspond). The flow (fit+flow) has not been measured to improve on the fit: it finds
  /// displacements whose eq. 3 data term is lower than the true displacement's, so that term alone does
  /// not single out the truth (the benchmark prints both).
  CorrespondMethod method = CorrespondMethod::kFitRefine;
  FitOptions fit;             ///< the fit (step 4)
  RefineOptions refine;       ///< the refinement of kFitRefine (its scan_inside_out is taken from the fit)
  param::FrameOptions frame;  ///< the image frame, fixed by the model's mean (default 256 × 256)
  flow::FlowOptions flow;     ///< channel weights: empty (default) = `color_weight` below
  /// Weight of a colour channel against r (default 1): a colour difference of 0.05 counts as much as an r
  /// difference of 1 mm × color_weight. Used when flow.channel_weights is empty.
  double color_weight = 1.0;
  /// A vertex hidden behind another layer of the approximation at its own image position (its r more than
  /// this below the image's r there, millimetres; default 2) is marked missing.
  double occlusion_mm = 2.0;
  /// A texture on the model's triangles for the approximation's cylindrical image (the flow methods),
  /// or null (default): the model's vertex colours. The learning loop's first step, whose model is the
  /// reference scan itself, passes the reference's own texture (issue 18 item 1). Must match the
  /// model's triangle count.
  std::shared_ptr<const mesh::SurfaceTexture> approximation_texture;
};

/// The flow's channel weights w_c of eq. 3 for the (r, R, G, B) images of a model whose unit is
/// `meters_per_unit` metres: options.flow.channel_weights when given, else r at 1 / (1 mm)² and each
/// colour at color_weight² / 0.05².
std::vector<double> flow_channel_weights(const CorrespondOptions& options, double meters_per_unit);

struct Correspondence {
  /// The scan in reference topology, in the model's frame and unit: vertex i is the scan surface point
  /// matched to reference vertex i, with the scan's colour there; `valid` 0 where none was found.
  mesh::Mesh warped;
  Pose pose;                   ///< model → scan similarity (the rigid transform between the frames)
  FitResult fit;               ///< the fit it rests on (pose-only for the alignment-only methods)
  flow::FlowReport flow;       ///< per level, for the flow methods
  double found_fraction = 0;   ///< valid vertices / reference vertices
  double flow_seconds = 0;     ///< time in rasterisation, flow and warping
  std::vector<RefineStepReport> refine;  ///< per ICP iteration, for kFitRefine
  double refine_seconds = 0;   ///< time in the refinement, for kFitRefine
};

/// Puts `scan` (any tessellation, pose and unit; holes allowed) into the model's topology.
/// Errors: those of the fit (bad scan, no overlap) and of the flow; kCancelled.
StatusOr<Correspondence> correspond(const model::MorphableModel& model, const mesh::Mesh& scan,
                                    const CorrespondOptions& options = {}, const std::string& scan_name = "scan",
                                    ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);
/// The same with a model prepared once for many scans (fit::PreparedModel).
StatusOr<Correspondence> correspond(std::shared_ptr<const PreparedModel> prepared, const mesh::Mesh& scan,
                                    const CorrespondOptions& options = {}, const std::string& scan_name = "scan",
                                    ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);

/// A model of one reference mesh alone (no components): what the alignment-only methods, `rmorph
/// correspond --reference` and the learning loop's step 1 start from.
struct ReferenceModel {
  model::MorphableModel model;  ///< the reference's topology, frame, colours (if asked and present) and unit
  /// Reference units per model unit: 1, except for a reference in inches, whose model is in millimetres
  /// (then 1/25.4); model positions = reference positions / this.
  double reference_per_model_unit = 1.0;
};
/// The unit is guessed from the reference's size (align::guess_unit: a head is about 0.2 m), so a
/// reference in mm, cm or m gives a model in that unit; inches become millimetres. Every vertex must be
/// valid (kInvalidArgument names `name` otherwise); the unit guess's errors pass on.
StatusOr<ReferenceModel> reference_model(const mesh::Mesh& reference, bool with_texture = true,
                                         const std::string& name = "the reference");

}  // namespace rmorph::fit
