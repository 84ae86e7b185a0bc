// Closest points on a triangle mesh: exact point-to-triangle distance (Ericson, Real-Time Collision
// Detection, 2005, sec. 5.1.5) accelerated by a uniform grid of the triangles (cells of two mean edge
// lengths) for queries near the surface, and a bounding-volume hierarchy (axis-aligned boxes, median
// splits, nearest child first) for queries farther than the grid's first shells, whose shell search would
// visit (2k+1)³ mostly empty cells.
// Used by alignment (ICP), fitting (point-to-surface residuals) and evaluation.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::mesh {

/// The closest point of a surface to a query.
struct ClosestPoint {
  double distance = 0.0;        ///< Euclidean, in the mesh's unit
  Eigen::Index triangle = -1;   ///< index into the mesh's triangles
  Vector3d barycentric = Vector3d::Zero();
  Vector3d point = Vector3d::Zero();
};

/// A reusable index of a mesh's triangles (those whose three vertices are observed) for closest-point
/// queries. Build once, query many times; queries are const and safe to run concurrently (the visit
/// stamps that keep a query from testing a triangle twice are per thread).
class SurfaceIndex {
 public:
  /// Errors: kInvalidArgument when the mesh has no triangle with three observed, finite vertices.
  static StatusOr<SurfaceIndex> build(const Mesh& mesh);
  /// The exact closest surface point to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
  /// With `max_distance` (same unit) the search stops once nothing nearer can exist; a query with no
  /// surface within it returns triangle −1 and distance +inf (the cheap rejection ICP and fitting need).
  [[nodiscard]] ClosestPoint closest(const Vector3d& p,
                                     double max_distance = std::numeric_limits<double>::infinity()) const;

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
  /// BVH node: box [lo, hi]; count > 0: a leaf of bvh_tris_[first, first + count); count == 0: children
  /// at first and first + 1.
  struct Node {
    float lo[3], hi[3];
    std::int32_t first, count;
  };
  std::vector<Node> nodes_;
  std::vector<std::int32_t> bvh_tris_;  // indices into tris_
  void build_bvh();
  /// Refines (best2, best) with the BVH: only triangles strictly nearer than sqrt(best2) are taken.
  void bvh_closest(const Vector3d& p, double& best2, ClosestPoint& best) const;
  /// Takes triangle t (index into tris_) as `best` when it is strictly nearer to p than sqrt(best2).
  void test_triangle(const Vector3d& p, std::int32_t t, double& best2, ClosestPoint& best) const;
  std::uint64_t id_ = 0;  // unique per build (copies share it): the key of the per-thread visit stamps
};

/// Closest point of triangle (a, b, c) to p; `bary` receives its barycentric coordinates.
Vector3d closest_point_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c,
                                   Vector3d* bary = nullptr);

}  // namespace rmorph::mesh
