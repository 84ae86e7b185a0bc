// Point-to-surface distance statistics between meshes (closest points through mesh::SurfaceIndex).
#pragma once

#include <cstdint>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/mesh/surface_index.hpp"

namespace rmorph::eval {

/// Summary of a set of distances.
struct DistanceStats {
  double mean = 0.0, median = 0.0, p95 = 0.0, max = 0.0, rms = 0.0;
  Eigen::Index count = 0;
};
/// Stats of `values` (NaN fields when empty). Percentiles by linear interpolation between order statistics.
DistanceStats summarize(std::vector<double> values);

/// Distances (one per column of `points`, 3×m, in the mesh's unit) to the surface of `mesh`.
/// Errors: as SurfaceIndex::build; kInvalidArgument for a non-finite point.
StatusOr<VectorXd> point_to_surface(const Matrix3Xf& points, const mesh::Mesh& mesh);

/// One-sided distance from the observed vertices of `from` to the surface of `to`.
StatusOr<DistanceStats> surface_distance(const mesh::Mesh& from, const mesh::Mesh& to);

}  // namespace rmorph::eval
