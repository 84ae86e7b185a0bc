// Point-to-triangle distance: the closest point by Voronoi regions of the triangle (Ericson, "Real-Time
// Collision Detection", 2005, sec. 5.1.5), accelerated by a uniform grid searched in growing Chebyshev
// shells until the best distance is below the shell's lower bound.
#include "rmorph/mesh/surface_index.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cmath>
#include <limits>
#include <numeric>

namespace rmorph::mesh {

namespace {

/// Visit stamps of one thread's queries, so that a triangle listed in several grid cells is tested once
/// per query: per thread (no state in the index, so concurrent queries share nothing), for the last four
/// indices the thread queried (a fit alternates between the model's and the scan's). 4 bytes per
/// triangle, kept until the thread ends or it has queried four other indices (0.4 MB for a
/// 50,000-vertex scan; parallel_for's workers end with their loop).
struct Stamps {
  std::uint64_t owner = 0;  // SurfaceIndex id; 0: unused
  std::uint32_t query = 0;
  std::vector<std::uint32_t> stamp;
};

std::atomic<std::uint64_t> next_index_id{1};

/// The stamps of index `id` (unique per build; copies share it and their triangles) in this thread.
Stamps& stamps_for(std::uint64_t id, std::size_t triangles) {
  thread_local std::array<Stamps, 4> cache;
  thread_local std::size_t victim = 0;
  for (Stamps& s : cache)
    if (s.owner == id) return s;
  Stamps& s = cache[victim];
  victim = (victim + 1) % cache.size();
  s.owner = id;
  s.query = 0;
  s.stamp.assign(triangles, 0);
  return s;
}

}  // namespace

namespace {

// The closest point of triangle (a, b, c) to p by its Voronoi regions (Ericson 5.1.5), on plain doubles
// without Eigen temporaries (the kernel is much of a fit's and an alignment's time, and under
// AddressSanitizer each Eigen stack temporary was poisoned and unpoisoned per call). Every 3-term sum is formed
// as Eigen forms a 3-vector's dot product and squared norm, so the results are those of the Eigen
// expressions it replaced to the last bit (tests/eval/test_surface_distance.cpp compares them): with SSE2
// (x86-64) Eigen adds a packet of two and then the third, (x + y) + z; without vector kernels (wasm,
// where Eigen 3.4 has none) its unrolled sum halves the range, x + (y + z).
// Writes the point to q[3] and its barycentric coordinates to w[3]; returns |q − p|².
inline double closest_on_triangle(const double* p, const double* a, const double* b, const double* c, double* q,
                                  double* w) {
  const auto sum3 = [](double x, double y, double z) {
#if defined(__wasm__)
    return x + (y + z);
#else
    return (x + y) + z;
#endif
  };
  const auto dot = [&](const double* x, const double* y) { return sum3(x[0] * y[0], x[1] * y[1], x[2] * y[2]); };
  const auto out = [&](double u, double v, double t) {
    w[0] = u;
    w[1] = v;
    w[2] = t;
    double e[3];
    for (int k = 0; k < 3; ++k) {
      q[k] = u * a[k] + v * b[k] + t * c[k];
      e[k] = q[k] - p[k];
    }
    return sum3(e[0] * e[0], e[1] * e[1], e[2] * e[2]);
  };
  const double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double ac[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  const double ap[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]};
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0.0 && d2 <= 0.0) return out(1, 0, 0);
  const double bp[3] = {p[0] - b[0], p[1] - b[1], p[2] - b[2]};
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return out(0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    return out(1 - v, v, 0);
  }
  const double cp[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return out(0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double t = d2 / (d2 - d6);
    return out(1 - t, 0, t);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return out(0, 1 - t, t);
  }
  const double den = va + vb + vc;
  if (!(std::abs(den) > 0.0)) return out(1, 0, 0);  // degenerate triangle: its first corner
  const double v = vb / den, t = vc / den;
  return out(1 - v - t, v, t);
}

}  // namespace

Vector3d closest_point_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c,
                                   Vector3d* bary) {
  double q[3], w[3];
  closest_on_triangle(p.data(), a.data(), b.data(), c.data(), q, w);
  if (bary != nullptr) *bary = Vector3d(w[0], w[1], w[2]);
  return Vector3d(q[0], q[1], q[2]);
}

StatusOr<SurfaceIndex> SurfaceIndex::build(const mesh::Mesh& mesh) {
  SurfaceIndex s;
  s.positions_ = mesh.positions;
  Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::max()), hi = -lo;
  double edge = 0.0;
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    const Eigen::Vector3i c = mesh.triangles.col(t).cast<int>();
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      ok = ok && c[k] >= 0 && c[k] < mesh.num_vertices() && mesh.is_valid(c[k]) && mesh.positions.col(c[k]).allFinite();
    }
    if (!ok) continue;
    s.tris_.push_back(c);
    s.source_.push_back(static_cast<std::int32_t>(t));
    for (int k = 0; k < 3; ++k) {
      const Vector3d p = mesh.positions.col(c[k]).cast<double>();
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    edge += (mesh.positions.col(c[0]) - mesh.positions.col(c[1])).cast<double>().norm();
  }
  if (s.tris_.empty()) return invalid_argument("surface distance: the mesh has no triangle with three observed vertices");
  edge /= static_cast<double>(s.tris_.size());
  const Vector3d ext = (hi - lo).cwiseMax(1e-12);
  // Cells of about two mean edges, at most 2^21 cells.
  double cell = std::max(2.0 * edge, 1e-12);
  while ((ext / cell).array().ceil().prod() > (1 << 21)) cell *= 1.25;
  s.cell_ = cell;
  s.lo_ = lo;
  s.nx_ = std::max(1, static_cast<int>(std::ceil(ext.x() / cell)));
  s.ny_ = std::max(1, static_cast<int>(std::ceil(ext.y() / cell)));
  s.nz_ = std::max(1, static_cast<int>(std::ceil(ext.z() / cell)));
  const std::size_t ncell = static_cast<std::size_t>(s.nx_) * s.ny_ * s.nz_;
  std::vector<int> count(ncell + 1, 0);
  auto cellof = [&](double x, double l, int n) { return std::clamp(static_cast<int>((x - l) / cell), 0, n - 1); };
  auto each_cell = [&](std::size_t t, auto&& fn) {
    Vector3d a = Vector3d::Constant(std::numeric_limits<double>::max()), b = -a;
    for (int k = 0; k < 3; ++k) {
      const Vector3d p = s.positions_.col(s.tris_[t][k]).cast<double>();
      a = a.cwiseMin(p);
      b = b.cwiseMax(p);
    }
    for (int z = cellof(a.z(), lo.z(), s.nz_); z <= cellof(b.z(), lo.z(), s.nz_); ++z)
      for (int y = cellof(a.y(), lo.y(), s.ny_); y <= cellof(b.y(), lo.y(), s.ny_); ++y)
        for (int x = cellof(a.x(), lo.x(), s.nx_); x <= cellof(b.x(), lo.x(), s.nx_); ++x)
          fn((static_cast<std::size_t>(z) * s.ny_ + y) * s.nx_ + x);
  };
  for (std::size_t t = 0; t < s.tris_.size(); ++t) each_cell(t, [&](std::size_t c) { ++count[c + 1]; });
  std::partial_sum(count.begin(), count.end(), count.begin());
  s.start_ = count;
  s.items_.resize(static_cast<std::size_t>(count.back()));
  for (std::size_t t = 0; t < s.tris_.size(); ++t) {
    each_cell(t, [&](std::size_t c) { s.items_[static_cast<std::size_t>(count[c]++)] = static_cast<std::int32_t>(t); });
  }
  s.id_ = next_index_id++;
  s.build_bvh();
  return s;
}

void SurfaceIndex::build_bvh() {
  const std::size_t nt = tris_.size();
  std::vector<Eigen::Vector3f> lo(nt), hi(nt), mid(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const auto& c = tris_[t];
    lo[t] = positions_.col(c[0]).cwiseMin(positions_.col(c[1])).cwiseMin(positions_.col(c[2]));
    hi[t] = positions_.col(c[0]).cwiseMax(positions_.col(c[1])).cwiseMax(positions_.col(c[2]));
    mid[t] = 0.5f * (lo[t] + hi[t]);
  }
  bvh_tris_.resize(nt);
  std::iota(bvh_tris_.begin(), bvh_tris_.end(), 0);
  nodes_.clear();
  nodes_.reserve(2 * nt);
  constexpr std::int32_t kLeaf = 4;  // triangles per leaf at most
  struct Task {
    std::int32_t node, first, count;
  };
  std::vector<Task> todo;
  nodes_.push_back({});
  todo.push_back({0, 0, static_cast<std::int32_t>(nt)});
  while (!todo.empty()) {
    const Task task = todo.back();
    todo.pop_back();
    Eigen::Vector3f a = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), b = -a;
    Eigen::Vector3f ca = a, cb = b;  // bounds of the centroids
    for (std::int32_t i = task.first; i < task.first + task.count; ++i) {
      const auto t = static_cast<std::size_t>(bvh_tris_[static_cast<std::size_t>(i)]);
      a = a.cwiseMin(lo[t]);
      b = b.cwiseMax(hi[t]);
      ca = ca.cwiseMin(mid[t]);
      cb = cb.cwiseMax(mid[t]);
    }
    Node& node = nodes_[static_cast<std::size_t>(task.node)];
    for (int k = 0; k < 3; ++k) {
      node.lo[k] = a[k];
      node.hi[k] = b[k];
    }
    Eigen::Index axis = 0;
    const float extent = (cb - ca).maxCoeff(&axis);
    if (task.count <= kLeaf || !(extent > 0.0f)) {
      node.first = task.first;
      node.count = task.count;
      continue;
    }
    // Median split on the longest axis of the centroids.
    const std::int32_t half = task.count / 2;
    auto* base = bvh_tris_.data() + task.first;
    std::nth_element(base, base + half, base + task.count, [&](std::int32_t x, std::int32_t y) {
      return mid[static_cast<std::size_t>(x)][axis] < mid[static_cast<std::size_t>(y)][axis];
    });
    const auto child = static_cast<std::int32_t>(nodes_.size());
    node.first = child;
    node.count = 0;
    nodes_.push_back({});
    nodes_.push_back({});
    todo.push_back({child, task.first, half});
    todo.push_back({child + 1, task.first + half, task.count - half});
  }
}

void SurfaceIndex::test_triangle(const Vector3d& p, std::int32_t t, double& best2, ClosestPoint& best) const {
  const Eigen::Vector3i& tri = tris_[static_cast<std::size_t>(t)];
  const float* fa = positions_.col(tri[0]).data();
  const float* fb = positions_.col(tri[1]).data();
  const float* fc = positions_.col(tri[2]).data();
  const double a[3] = {fa[0], fa[1], fa[2]}, b[3] = {fb[0], fb[1], fb[2]}, c[3] = {fc[0], fc[1], fc[2]};
  double q[3], w[3];
  const double d2 = closest_on_triangle(p.data(), a, b, c, q, w);
  if (d2 < best2) {
    best2 = d2;
    best.triangle = source_[static_cast<std::size_t>(t)];
    best.barycentric = Vector3d(w[0], w[1], w[2]);
    best.point = Vector3d(q[0], q[1], q[2]);
  }
}

void SurfaceIndex::bvh_closest(const Vector3d& p, double& best2, ClosestPoint& best) const {
  const auto box2 = [&](const Node& n) {
    double d = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double e = std::max({static_cast<double>(n.lo[k]) - p[k], 0.0, p[k] - static_cast<double>(n.hi[k])});
      d += e * e;
    }
    return d;
  };
  // Depth-first, nearer child first; a box no nearer than the best found is skipped. Median splits halve
  // the count, so the depth is at most log2(triangles) < 32 and the stack (one entry more per level)
  // holds at most 33 entries.
  constexpr int kStack = 64;
  std::int32_t stack[kStack];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[static_cast<std::size_t>(stack[--top])];
    if (box2(n) >= best2) continue;
    if (n.count > 0) {
      for (std::int32_t i = n.first; i < n.first + n.count; ++i) test_triangle(p, bvh_tris_[static_cast<std::size_t>(i)], best2, best);
      continue;
    }
    const double d0 = box2(nodes_[static_cast<std::size_t>(n.first)]);
    const double d1 = box2(nodes_[static_cast<std::size_t>(n.first + 1)]);
    // Push the farther first so the nearer is visited next.
    if (d0 <= d1) {
      if (d1 < best2) stack[top++] = n.first + 1;
      if (d0 < best2) stack[top++] = n.first;
    } else {
      if (d0 < best2) stack[top++] = n.first;
      if (d1 < best2) stack[top++] = n.first + 1;
    }
  }
}

ClosestPoint SurfaceIndex::closest(const Vector3d& p, double max_distance) const {
  Stamps& visit = stamps_for(id_, tris_.size());
  if (++visit.query == 0) {
    std::fill(visit.stamp.begin(), visit.stamp.end(), 0);
    visit.query = 1;
  }
  std::uint32_t* const stamp = visit.stamp.data();
  const std::uint32_t query = visit.query;
  const int cx = std::clamp(static_cast<int>(std::floor((p.x() - lo_.x()) / cell_)), 0, nx_ - 1);
  const int cy = std::clamp(static_cast<int>(std::floor((p.y() - lo_.y()) / cell_)), 0, ny_ - 1);
  const int cz = std::clamp(static_cast<int>(std::floor((p.z() - lo_.z()) / cell_)), 0, nz_ - 1);
  ClosestPoint best;
  best.distance = std::numeric_limits<double>::infinity();
  double best2 = best.distance;
  const int kmax = std::max({nx_, ny_, nz_});
  for (int k = 0; k <= kmax; ++k) {
    for (int z = std::max(0, cz - k); z <= std::min(nz_ - 1, cz + k); ++z) {
      for (int y = std::max(0, cy - k); y <= std::min(ny_ - 1, cy + k); ++y) {
        const bool yz_inner = std::abs(z - cz) < k && std::abs(y - cy) < k;
        for (int x = std::max(0, cx - k); x <= std::min(nx_ - 1, cx + k); ++x) {
          if (yz_inner && std::abs(x - cx) < k) {
            x = cx + k - 1;  // skip the inside of the shell
            continue;
          }
          const std::size_t c = (static_cast<std::size_t>(z) * ny_ + y) * nx_ + x;
          if (start_[c] == start_[c + 1]) continue;
          // Skip a cell whose box is no nearer than the best so far (most of a shell, near the surface).
          if (best2 < std::numeric_limits<double>::infinity()) {
            const auto gap = [&](double pa, double loa, int ca) {
              const double a = loa + ca * cell_, b = a + cell_;
              return pa < a ? a - pa : (pa > b ? pa - b : 0.0);
            };
            const double gx = gap(p.x(), lo_.x(), x), gy = gap(p.y(), lo_.y(), y), gz = gap(p.z(), lo_.z(), z);
            if (gx * gx + gy * gy + gz * gz >= best2) continue;
          }
          for (int i = start_[c]; i < start_[c + 1]; ++i) {
            const std::int32_t t = items_[static_cast<std::size_t>(i)];
            if (stamp[t] == query) continue;
            stamp[t] = query;
            test_triangle(p, t, best2, best);
          }
        }
      }
    }
    // Any surface point nearer to p than `margin` lies inside the block of cells searched so far (the
    // (2k+1)³ block around (cx, cy, cz), unbounded where it reaches the grid's side, beyond which there is
    // no triangle); a triangle is listed in every cell its bounding box touches, so the best found so far
    // is final once it is within the margin. Most queries near the surface stop after the first cell.
    double margin = std::numeric_limits<double>::infinity();
    const auto side = [&](double pa, double loa, int ca, int na) {
      if (ca - k > 0) margin = std::min(margin, pa - (loa + (ca - k) * cell_));
      if (ca + k < na - 1) margin = std::min(margin, loa + (ca + k + 1) * cell_ - pa);
    };
    side(p.x(), lo_.x(), cx, nx_);
    side(p.y(), lo_.y(), cy, ny_);
    side(p.z(), lo_.z(), cz, nz_);
    if (best2 < std::numeric_limits<double>::infinity() && std::sqrt(best2) <= margin) break;
    if (margin >= max_distance) break;
    // Not settled within the first shells: the point is farther from the surface than about a cell, where
    // the shells grow as (2k+1)³; the hierarchy finishes the search (from the best found so far).
    if (k >= 1) {
      const double bound = max_distance * max_distance;
      if (!(best2 <= bound)) {
        // Nothing yet: search within max_distance (inclusive, as the shells are).
        best2 = std::nextafter(bound, std::numeric_limits<double>::infinity());
        best.triangle = -1;
      }
      bvh_closest(p, best2, best);
      if (best.triangle < 0) best2 = std::numeric_limits<double>::infinity();
      break;
    }
  }
  if (best2 > max_distance * max_distance) {
    best = ClosestPoint{};
    best.distance = std::numeric_limits<double>::infinity();
    return best;
  }
  best.distance = std::sqrt(best2);
  return best;
}

}  // namespace rmorph::mesh
