// Correspondence error of a mesh warped into reference topology against the ground truth of `rmorph
// synth`: the distance between each vertex the warp claims valid and where that reference vertex truly is.
#pragma once

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::eval {

struct CorrespondenceError {
  double mean = 0.0, median = 0.0, p95 = 0.0, max = 0.0;  ///< over claimed vertices, in the meshes' unit
  double claimed_fraction = 0.0;  ///< claimed (valid) vertices / all reference vertices, in [0, 1]
  Eigen::Index claimed = 0;       ///< number of vertices the warp claims valid
  Eigen::Index total = 0;         ///< reference vertices n
};

/// `warped`: n vertices in reference topology (its `valid` mask says which it claims; no mask = all);
/// `truth`: 3×n true positions in the same frame and unit (e.g. the synth sidecar's complete face, after
/// the sidecar's transform when `warped` is in the scan frame). Statistics are NaN when nothing is
/// claimed. Errors: kInvalidArgument when the sizes differ or a claimed vertex or truth is not finite.
StatusOr<CorrespondenceError> correspondence_error(const mesh::Mesh& warped, const Matrix3Xf& truth);

}  // namespace rmorph::eval
