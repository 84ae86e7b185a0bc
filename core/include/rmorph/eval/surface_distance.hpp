// Point-to-surface distances between meshes: exact closest points on triangles, found through a uniform
// spatial grid of the target's triangles.
#pragma once

#include <cstdint>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::eval {

/// The closest point of a surface to a query.
struct ClosestPoint {
  double distance = 0.0;        ///< Euclidean, in the mesh's unit
  Eigen::Index triangle = -1;   ///< index into the mesh's triangles
  Vector3d barycentric = Vector3d::Zero();
  Vector3d point = Vector3d::Zero();
};

/// A reusable index of a mesh's triangles (those whose three vertices are observed) for closest-point
/// queries. Build once, query many times; queries are const but not thread-safe (a visit stamp).
class SurfaceIndex {
 public:
  /// Errors: kInvalidArgument when the mesh has no triangle with three observed, finite vertices.
  static StatusOr<SurfaceIndex> build(const mesh::Mesh& mesh);
  /// The exact closest surface point to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
  [[nodiscard]] ClosestPoint closest(const Vector3d& p) const;

 private:
  SurfaceIndex() = default;
  Matrix3Xf positions_;
  std::vector<Eigen::Vector3i> tris_;
  std::vector<std::int32_t> source_;  // original triangle index
  Vector3d lo_ = Vector3d::Zero();
  double cell_ = 1.0;
  int nx_ = 1, ny_ = 1, nz_ = 1;
  std::vector<int> start_;
  std::vector<std::int32_t> items_;
  mutable std::vector<std::uint32_t> stamp_;
  mutable std::uint32_t query_ = 0;
};

/// Closest point of triangle (a, b, c) to p; `bary` receives its barycentric coordinates.
Vector3d closest_point_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c,
                                   Vector3d* bary = nullptr);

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
