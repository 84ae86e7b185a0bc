// Mesh validation and differential quantities (normals, areas). Area-weighted vertex normals as in
// Max, "Weights for computing vertex normals from facet normals", J. Graphics Tools 4(2), 1999
// (the plain cross-product sum, i.e. weighting by area).
#include "rmorph/mesh/mesh.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace rmorph::mesh {

Eigen::Index Mesh::num_valid() const {
  if (valid.size() == 0) return positions.cols();
  Eigen::Index count = 0;
  for (Eigen::Index i = 0; i < valid.size(); ++i) count += valid[i] != 0 ? 1 : 0;
  return count;
}

namespace {

const char* nonfinite_name(float v) { return std::isnan(v) ? "a NaN" : "an infinite"; }

Status check_finite_columns(const Matrix3Xf& m, const Mesh& mesh, const char* what) {
  for (Eigen::Index i = 0; i < m.cols(); ++i) {
    if (!mesh.is_valid(i)) continue;
    for (int c = 0; c < 3; ++c) {
      if (!std::isfinite(m(c, i))) {
        return invalid_data("vertex " + std::to_string(i) + " has " + nonfinite_name(m(c, i)) + " " +
                            what);
      }
    }
  }
  return ok_status();
}

Vector3d cross_of(const Mesh& mesh, Eigen::Index t) {
  const Vector3d a = mesh.positions.col(mesh.triangles(0, t)).cast<double>();
  const Vector3d b = mesh.positions.col(mesh.triangles(1, t)).cast<double>();
  const Vector3d c = mesh.positions.col(mesh.triangles(2, t)).cast<double>();
  return (b - a).cross(c - a);
}

bool touches_missing(const Mesh& mesh, Eigen::Index t) {
  return !mesh.is_valid(mesh.triangles(0, t)) || !mesh.is_valid(mesh.triangles(1, t)) ||
         !mesh.is_valid(mesh.triangles(2, t));
}


}  // namespace

Status validate(const Mesh& mesh, const ValidateOptions& options) {
  const Eigen::Index n = mesh.num_vertices();
  if (n == 0) return invalid_data("the mesh is empty (no vertices)");
  if (mesh.num_triangles() == 0 && !options.allow_empty_triangles) {
    return invalid_data("the mesh has " + std::to_string(n) + " vertices but no triangles");
  }
  if (mesh.has_colors() && mesh.colors.cols() != n) {
    return invalid_data("the mesh has " + std::to_string(n) + " vertices but " +
                        std::to_string(mesh.colors.cols()) + " colours");
  }
  if (mesh.has_mask() && mesh.valid.size() != n) {
    return invalid_data("the mesh has " + std::to_string(n) + " vertices but " +
                        std::to_string(mesh.valid.size()) + " validity flags");
  }
  RMORPH_RETURN_IF_ERROR(check_finite_columns(mesh.positions, mesh, "coordinate"));
  if (mesh.has_colors()) RMORPH_RETURN_IF_ERROR(check_finite_columns(mesh.colors, mesh, "colour"));
  if (mesh.has_texture()) RMORPH_RETURN_IF_ERROR(validate(*mesh.texture, mesh.num_triangles()));

  // Duplicates: the sorted vertex triples, sorted, compared with their neighbours (an unordered_set was
  // 2.5 s on 2M triangles, seen by the PLY benchmark; the sort is O(f log f) on 16-byte records).
  struct Key {
    std::array<std::int32_t, 3> v;
    std::int32_t t;
  };
  std::vector<Key> keys;
  if (options.reject_duplicate_triangles) keys.reserve(static_cast<std::size_t>(mesh.num_triangles()));
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    std::array<std::int32_t, 3> key{};
    for (int k = 0; k < 3; ++k) {
      const std::int32_t v = mesh.triangles(k, t);
      if (v < 0 || v >= n) {
        return invalid_data("triangle " + std::to_string(t) + " refers to vertex " + std::to_string(v) +
                            " but the mesh has " + std::to_string(n) + " vertices");
      }
      key[static_cast<std::size_t>(k)] = v;
    }
    if (key[0] == key[1] || key[1] == key[2] || key[0] == key[2]) {
      return invalid_data("triangle " + std::to_string(t) + " is degenerate (vertices " +
                          std::to_string(key[0]) + ", " + std::to_string(key[1]) + ", " +
                          std::to_string(key[2]) + ")");
    }
    if (options.reject_zero_area && !touches_missing(mesh, t) && cross_of(mesh, t).squaredNorm() == 0.0) {
      return invalid_data("triangle " + std::to_string(t) + " has zero area");
    }
    if (options.reject_duplicate_triangles) {
      std::sort(key.begin(), key.end());
      keys.push_back({key, static_cast<std::int32_t>(t)});
    }
  }
  if (!options.reject_duplicate_triangles) return ok_status();
  std::sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) { return a.v != b.v ? a.v < b.v : a.t < b.t; });
  // Within a group of equal triples the second record is the first repetition; report the earliest one.
  const Key* first_repeat = nullptr;
  for (std::size_t i = 1; i < keys.size(); ++i) {
    if (keys[i].v == keys[i - 1].v && (first_repeat == nullptr || keys[i].t < first_repeat->t)) first_repeat = &keys[i];
  }
  if (first_repeat != nullptr) {
    const auto& k = first_repeat->v;
    return invalid_data("triangle " + std::to_string(first_repeat->t) + " repeats an earlier triangle (vertices " +
                        std::to_string(k[0]) + ", " + std::to_string(k[1]) + ", " + std::to_string(k[2]) + ")");
  }
  return ok_status();
}

Bounds bounds(const Mesh& mesh) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  Bounds b{Vector3d::Constant(kInf), Vector3d::Constant(-kInf)};
  bool any = false;
  for (Eigen::Index i = 0; i < mesh.num_vertices(); ++i) {
    if (!mesh.is_valid(i)) continue;
    const Vector3d p = mesh.positions.col(i).cast<double>();
    b.lo = b.lo.cwiseMin(p);
    b.hi = b.hi.cwiseMax(p);
    any = true;
  }
  if (!any) {
    b.lo.setConstant(std::numeric_limits<double>::quiet_NaN());
    b.hi = b.lo;
  }
  return b;
}

VectorXd triangle_areas(const Mesh& mesh) {
  VectorXd areas(mesh.num_triangles());
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) areas[t] = 0.5 * cross_of(mesh, t).norm();
  return areas;
}

Matrix3Xf face_normals(const Mesh& mesh) {
  Matrix3Xf normals(3, mesh.num_triangles());
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    const Vector3d c = cross_of(mesh, t);
    const double len = c.norm();
    normals.col(t) = len > 0.0 ? Vector3f((c / len).cast<float>()) : Vector3f::Zero();
  }
  return normals;
}

Matrix3Xf vertex_normals(const Mesh& mesh) {
  Eigen::Matrix<double, 3, Eigen::Dynamic> sum = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, mesh.num_vertices());
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    if (touches_missing(mesh, t)) continue;
    const Vector3d c = cross_of(mesh, t);  // |c| = 2 × area: area weighting
    for (int k = 0; k < 3; ++k) sum.col(mesh.triangles(k, t)) += c;
  }
  Matrix3Xf normals(3, mesh.num_vertices());
  for (Eigen::Index i = 0; i < mesh.num_vertices(); ++i) {
    const double len = sum.col(i).norm();
    normals.col(i) = len > 0.0 ? Vector3f((sum.col(i) / len).cast<float>()) : Vector3f::Zero();
  }
  return normals;
}

}  // namespace rmorph::mesh
