// The triangle mesh of rmorph: M = (K, S, T) of the paper's sec. 2 — triangles K, shape S (here a 3×n
// matrix, one vertex per column, which is S ∈ R^3n with x y z interleaved in memory), texture T (linear
// RGB in [0, 1], 3×n) and a per-vertex validity mask for examples in reference topology with missing
// vertices (the paper's sec. 3: a missing vertex removes its three coordinates).
#pragma once

#include <memory>
#include <string>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/texture.hpp"

namespace rmorph::mesh {

struct Mesh {
  Matrix3Xf positions;  ///< 3×n vertex positions, in the mesh's unit (the core is unit-agnostic)
  Matrix3Xf colors;     ///< 3×n linear RGB in [0, 1], or 3×0 when the mesh has no colour
  Matrix3Xi triangles;  ///< 3×f vertex indices, counter-clockwise seen from outside (glTF's convention)
  MaskX valid;          ///< n flags (1 observed, 0 missing), or empty when every vertex is observed
  /// Colour through texture coordinates (mesh/texture.hpp), or null. Shared and immutable: copies of a
  /// mesh share it, so whatever changes `triangles` must give the copy a texture of its own (or none).
  /// Where a triangle has a texture image it, not `colors`, is the surface's colour there.
  std::shared_ptr<const SurfaceTexture> texture;

  [[nodiscard]] Eigen::Index num_vertices() const { return positions.cols(); }
  [[nodiscard]] Eigen::Index num_triangles() const { return triangles.cols(); }
  [[nodiscard]] bool has_colors() const { return colors.cols() != 0; }
  [[nodiscard]] bool has_mask() const { return valid.size() != 0; }
  [[nodiscard]] bool has_texture() const { return texture != nullptr; }
  /// True when vertex `i` is observed (always true without a mask). Requires 0 <= i < n.
  [[nodiscard]] bool is_valid(Eigen::Index i) const { return valid.size() == 0 || valid[i] != 0; }
  /// Number of observed vertices (n without a mask).
  [[nodiscard]] Eigen::Index num_valid() const;
};

/// What `validate` rejects beyond the hard errors that it always rejects (empty mesh, sizes that do not
/// match, NaN/Inf at an observed vertex, index out of range, a triangle repeating a vertex).
struct ValidateOptions {
  bool allow_empty_triangles = false;  ///< accept a point cloud (no triangles); default: reject
  bool reject_duplicate_triangles = true;  ///< the same three vertices twice (any order); default: reject
  /// Reject triangles of zero area. Default false: real scanners emit slivers, and they are harmless to
  /// every algorithm here (they get zero weight in normals and areas).
  bool reject_zero_area = false;
};

/// Checks a mesh. Returns OK, or kInvalidData whose message names the element, e.g.
/// "vertex 1021 has a NaN coordinate" or "triangle 7 refers to vertex 900 but the mesh has 512".
/// Positions of vertices marked missing are not checked (they may be NaN in files). Colours must be
/// finite; values outside [0, 1] are accepted (they are clamped where displayed). A texture must match the
/// triangles (mesh/texture.hpp, `validate`).
Status validate(const Mesh& mesh, const ValidateOptions& options = {});

/// Axis-aligned bounds over the observed vertices. `lo`, `hi` are 3-vectors; both NaN when no vertex is
/// observed.
struct Bounds {
  Vector3d lo;
  Vector3d hi;
  [[nodiscard]] Vector3d size() const { return hi - lo; }
  [[nodiscard]] Vector3d center() const { return 0.5 * (lo + hi); }
  [[nodiscard]] double diagonal() const { return size().norm(); }
};
Bounds bounds(const Mesh& mesh);

/// Triangle areas (f values, in unit²), float64. Requires a mesh that passed `validate`.
VectorXd triangle_areas(const Mesh& mesh);

/// Unit face normals (3×f); a zero-area triangle gets (0, 0, 0).
Matrix3Xf face_normals(const Mesh& mesh);

/// Area-weighted unit vertex normals (3×n): the sum of the adjacent faces' cross products, normalised.
/// A vertex in no triangle, or only in zero-area ones, gets (0, 0, 0). Triangles touching a missing
/// vertex are skipped.
Matrix3Xf vertex_normals(const Mesh& mesh);

}  // namespace rmorph::mesh
