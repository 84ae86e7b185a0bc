// See scan_matcher.hpp.
#include "rmorph/mesh/scan_matcher.hpp"

#include <algorithm>
#include <unordered_map>
#include <utility>

#include <Eigen/Geometry>

namespace rmorph::mesh {

StatusOr<ScanMatcher> ScanMatcher::build(const Mesh& scan) {
  RMORPH_ASSIGN_OR_RETURN(SurfaceIndex index, SurfaceIndex::build(scan));
  ScanMatcher m(scan, std::move(index));
  m.normals_ = vertex_normals(scan);

  // The boundary: edges of exactly one drawable triangle (three valid vertices).
  const Eigen::Index nv = scan.num_vertices();
  std::unordered_map<std::uint64_t, int> edge_count;
  edge_count.reserve(static_cast<std::size_t>(scan.num_triangles()) * 3);
  const auto key = [nv](Eigen::Index a, Eigen::Index b) {
    return static_cast<std::uint64_t>(std::min(a, b)) * static_cast<std::uint64_t>(nv) +
           static_cast<std::uint64_t>(std::max(a, b));
  };
  const auto drawable = [&scan](Eigen::Index t) {
    const auto c = scan.triangles.col(t);
    return scan.is_valid(c[0]) && scan.is_valid(c[1]) && scan.is_valid(c[2]);
  };
  for (Eigen::Index t = 0; t < scan.num_triangles(); ++t) {
    if (!drawable(t)) continue;
    const auto c = scan.triangles.col(t);
    for (int j = 0; j < 3; ++j) ++edge_count[key(c[(j + 1) % 3], c[(j + 2) % 3])];
  }
  m.boundary_edges_.assign(static_cast<std::size_t>(scan.num_triangles()), 0);
  m.boundary_vertex_.assign(static_cast<std::size_t>(nv), 0);
  for (Eigen::Index t = 0; t < scan.num_triangles(); ++t) {
    if (!drawable(t)) continue;
    const auto c = scan.triangles.col(t);
    for (int j = 0; j < 3; ++j) {
      const Eigen::Index a = c[(j + 1) % 3], b = c[(j + 2) % 3];
      if (edge_count[key(a, b)] == 1) {
        m.boundary_edges_[static_cast<std::size_t>(t)] |= static_cast<std::uint8_t>(1u << j);
        m.boundary_vertex_[static_cast<std::size_t>(a)] = 1;
        m.boundary_vertex_[static_cast<std::size_t>(b)] = 1;
      }
    }
  }
  if (scan.has_texture()) {
    // Colour from the texture, averaged over the texels of one mean scan edge: what a vertex colour of
    // the scan would hold if the scanner had filtered its texture into it.
    RMORPH_ASSIGN_OR_RETURN(m.texture_, TextureSampler::build(scan.texture));
    double edges = 0.0;
    Eigen::Index count = 0;
    const VectorXd areas = triangle_areas(scan);
    for (Eigen::Index t = 0; t < scan.num_triangles(); ++t) {
      if (!drawable(t)) continue;
      const auto c = scan.triangles.col(t);
      for (int j = 0; j < 3; ++j) edges += (scan.positions.col(c[j]) - scan.positions.col(c[(j + 1) % 3])).cast<double>().norm();
      count += 3;
    }
    const double edge = count > 0 ? edges / static_cast<double>(count) : 0.0;
    m.footprint_.assign(static_cast<std::size_t>(scan.num_triangles()), 0.0f);
    for (Eigen::Index t = 0; t < scan.num_triangles(); ++t) {
      m.footprint_[static_cast<std::size_t>(t)] = static_cast<float>(edge * m.texture_->texels_per_unit(t, areas[t]));
    }
  }
  return m;
}

Vector3d ScanMatcher::normal_at(const ClosestPoint& cp) const {
  Vector3d n = Vector3d::Zero();
  for (int j = 0; j < 3; ++j) n += cp.barycentric[j] * normals_.col(scan_->triangles(j, cp.triangle)).cast<double>();
  return n;
}

ScanMatch ScanMatcher::match(const Vector3d& query, const Vector3d& query_normal, double gate,
                             double min_cos_angle) const {
  ScanMatch m;
  const ClosestPoint cp = index_.closest(query, gate);
  if (cp.triangle < 0) return m;
  const auto corners = scan_->triangles.col(cp.triangle);
  const std::uint8_t edges = boundary_edges_[static_cast<std::size_t>(cp.triangle)];
  constexpr double kOnEdge = 1e-6;
  for (int j = 0; j < 3; ++j) {
    if (cp.barycentric[j] < kOnEdge && ((edges >> j) & 1u)) return m;
    if (cp.barycentric[j] > 1.0 - kOnEdge && boundary_vertex_[static_cast<std::size_t>(corners[j])]) return m;
  }
  Vector3d n = normal_at(cp);
  if (n.squaredNorm() < 1e-24) {  // a degenerate fan: the triangle's own normal
    const Vector3d a = scan_->positions.col(corners[0]).cast<double>();
    n = (scan_->positions.col(corners[1]).cast<double>() - a).cross(scan_->positions.col(corners[2]).cast<double>() - a);
    if (n.squaredNorm() < 1e-300) return m;
  }
  n *= normal_sign_;
  n.normalize();
  if (n.dot(query_normal) < min_cos_angle) return m;
  m.ok = true;
  m.point = cp.point;
  m.normal = n;
  m.distance = cp.distance;
  if (texture_ && texture_->textured(cp.triangle)) {
    m.color = texture_->sample(texture_->texture().image[cp.triangle], texture_->uv(cp.triangle, cp.barycentric),
                               footprint_[static_cast<std::size_t>(cp.triangle)]).cast<double>();
  } else if (scan_->has_colors()) {
    for (int j = 0; j < 3; ++j) m.color += cp.barycentric[j] * scan_->colors.col(corners[j]).cast<double>();
  }
  return m;
}

}  // namespace rmorph::mesh
