// Similarity transforms and their weighted least-squares estimation from point pairs: Umeyama, "Least-
// squares estimation of transformation parameters between two point patterns", IEEE PAMI 13(4), 1991
// (the SVD of the cross-covariance with the sign matrix S that keeps det R = +1).
#include "rmorph/align/similarity.hpp"

#include <Eigen/Dense>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

namespace rmorph::align {

Matrix3Xf Similarity::apply(const Matrix3Xf& points) const {
  Matrix3Xf out(3, points.cols());
  const Eigen::Matrix3d a = scale * rotation;
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    out.col(i) = (a * points.col(i).cast<double>() + translation).cast<float>();
  }
  return out;
}

mesh::Mesh Similarity::apply(const mesh::Mesh& mesh) const {
  mesh::Mesh out = mesh;
  const Eigen::Matrix3d a = scale * rotation;
  for (Eigen::Index i = 0; i < mesh.num_vertices(); ++i) {
    if (!mesh.is_valid(i)) continue;
    out.positions.col(i) = (a * mesh.positions.col(i).cast<double>() + translation).cast<float>();
  }
  return out;
}

Similarity Similarity::operator*(const Similarity& inner) const {
  Similarity s;
  s.scale = scale * inner.scale;
  s.rotation = rotation * inner.rotation;
  s.translation = scale * (rotation * inner.translation) + translation;
  return s;
}

Similarity Similarity::inverse() const {
  Similarity s;
  s.scale = 1.0 / scale;
  s.rotation = rotation.transpose();
  s.translation = -(s.rotation * translation) / scale;
  return s;
}

Eigen::Matrix4d Similarity::matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = scale * rotation;
  m.topRightCorner<3, 1>() = translation;
  return m;
}

double Similarity::rotation_degrees() const {
  const double c = std::clamp(0.5 * (rotation.trace() - 1.0), -1.0, 1.0);
  // acos loses precision near 0; the norm of the skew part gives sin.
  const Vector3d w(rotation(2, 1) - rotation(1, 2), rotation(0, 2) - rotation(2, 0), rotation(1, 0) - rotation(0, 1));
  return std::atan2(0.5 * w.norm(), c) * 180.0 / std::numbers::pi;
}

StatusOr<Similarity> similarity_from_matrix(const Eigen::Matrix4d& m, double tolerance) {
  if (!m.allFinite()) return invalid_argument("similarity matrix: a non-finite entry");
  if (m.row(3) != Eigen::RowVector4d(0, 0, 0, 1)) {
    return invalid_argument("similarity matrix: the last row must be 0 0 0 1");
  }
  const Eigen::Matrix3d a = m.topLeftCorner<3, 3>();
  const double det = a.determinant();
  if (!(det > 0.0)) return invalid_argument("similarity matrix: det <= 0 (a reflection or a collapse)");
  Similarity s;
  s.scale = std::cbrt(det);
  s.rotation = a / s.scale;
  s.translation = m.topRightCorner<3, 1>();
  const double err = (s.rotation.transpose() * s.rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (err > tolerance) {
    return invalid_argument("similarity matrix: not a scaled rotation (RᵀR − I is " + std::to_string(err) + ")");
  }
  return s;
}

StatusOr<Similarity> umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, const VectorXd& weights,
                             const UmeyamaOptions& options) {
  const Eigen::Index n = src.cols();
  if (dst.cols() != n) {
    return invalid_argument("umeyama: " + std::to_string(n) + " source points but " + std::to_string(dst.cols()) +
                            " destination points");
  }
  if (weights.size() != 0 && weights.size() != n) {
    return invalid_argument("umeyama: " + std::to_string(weights.size()) + " weights for " + std::to_string(n) + " points");
  }
  if (n < 3) return invalid_argument("umeyama: at least 3 point pairs needed, got " + std::to_string(n));
  if (!src.allFinite() || !dst.allFinite()) return invalid_argument("umeyama: a point is not finite");
  const VectorXd w = weights.size() == 0 ? VectorXd::Ones(n) : weights;
  if (!w.allFinite() || w.minCoeff() < 0.0) return invalid_argument("umeyama: weights must be finite and >= 0");
  const double wsum = w.sum();
  if (!(wsum > 0.0)) return invalid_argument("umeyama: all weights are zero");

  const Vector3d mu_x = src * w / wsum, mu_y = dst * w / wsum;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  double var_x = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vector3d x = src.col(i) - mu_x, y = dst.col(i) - mu_y;
    cov += w[i] * y * x.transpose();
    var_x += w[i] * x.squaredNorm();
  }
  cov /= wsum;
  var_x /= wsum;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vector3d d = svd.singularValues();
  // Rank >= 2 of the cross-covariance determines R (rank 2: coplanar points, S fixes the third axis).
  if (!(d[1] > 1e-12 * d[0]) || !(var_x > 0.0)) {
    return invalid_argument("umeyama: the points are collinear or coincide; the rotation is not determined");
  }
  Vector3d sgn = Vector3d::Ones();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) sgn[2] = -1.0;
  Similarity s;
  s.rotation = svd.matrixU() * sgn.asDiagonal() * svd.matrixV().transpose();
  s.scale = options.estimate_scale ? d.dot(sgn) / var_x : 1.0;
  if (!(s.scale > 0.0)) return invalid_argument("umeyama: the estimated scale is not positive (degenerate points)");
  s.translation = mu_y - s.scale * s.rotation * mu_x;
  return s;
}

}  // namespace rmorph::align
