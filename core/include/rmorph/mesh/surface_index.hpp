// Closest points on a triangle mesh: exact point-to-triangle distance (Ericson, Real-Time Collision
// Detection, 2005, sec. 5.1.5) accelerated by a bounding-volume hierarchy of four-way nodes (axis-aligned
// boxes from median splits; every triangle is a child of its own, so a child's box test is the triangle's
// cheap rejection), searched nearest child first with the best distance found so far as the bound.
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
/// queries. Build once, query many times; queries are const, keep no state and are safe to run
/// concurrently. Memory per triangle: its corners as floats (36 bytes) and its index in the mesh (4), and
/// one node (112 bytes) per two to three triangles.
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
  /// A four-way node: the boxes [lo, hi] of its children, structure of arrays (lo[axis][child]), and the
  /// children: child >= 0 a node index, child < 0 the triangle ~child (index into corners_ / source_).
  /// An empty slot has lo = +inf, hi = −inf: its box is infinitely far.
  struct Node {
    float lo[3][4], hi[3][4];
    std::int32_t child[4];
  };
  std::vector<Node> nodes_;             // nodes_[0] is the root
  std::vector<float> corners_;          // 9 per triangle, in the hierarchy's order: a, b, c (x, y, z each)
  std::vector<std::int32_t> source_;    // the mesh's triangle index of each
  /// Takes triangle t (index into source_) as `best` when it is strictly nearer to p than sqrt(best2).
  void test_triangle(const Vector3d& p, std::int32_t t, double& best2, ClosestPoint& best) const;
};

/// Closest point of triangle (a, b, c) to p; `bary` receives its barycentric coordinates.
Vector3d closest_point_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c,
                                   Vector3d* bary = nullptr);

}  // namespace rmorph::mesh
