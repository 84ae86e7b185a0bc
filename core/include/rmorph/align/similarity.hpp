// Similarity transforms x' = s R x + t (s > 0, R a rotation) and their least-squares estimation from
// point pairs (Umeyama, "Least-squares estimation of transformation parameters between two point
// patterns", IEEE PAMI 13(4), 1991). Step 1 of the paper's algorithm brings every scan into the reference
// frame with such a transform; `correspond` and `fit` report it (DESIGN.md §6).
#pragma once

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

#include <Eigen/Geometry>

namespace rmorph::align {

/// x' = scale · rotation · x + translation, float64. Default: the identity. A rigid transform is one with
/// scale 1.
struct Similarity {
  double scale = 1.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Vector3d translation = Vector3d::Zero();

  /// The image of one point.
  [[nodiscard]] Vector3d apply(const Vector3d& x) const { return scale * (rotation * x) + translation; }
  /// The images of 3×n points (computed in float64, stored as float32).
  [[nodiscard]] Matrix3Xf apply(const Matrix3Xf& points) const;
  /// The mesh moved: positions transformed; colours, triangles and the valid mask kept (a proper
  /// rotation with s > 0 keeps the triangles counter-clockwise). Missing vertices are left as they are.
  [[nodiscard]] mesh::Mesh apply(const mesh::Mesh& mesh) const;
  /// Composition: (this * inner)(x) = this(inner(x)).
  [[nodiscard]] Similarity operator*(const Similarity& inner) const;
  /// The inverse transform (scale must be > 0).
  [[nodiscard]] Similarity inverse() const;
  /// The homogeneous 4×4 matrix [s R, t; 0 0 0 1].
  [[nodiscard]] Eigen::Matrix4d matrix() const;
  /// Rotation angle of R in degrees, in [0, 180].
  [[nodiscard]] double rotation_degrees() const;
};

/// The similarity of a 4×4 matrix [A, t; 0 0 0 1] with A = s R: s = cbrt(det A) and R = A / s. Errors
/// (kInvalidArgument): a non-finite entry, a last row other than (0 0 0 1), det A <= 0 (a reflection or a
/// collapse), or A / s farther than `tolerance` (largest entry of RᵀR − I) from a rotation.
StatusOr<Similarity> similarity_from_matrix(const Eigen::Matrix4d& m, double tolerance = 1e-6);

/// What `umeyama` estimates.
struct UmeyamaOptions {
  bool estimate_scale = true;  ///< default true (similarity); false gives the rigid transform (s = 1)
};

/// The similarity T minimising Σᵢ wᵢ ‖dstᵢ − T(srcᵢ)‖² (Umeyama 1991, eqs. 34–43 with weights): exact on
/// noise-free data. `src`, `dst` are 3×n with n >= 3; `weights` n values >= 0 (empty: all 1). A proper
/// rotation is always returned (the reflection case of Umeyama's S matrix is handled). Errors
/// (kInvalidArgument): sizes that differ, n < 3, non-finite points or weights, a negative weight, all
/// weights zero, or points (of non-zero weight) that are collinear or coincide, so the rotation is not
/// determined.
StatusOr<Similarity> umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, const VectorXd& weights = {},
                             const UmeyamaOptions& options = {});

}  // namespace rmorph::align
