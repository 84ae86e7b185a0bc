// Shape-only refinement after the model fit: a non-rigid registration of the fitted approximation to the
// scan on their overlap, for what lies outside the model's span and for scans without useful texture
// (the flow of core/flow needs texture; a geometry-only scan gives it none). It is non-rigid ICP with the
// stiffness annealed (Amberg, Romdhani & Vetter, "Optimal step nonrigid ICP algorithms for surface
// registration", CVPR 2007; the registration LSFM uses), in its displacement-field form: the unknowns
// are one displacement d_i per approximation vertex v_i (D: 3 × n, the meshes' unit), and each iteration,
// with the closest scan points c_i fixed, minimises
//
//   E(d) = Σ_i w_i e_iᵀ B_i e_i  +  α Σ_{(i,j) ∈ edges} ‖d_i − d_j‖²  +  μ Σ_i ‖d_i‖²,
//   e_i = v_i + d_i − c_i,   B_i = (1 − λ) I + λ n_i n_iᵀ,
//
// where w_i is 1 for a vertex matched on the scan (within the gate, normals within the angle, the closest
// point not on the scan's boundary: mesh::ScanMatcher) and 0 otherwise, n_i the scan's normal at c_i, λ
// the point-to-plane share of the data term (default 0.9), α the stiffness (a membrane on the
// displacement, so a rigid shift costs nothing) and μ = 1e-6 α a tie that keeps unmatched parts
// well-posed. Mostly point-to-plane because a closest point says little about where along the surface a
// vertex belongs: on a flat or evenly curved part, point-to-point pins each vertex where it happens to be,
// and a feature that moved (a nose further left than the model put it) drags against that; point-to-plane
// leaves the tangential motion to the membrane, which carries the feature's pull to its neighbours.
// Setting ∂E/∂d = 0 gives the sparse SPD system (WB + αL + μI) D = WB (C − V), L the mesh's graph
// Laplacian, coupled only within each vertex's 3 × 3 block, solved by conjugate gradients with that
// block as the preconditioner, warm-started from the previous D. Stiffness is given as a smoothing
// length ℓ: α = (ℓ / h̄)², h̄ the approximation's mean edge length, since the field's response to one
// vertex's pull decays over about √α edges; ℓ is annealed from large (the whole face moves together) to
// small (local detail).
//
// The output keeps the overlap-only rule: a vertex is in the correspondence only when its final position
// matches the scan (the same tests, the last stage's gate); where the scan has no data it stays missing.
// The approximation's `valid` mask, when it has one, names the vertices the scan may pull (fit::correspond
// passes the fit's overlap): the others have no data term, follow the membrane and stay missing.
#pragma once

#include <string>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::fit {

struct RefineOptions {
  /// The annealed stiffness as smoothing lengths ℓ, millimetres, one stage each, coarse to fine
  /// (default 40, 20, 10, 5, 2.5).
  std::vector<double> smoothing_mm = {40.0, 20.0, 10.0, 5.0, 2.5};
  int iterations = 3;                 ///< ICP iterations per stage: closest points, then one solve (default 3)
  /// Matches farther than the gate are refused. It shrinks with the stiffness, geometrically from
  /// gate_mm at the first stage (default 10 mm) to gate_last_mm at the last (default 2 mm), which also
  /// decides the final correspondence. Not a robust scale of the distances: where most of the face
  /// already lies on the scan, that scale is the noise, and it would refuse the very vertices (a nose
  /// the model cannot reach) that the refinement is for.
  double gate_mm = 10.0;
  double gate_last_mm = 2.0;
  double max_normal_angle_deg = 45.0; ///< approximation and scan normals further apart do not match (default 45°)
  double point_to_plane = 0.9;        ///< λ: the data term's point-to-plane share, [0, 1] (default 0.9)
  /// The scan's triangles wind clockwise seen from outside (fit::FitResult::scan_inside_out): its
  /// normals are taken reversed.
  bool scan_inside_out = false;
  /// CG iterations per solve at most (default 100), and the relative residual that ends a solve sooner
  /// (default 1e-2). Each solve is warm-started from the last and followed by new closest points, so the
  /// ICP loop finishes what one solve leaves: a tighter residual or a higher cap bought no accuracy on the
  /// benchmarks, only time (README, "Correspondence").
  int cg_max_iterations = 100;
  double cg_tolerance = 1e-2;
  int threads = 0;                    ///< for the closest-point queries and the CG passes; 0 = all cores (1 in wasm)
};

/// Checks ranges; kInvalidArgument naming the option.
Status validate(const RefineOptions& options);

/// One ICP iteration.
struct RefineStepReport {
  int stage = 0;
  int iteration = 0;
  double smoothing_mm = 0;  ///< ℓ of the stage
  double gate_mm = 0;       ///< the gate used
  int matched = 0;          ///< vertices matched, before the solve
  double rms_mm = 0;        ///< RMS match distance before the solve, millimetres
  int cg_iterations = 0;    ///< of the solve
};

struct Refinement {
  /// The approximation deformed onto the scan: v + d, every vertex valid (the same topology and frame;
  /// the approximation's colours).
  mesh::Mesh deformed;
  /// The scan resampled into the approximation's topology: vertex i is the scan's closest point to the
  /// deformed vertex i, with the scan's colour there; `valid` 0 where it does not match or was not to be
  /// pulled.
  mesh::Mesh warped;
  double found_fraction = 0;  ///< valid vertices of `warped` / vertices
  double rms_mm = 0;          ///< RMS distance of the valid vertices to their scan points, millimetres
  std::vector<RefineStepReport> steps;
  double seconds = 0;
};

/// Deforms `approximation` (its `valid` mask, if any: the vertices the scan may pull) onto `scan` (holes
/// allowed). Both are in the same frame and unit, `meters_per_unit` metres. Errors: kInvalidArgument for
/// bad options, an approximation with non-finite positions, no triangles or no vertex to pull, a scan with no drawable triangle (named `scan_name`),
/// or no vertex matching at the first iteration (the fit is probably wrong); kCancelled.
StatusOr<Refinement> refine(const mesh::Mesh& approximation, const mesh::Mesh& scan, double meters_per_unit,
                            const RefineOptions& options = {}, const std::string& scan_name = "scan",
                            ProgressSink* progress = nullptr, const CancelToken* cancel = nullptr);

}  // namespace rmorph::fit
