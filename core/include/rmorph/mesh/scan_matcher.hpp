// Matching points to a scan's surface with the rejections of a registration on the overlap only: the
// closest point (SurfaceIndex), refused when it lies on the scan's boundary (Turk & Levoy 1994: a closest
// point on the rim of a hole or a cut means the query is over missing data), when it is farther than a
// gate, or when the scan's normal there is more than a given angle from the query's normal. Shared by the
// model fit (core/fit/fit) and the non-rigid refinement (core/fit/refine).
#pragma once

#include <cstdint>
#include <optional>
#include <utility>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/mesh/surface_index.hpp"

namespace rmorph::mesh {

/// A match of a query point on the scan.
struct ScanMatch {
  bool ok = false;
  Vector3d point = Vector3d::Zero();   ///< the scan's closest point, scan frame and unit
  Vector3d normal = Vector3d::Zero();  ///< the scan's unit normal there (times the matcher's normal sign)
  Vector3d color = Vector3d::Zero();   ///< the scan's colour there: its texture's, else its vertex colours' (zero without either)
  double distance = 0;                 ///< |query − point|, scan unit
};

/// The scan's surface index, vertex normals and boundary, built once per scan. Holds a pointer to the
/// scan, which must outlive it. Queries are const and safe to run concurrently.
class ScanMatcher {
 public:
  /// Errors: kInvalidArgument when the scan has no triangle with three observed, finite vertices.
  static StatusOr<ScanMatcher> build(const Mesh& scan);

  /// The closest scan point to `query` within `gate`, unless it lies on the boundary or the scan's
  /// normal there (times normal_sign()) is further than acos(`min_cos_angle`) from `query_normal`
  /// (unit); `ok` false then.
  [[nodiscard]] ScanMatch match(const Vector3d& query, const Vector3d& query_normal, double gate,
                                double min_cos_angle) const;
  /// The interpolated vertex normal of the scan at a closest point (not normalised, not signed).
  [[nodiscard]] Vector3d normal_at(const ClosestPoint& cp) const;

  /// −1 when the scan's triangles wind clockwise seen from outside (its normals point inwards), so that
  /// every normal test takes the scan's normals reversed; +1 (default) otherwise.
  void set_normal_sign(double sign) { normal_sign_ = sign < 0 ? -1.0 : 1.0; }
  [[nodiscard]] double normal_sign() const { return normal_sign_; }
  [[nodiscard]] const SurfaceIndex& index() const { return index_; }
  [[nodiscard]] const Mesh& scan() const { return *scan_; }

 private:
  ScanMatcher(const Mesh& scan, SurfaceIndex index) : scan_(&scan), index_(std::move(index)) {}
  const Mesh* scan_;
  SurfaceIndex index_;
  Matrix3Xf normals_;
  std::vector<std::uint8_t> boundary_edges_;   // per scan triangle, bit j: edge opposite corner j is on the boundary
  std::vector<std::uint8_t> boundary_vertex_;  // per scan vertex
  std::optional<TextureSampler> texture_;      // the scan's texture, when it has one
  std::vector<float> footprint_;               // per scan triangle: texels of one mean scan edge
  double normal_sign_ = 1.0;
};

}  // namespace rmorph::mesh
