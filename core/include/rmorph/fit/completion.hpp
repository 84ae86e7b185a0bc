// Completing a scan (the paper's sec. 5, "for display"): the original data where it exists, the model's
// approximation where it does not, blended across the border so that no seam shows.
//
// The blend never moves an observed vertex. The difference δ = data − approximation, known on the
// observed vertices, is carried into the missing region — first by nearest observed vertex along the
// mesh (Dijkstra on edge lengths), then smoothed by Jacobi sweeps of the graph Laplacian with the observed
// values held fixed — and faded to 0 by a smoothstep over `blend_width` of geodesic distance. A missing
// vertex at distance d from the data becomes approximation + (1 − smoothstep(d / width))·δ; far from the
// data it is the approximation itself. Colours are treated the same way.
#pragma once

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::fit {

struct CompletionOptions {
  /// Width of the fade (model unit, geodesic along the mesh); ≤ 0 (default) means 5 % of the
  /// approximation's bounding-box diagonal (about 1 cm on a head).
  double blend_width = 0.0;
  int smoothing_sweeps = 30;  ///< Jacobi sweeps of the carried difference (default 30)
};

struct Completion {
  mesh::Mesh mesh;   ///< every vertex valid; positions/colours as described above
  MaskX observed;    ///< provenance: 1 = original data, 0 = completed from the approximation
  VectorXf distance; ///< geodesic distance from the observed region (0 on it; +inf where unreachable)
};

/// `data`: the scan in model topology with its `valid` mask (FitResult::warped); `approximation`: the
/// same topology, every vertex valid (FitResult::approximation or a reconstruction). Errors
/// (kInvalidArgument): different vertex counts, no observed vertex, no triangles.
StatusOr<Completion> complete(const mesh::Mesh& data, const mesh::Mesh& approximation,
                              const CompletionOptions& options = {});

}  // namespace rmorph::fit
