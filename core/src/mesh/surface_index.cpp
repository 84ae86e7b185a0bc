// Point-to-triangle distance: the closest point by Voronoi regions of the triangle (Ericson, "Real-Time
// Collision Detection", 2005, sec. 5.1.5), accelerated by a four-way bounding-volume hierarchy searched
// nearest child first.
#include "rmorph/mesh/surface_index.hpp"

#include <algorithm>
#include <cstdint>
#include <cmath>
#include <limits>
#include <numeric>

#if defined(__SSE2__)
#include <emmintrin.h>
#elif defined(__wasm_simd128__)
#include <wasm_simd128.h>
#endif

namespace rmorph::mesh {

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

// The squared distances from p to the four child boxes of a node, d[k] = Σ_axes max(lo − p, p − hi, 0)²
// summed x, y, z in that order; the corners are floats, widened exactly, and the arithmetic is double.
// Two children at a time with SSE2 or SIMD128, one at a time otherwise: the same operations in the same
// order, so the same bits.
inline void box_distances(const float (&nlo)[3][4], const float (&nhi)[3][4], const double* p, double* d) {
#if defined(__SSE2__) || defined(__wasm_simd128__)
#if defined(__SSE2__)
  using V = __m128d;
  const auto widen = [](const float* f, V& low, V& high) {
    const __m128 v = _mm_loadu_ps(f);
    low = _mm_cvtps_pd(v);
    high = _mm_cvtps_pd(_mm_movehl_ps(v, v));
  };
  const auto splat = [](double x) { return _mm_set1_pd(x); };
  const auto gap = [](V lo, V hi, V x) {  // max(lo − x, x − hi, 0)
    return _mm_max_pd(_mm_max_pd(_mm_sub_pd(lo, x), _mm_sub_pd(x, hi)), _mm_setzero_pd());
  };
  const auto sq_sum = [](V ex, V ey, V ez) {
    return _mm_add_pd(_mm_add_pd(_mm_mul_pd(ex, ex), _mm_mul_pd(ey, ey)), _mm_mul_pd(ez, ez));
  };
  const auto store = [](double* out, V v) { _mm_storeu_pd(out, v); };
#else
  using V = v128_t;
  const auto widen = [](const float* f, V& low, V& high) {
    const v128_t v = wasm_v128_load(f);
    low = wasm_f64x2_promote_low_f32x4(v);
    high = wasm_f64x2_promote_low_f32x4(wasm_i32x4_shuffle(v, v, 2, 3, 0, 1));
  };
  const auto splat = [](double x) { return wasm_f64x2_splat(x); };
  const auto gap = [](V lo, V hi, V x) {
    return wasm_f64x2_pmax(wasm_f64x2_pmax(wasm_f64x2_sub(lo, x), wasm_f64x2_sub(x, hi)), wasm_f64x2_splat(0.0));
  };
  const auto sq_sum = [](V ex, V ey, V ez) {
    return wasm_f64x2_add(wasm_f64x2_add(wasm_f64x2_mul(ex, ex), wasm_f64x2_mul(ey, ey)), wasm_f64x2_mul(ez, ez));
  };
  const auto store = [](double* out, V v) { wasm_v128_store(out, v); };
#endif
  V lo[3][2], hi[3][2], e[3][2];
  for (int a = 0; a < 3; ++a) {
    widen(nlo[a], lo[a][0], lo[a][1]);
    widen(nhi[a], hi[a][0], hi[a][1]);
    const V x = splat(p[a]);
    e[a][0] = gap(lo[a][0], hi[a][0], x);
    e[a][1] = gap(lo[a][1], hi[a][1], x);
  }
  store(d, sq_sum(e[0][0], e[1][0], e[2][0]));
  store(d + 2, sq_sum(e[0][1], e[1][1], e[2][1]));
#else
  for (int k = 0; k < 4; ++k) {
    double e[3];
    for (int a = 0; a < 3; ++a) {
      e[a] = std::max(std::max(static_cast<double>(nlo[a][k]) - p[a], p[a] - static_cast<double>(nhi[a][k])), 0.0);
    }
    d[k] = (e[0] * e[0] + e[1] * e[1]) + e[2] * e[2];
  }
#endif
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
  // The triangles with three observed, finite corners, and their boxes.
  std::vector<std::int32_t> tris;
  std::vector<Eigen::Vector3f> lo, hi;
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    const auto c = mesh.triangles.col(t);
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      ok = ok && c[k] >= 0 && c[k] < mesh.num_vertices() && mesh.is_valid(c[k]) && mesh.positions.col(c[k]).allFinite();
    }
    if (!ok) continue;
    tris.push_back(static_cast<std::int32_t>(t));
    const auto a = mesh.positions.col(c[0]), b = mesh.positions.col(c[1]), d = mesh.positions.col(c[2]);
    lo.emplace_back(a.cwiseMin(b).cwiseMin(d));
    hi.emplace_back(a.cwiseMax(b).cwiseMax(d));
  }
  if (tris.empty()) return invalid_argument("surface distance: the mesh has no triangle with three observed vertices");
  const std::size_t nt = tris.size();

  // A binary hierarchy first: median splits on the longest axis of the box centres, one triangle per leaf.
  struct BNode {
    Eigen::Vector3f lo, hi;
    std::int32_t left = -1, right = -1;  // children (−1: a leaf)
    std::int32_t tri = -1;               // a leaf's triangle (index into tris)
  };
  std::vector<BNode> bn;
  bn.reserve(2 * nt);
  std::vector<std::int32_t> order(nt);
  std::iota(order.begin(), order.end(), 0);
  struct Task {
    std::int32_t node, first, count;
  };
  std::vector<Task> todo{{0, 0, static_cast<std::int32_t>(nt)}};
  bn.emplace_back();
  while (!todo.empty()) {
    const Task task = todo.back();
    todo.pop_back();
    Eigen::Vector3f a = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), b = -a, ca = a, cb = b;
    for (std::int32_t i = task.first; i < task.first + task.count; ++i) {
      const auto t = static_cast<std::size_t>(order[static_cast<std::size_t>(i)]);
      a = a.cwiseMin(lo[t]);
      b = b.cwiseMax(hi[t]);
      ca = ca.cwiseMin(lo[t] + hi[t]);  // twice the centre: only the order matters
      cb = cb.cwiseMax(lo[t] + hi[t]);
    }
    bn[static_cast<std::size_t>(task.node)].lo = a;
    bn[static_cast<std::size_t>(task.node)].hi = b;
    if (task.count == 1) {
      bn[static_cast<std::size_t>(task.node)].tri = order[static_cast<std::size_t>(task.first)];
      continue;
    }
    Eigen::Index axis = 0;
    (cb - ca).maxCoeff(&axis);
    const std::int32_t half = task.count / 2;
    auto* base = order.data() + task.first;
    std::nth_element(base, base + half, base + task.count, [&](std::int32_t x, std::int32_t y) {
      const auto ux = static_cast<std::size_t>(x), uy = static_cast<std::size_t>(y);
      return lo[ux][axis] + hi[ux][axis] < lo[uy][axis] + hi[uy][axis];
    });
    const auto child = static_cast<std::int32_t>(bn.size());
    bn[static_cast<std::size_t>(task.node)].left = child;
    bn[static_cast<std::size_t>(task.node)].right = child + 1;
    bn.emplace_back();
    bn.emplace_back();
    todo.push_back({child, task.first, half});
    todo.push_back({child + 1, task.first + half, task.count - half});
  }

  // Collapsed to four-way nodes: a node's two children, then the internal one of largest box area
  // replaced by its two children, until there are four or all are leaves. Triangles are numbered in the
  // order the depth-first collapse meets them, so a subtree's corners lie together in memory.
  SurfaceIndex s;
  s.nodes_.reserve(nt / 2 + 1);
  s.corners_.reserve(9 * nt);
  s.source_.reserve(nt);
  const auto area = [&](std::int32_t i) {
    const Eigen::Vector3f e = bn[static_cast<std::size_t>(i)].hi - bn[static_cast<std::size_t>(i)].lo;
    return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
  };
  const auto collapse = [&](const auto& self, std::int32_t root) -> std::int32_t {
    std::int32_t kids[4];
    int nk = 0;
    const BNode& r = bn[static_cast<std::size_t>(root)];
    if (r.tri >= 0) {
      kids[nk++] = root;
    } else {
      kids[nk++] = r.left;
      kids[nk++] = r.right;
    }
    while (nk < 4) {
      int pick = -1;
      for (int k = 0; k < nk; ++k) {
        if (bn[static_cast<std::size_t>(kids[k])].tri < 0 && (pick < 0 || area(kids[k]) > area(kids[pick]))) pick = k;
      }
      if (pick < 0) break;
      const BNode& x = bn[static_cast<std::size_t>(kids[pick])];
      kids[pick] = x.left;
      kids[nk++] = x.right;
    }
    const auto id = static_cast<std::int32_t>(s.nodes_.size());
    {
      Node& n = s.nodes_.emplace_back();  // (valid until the recursion below grows the vector)
      for (int k = 0; k < 4; ++k) {
        for (int a = 0; a < 3; ++a) {
          n.lo[a][k] = k < nk ? bn[static_cast<std::size_t>(kids[k])].lo[a] : std::numeric_limits<float>::infinity();
          n.hi[a][k] = k < nk ? bn[static_cast<std::size_t>(kids[k])].hi[a] : -std::numeric_limits<float>::infinity();
        }
        n.child[k] = -1;  // empty (its box is infinitely far, so it is never taken)
      }
    }
    for (int k = 0; k < nk; ++k) {
      const BNode& x = bn[static_cast<std::size_t>(kids[k])];
      std::int32_t c;
      if (x.tri >= 0) {
        const auto t = static_cast<std::int32_t>(s.source_.size());
        const std::int32_t m = tris[static_cast<std::size_t>(x.tri)];
        s.source_.push_back(m);
        for (int v = 0; v < 3; ++v) {
          for (int a = 0; a < 3; ++a) s.corners_.push_back(mesh.positions(a, mesh.triangles(v, m)));
        }
        c = ~t;
      } else {
        c = self(self, kids[k]);
      }
      s.nodes_[static_cast<std::size_t>(id)].child[k] = c;  // (the vector may have grown: index again)
    }
    return id;
  };
  collapse(collapse, 0);
  return s;
}

void SurfaceIndex::test_triangle(const Vector3d& p, std::int32_t t, double& best2, ClosestPoint& best) const {
  const float* f = corners_.data() + 9 * static_cast<std::size_t>(t);
  const double a[3] = {f[0], f[1], f[2]}, b[3] = {f[3], f[4], f[5]}, c[3] = {f[6], f[7], f[8]};
  double q[3], w[3];
  const double d2 = closest_on_triangle(p.data(), a, b, c, q, w);
  if (d2 < best2) {
    best2 = d2;
    best.triangle = source_[static_cast<std::size_t>(t)];
    best.barycentric = Vector3d(w[0], w[1], w[2]);
    best.point = Vector3d(q[0], q[1], q[2]);
  }
}

ClosestPoint SurfaceIndex::closest(const Vector3d& p, double max_distance) const {
  ClosestPoint best;
  best.distance = std::numeric_limits<double>::infinity();
  if (!p.allFinite()) return best;  // no surface point is at a finite distance
  // Only what is strictly nearer than sqrt(best2) is taken: a finite radius starts one ulp above its
  // square, so a surface exactly at max_distance is found.
  const double bound = max_distance * max_distance;
  double best2 = std::isinf(bound) ? bound : std::nextafter(bound, std::numeric_limits<double>::infinity());
  // Depth first with the squared box distance kept on the stack; a node no nearer than the best found so
  // far is skipped. Each node pops one entry and pushes at most four, and the depth is that of the binary
  // hierarchy (below 32 for median splits of fewer than 2³¹ triangles), so 3 · 32 + 1 entries suffice.
  struct Entry {
    std::int32_t node;
    double d2;
  };
  constexpr int kStack = 128;
  Entry stack[kStack];
  int top = 0;
  stack[top++] = {0, 0.0};
  while (top > 0) {
    const Entry e = stack[--top];
    if (!(e.d2 < best2)) continue;
    const Node& n = nodes_[static_cast<std::size_t>(e.node)];
    double d[4];
    box_distances(n.lo, n.hi, p.data(), d);
    // The nearest child first: a triangle tested now, a node pushed last (so searched next); the other
    // children in slot order, triangles tested now, nodes pushed. (Sorting all four cost more than it
    // saved: a sibling popped later is mostly skipped by its stored distance.)
    int near = 0;
    for (int k = 1; k < 4; ++k) near = d[k] < d[near] ? k : near;
    if (n.child[near] < 0 && d[near] < best2) test_triangle(p, ~n.child[near], best2, best);
    for (int k = 0; k < 4; ++k) {
      if (k == near || !(d[k] < best2)) continue;
      if (n.child[k] < 0) {
        test_triangle(p, ~n.child[k], best2, best);
      } else {
        stack[top++] = {n.child[k], d[k]};
      }
    }
    if (n.child[near] >= 0 && d[near] < best2) stack[top++] = {n.child[near], d[near]};
  }
  if (best.triangle < 0) return best;  // nothing within max_distance: triangle −1, distance +inf
  best.distance = std::sqrt(best2);
  return best;
}

}  // namespace rmorph::mesh
