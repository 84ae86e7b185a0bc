// Point-to-surface distance statistics between meshes, through mesh::SurfaceIndex.
#include "rmorph/eval/surface_distance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rmorph::eval {

using mesh::SurfaceIndex;

DistanceStats summarize(std::vector<double> v) {
  DistanceStats s;
  s.count = static_cast<Eigen::Index>(v.size());
  if (v.empty()) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    s.mean = s.median = s.p95 = s.max = s.rms = nan;
    return s;
  }
  std::sort(v.begin(), v.end());
  double sum = 0.0, sum2 = 0.0;
  for (const double x : v) {
    sum += x;
    sum2 += x * x;
  }
  const auto pct = [&](double q) {
    const double r = q * static_cast<double>(v.size() - 1);
    const std::size_t i = static_cast<std::size_t>(std::floor(r));
    const std::size_t j = std::min(i + 1, v.size() - 1);
    return v[i] + (r - static_cast<double>(i)) * (v[j] - v[i]);
  };
  s.mean = sum / static_cast<double>(v.size());
  s.rms = std::sqrt(sum2 / static_cast<double>(v.size()));
  s.median = pct(0.5);
  s.p95 = pct(0.95);
  s.max = v.back();
  return s;
}

StatusOr<VectorXd> point_to_surface(const Matrix3Xf& points, const mesh::Mesh& mesh) {
  RMORPH_ASSIGN_OR_RETURN(const SurfaceIndex index, SurfaceIndex::build(mesh));
  VectorXd d(points.cols());
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    if (!points.col(i).allFinite()) return invalid_argument("surface distance: point " + std::to_string(i) + " is not finite");
    d[i] = index.closest(points.col(i).cast<double>()).distance;
  }
  return d;
}

StatusOr<DistanceStats> surface_distance(const mesh::Mesh& from, const mesh::Mesh& to) {
  RMORPH_ASSIGN_OR_RETURN(const SurfaceIndex index, SurfaceIndex::build(to));
  std::vector<double> d;
  d.reserve(static_cast<std::size_t>(from.num_vertices()));
  for (Eigen::Index i = 0; i < from.num_vertices(); ++i) {
    if (!from.is_valid(i)) continue;
    if (!from.positions.col(i).allFinite()) return invalid_argument("surface distance: vertex " + std::to_string(i) + " is not finite");
    d.push_back(index.closest(from.positions.col(i).cast<double>()).distance);
  }
  return summarize(std::move(d));
}

}  // namespace rmorph::eval
