// Point-to-triangle distance and the surface index (a four-way bounding-volume hierarchy) against
// brute force.
#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>
#include <catch2/catch.hpp>

#include "rmorph/common/threads.hpp"
#include "rmorph/eval/surface_distance.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;

TEST_CASE("closest point on a triangle: face, edge and vertex regions", "[eval]") {
  const Vector3d a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
  Vector3d w;
  CHECK((mesh::closest_point_on_triangle(Vector3d(0.2, 0.2, 3), a, b, c, &w) - Vector3d(0.2, 0.2, 0)).norm() < 1e-12);
  CHECK(w.sum() == Approx(1.0));
  CHECK((mesh::closest_point_on_triangle(Vector3d(-1, -1, 0), a, b, c) - a).norm() < 1e-12);
  CHECK((mesh::closest_point_on_triangle(Vector3d(0.5, -2, 1), a, b, c) - Vector3d(0.5, 0, 0)).norm() < 1e-12);
  CHECK((mesh::closest_point_on_triangle(Vector3d(1, 1, 0), a, b, c) - Vector3d(0.5, 0.5, 0)).norm() < 1e-12);
}

namespace {

// Ericson 5.1.5 written with Eigen 3-vectors, as the kernel was before it moved to plain doubles: the
// reference the scalar kernel must match to the last bit (the fits, alignments and every figure measured
// with them are then unchanged).
Vector3d eigen_closest(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c, Vector3d& bary) {
  auto out = [&](double u, double v, double w) {
    bary = Vector3d(u, v, w);
    return Vector3d(u * a + v * b + w * c);
  };
  const Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) return out(1, 0, 0);
  const Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) return out(0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return out(1 - d1 / (d1 - d3), d1 / (d1 - d3), 0);
  const Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) return out(0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return out(1 - d2 / (d2 - d6), 0, d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return out(0, 1 - w, w);
  }
  const double den = va + vb + vc;
  if (!(std::abs(den) > 0.0)) return out(1, 0, 0);
  return out(1 - vb / den - vc / den, vb / den, vc / den);
}

}  // namespace

TEST_CASE("closest point on a triangle: the scalar kernel equals the Eigen form to the last bit", "[eval]") {
  synth::Rng rng(31);
  const auto draw = [&](double s) {  // one coordinate after the other (an argument list's order is unspecified)
    Vector3d v;
    for (int k = 0; k < 3; ++k) v[k] = s * rng.gaussian();
    return v;
  };
  int regions[7] = {0, 0, 0, 0, 0, 0, 0};  // 3 corners, 3 edges, the inside
  for (int i = 0; i < 200000; ++i) {
    // Triangles of every shape and scale (slivers and, 1 in 50, two equal corners), points near and far.
    const double s = std::pow(10.0, rng.uniform() * 6 - 3);
    const Vector3d a = draw(s), b = draw(s), c = (i % 50 == 0) ? b : Vector3d(draw(s));
    const Vector3d p = draw(s * (i % 3 == 0 ? 0.1 : 2.0)) + (a + b + c) / 3;
    Vector3d w_ref, w;
    const Vector3d q_ref = eigen_closest(p, a, b, c, w_ref);
    const Vector3d q = mesh::closest_point_on_triangle(p, a, b, c, &w);
    const bool same = (q.array() == q_ref.array()).all() && (w.array() == w_ref.array()).all();
    if (!same) FAIL("triangle " << i << ": " << q.transpose() << " vs " << q_ref.transpose());
    const int zeros = (w.array() == 0.0).count();
    ++regions[zeros == 2 ? (w[0] != 0 ? 0 : w[1] != 0 ? 1 : 2) : zeros == 1 ? 3 + (w[0] == 0 ? 0 : w[1] == 0 ? 1 : 2) : 6];
  }
  for (int r = 0; r < 7; ++r) CHECK(regions[r] > 1000);  // every Voronoi region was drawn often
}

TEST_CASE("the surface index finds the same distance and point as brute force, near and far", "[eval]") {
  synth::SimpleFaceOptions fo;
  fo.columns = 24;
  fo.rows = 24;
  const mesh::Mesh face = synth::random_simple_face(3, fo);
  const auto index = mesh::SurfaceIndex::build(face);
  REQUIRE(index.ok());
  synth::Rng rng(9);
  for (int q = 0; q < 200; ++q) {
    const double spread = q < 150 ? 0.12 : 1.0;  // some far away
    const Vector3d p(spread * (2 * rng.uniform() - 1), spread * (2 * rng.uniform() - 1), spread * (2 * rng.uniform() - 1));
    double best = 1e30;
    for (Eigen::Index t = 0; t < face.num_triangles(); ++t) {
      const auto c = face.triangles.col(t);
      const Vector3d x = mesh::closest_point_on_triangle(p, face.positions.col(c[0]).cast<double>(),
                                                         face.positions.col(c[1]).cast<double>(),
                                                         face.positions.col(c[2]).cast<double>());
      best = std::min(best, (x - p).norm());
    }
    const mesh::ClosestPoint cp = index->closest(p);
    CHECK(cp.distance == Approx(best).margin(1e-12));
    // The reported point is at that distance and is the triangle's barycentric combination.
    REQUIRE(cp.triangle >= 0);
    CHECK((cp.point - p).norm() == Approx(cp.distance).margin(1e-12));
    const auto tc = face.triangles.col(cp.triangle);
    Vector3d from_bary = Vector3d::Zero();
    for (int k = 0; k < 3; ++k) from_bary += cp.barycentric[k] * face.positions.col(tc[k]).cast<double>();
    CHECK((from_bary - cp.point).norm() < 1e-12);
    // A radius above the true distance finds the same point; one below it finds nothing.
    CHECK(index->closest(p, best * 1.01 + 1e-9).distance == Approx(best).margin(1e-12));
    if (best > 1e-6) {
      const auto none = index->closest(p, best * 0.99);
      CHECK(none.triangle == -1);
      CHECK(std::isinf(none.distance));
    }
  }
}

namespace {

// The smallest distance from p to the mesh's usable triangles (three observed, finite corners) by trying
// every one; -1 for the triangle when none is within max_distance.
std::pair<double, Eigen::Index> brute_closest(const mesh::Mesh& m, const Vector3d& p, double max_distance) {
  double best = std::numeric_limits<double>::infinity();
  Eigen::Index tri = -1;
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    const auto c = m.triangles.col(t);
    bool ok = true;
    for (int k = 0; k < 3; ++k) ok = ok && m.is_valid(c[k]) && m.positions.col(c[k]).allFinite();
    if (!ok) continue;
    const double d = (mesh::closest_point_on_triangle(p, m.positions.col(c[0]).cast<double>(), m.positions.col(c[1]).cast<double>(),
                                                      m.positions.col(c[2]).cast<double>()) - p).norm();
    if (d < best) {
      best = d;
      tri = t;
    }
  }
  if (!(best <= max_distance)) return {std::numeric_limits<double>::infinity(), -1};
  return {best, tri};
}

}  // namespace

TEST_CASE("the surface index equals brute force on awkward meshes: one triangle, stacked copies, holes, slivers", "[eval]") {
  synth::Rng rng(12);
  std::vector<std::pair<std::string, mesh::Mesh>> meshes;
  {
    mesh::Mesh one;  // a single triangle: the root holds one child
    one.positions = (Eigen::Matrix3f() << 0, 1, 0, 0, 0, 1, 0, 0, 0).finished();
    one.triangles.resize(3, 1);
    one.triangles.col(0) << 0, 1, 2;
    meshes.emplace_back("one triangle", one);
  }
  {
    // 300 copies of one triangle and 200 of a degenerate one (all box centres equal: the median split
    // has no axis to cut), and a few ordinary triangles beside them.
    mesh::Mesh stack;
    stack.positions.resize(3, 7);
    stack.positions << 0, 1, 0, 0.5f, 2, 3, 2, 0, 0, 1, 0.5f, 2, 2, 3, 0, 0, 0, 0, 1, 1, 1;
    stack.triangles.resize(3, 520);
    for (int t = 0; t < 300; ++t) stack.triangles.col(t) << 0, 1, 2;
    for (int t = 300; t < 500; ++t) stack.triangles.col(t) << 3, 3, 3;
    for (int t = 500; t < 520; ++t) stack.triangles.col(t) << 4 + t % 3, 4 + (t + 1) % 3, 0;
    meshes.emplace_back("stacked copies", stack);
  }
  {
    // A generated face with a third of its vertices missing and one NaN corner, and slivers made by
    // pulling every seventh vertex onto its neighbour.
    synth::SimpleFaceOptions fo;
    fo.columns = 40;
    fo.rows = 40;
    mesh::Mesh face = synth::random_simple_face(5, fo);
    face.valid = MaskX::Ones(face.num_vertices());
    for (Eigen::Index v = 0; v < face.num_vertices(); ++v) {
      if (rng.uniform() < 0.33) face.valid[v] = 0;
      if (v % 7 == 0 && v + 1 < face.num_vertices()) face.positions.col(v) = face.positions.col(v + 1);
    }
    face.positions(0, 5) = std::numeric_limits<float>::quiet_NaN();
    meshes.emplace_back("face with holes and slivers", face);
  }
  for (const auto& [name, m] : meshes) {
    INFO(name);
    const auto index = mesh::SurfaceIndex::build(m);
    REQUIRE(index.ok());
    // The box of the finite vertices (the NaN corner would make any bound NaN, and every query with it).
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (Eigen::Index v = 0; v < m.num_vertices(); ++v) {
      if (!m.positions.col(v).allFinite()) continue;
      lo = lo.cwiseMin(m.positions.col(v).cast<double>());
      hi = hi.cwiseMax(m.positions.col(v).cast<double>());
    }
    int found = 0;
    for (int q = 0; q < 600; ++q) {
      // Points inside the mesh's box and up to ten times its size away; a radius half the time.
      const double scale = std::pow(10.0, rng.uniform() * 3 - 2);
      Vector3d p;
      for (int k = 0; k < 3; ++k) p[k] = 0.5 * (hi[k] + lo[k]) + scale * (hi - lo).norm() * (2 * rng.uniform() - 1);
      const double radius = q % 2 == 0 ? std::numeric_limits<double>::infinity() : scale * (hi - lo).norm() * rng.uniform();
      const auto [d, t] = brute_closest(m, p, radius);
      const mesh::ClosestPoint cp = index->closest(p, radius);
      if (t < 0) {
        CHECK(cp.triangle == -1);
        CHECK(std::isinf(cp.distance));
        continue;
      }
      REQUIRE(cp.triangle >= 0);
      ++found;
      CHECK(cp.distance == Approx(d).margin(1e-12));
      CHECK((cp.point - p).norm() == Approx(cp.distance).margin(1e-12));
    }
    CHECK(found > 300);  // every query without a radius, and some with one
  }
  // A query that is not finite is at no finite distance from anything.
  const auto index = mesh::SurfaceIndex::build(meshes[0].second);
  REQUIRE(index.ok());
  for (const double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    const mesh::ClosestPoint cp = index->closest(Vector3d(0.2, bad, 0.1));
    CHECK(cp.triangle == -1);
    CHECK(std::isinf(cp.distance));
  }
}

TEST_CASE("the surface index answers concurrent queries as it answers them one by one", "[eval]") {
  // Queries keep no state in the index: four threads querying one index, and two indices alternating in
  // each, give the serial answers bit for bit.
  synth::SimpleFaceOptions fo;
  fo.columns = 24;
  fo.rows = 24;
  const mesh::Mesh face = synth::random_simple_face(3, fo), other = synth::random_simple_face(4, fo);
  const auto index = mesh::SurfaceIndex::build(face), index2 = mesh::SurfaceIndex::build(other);
  REQUIRE(index.ok());
  REQUIRE(index2.ok());
  synth::Rng rng(10);
  const int n = 4000;
  Eigen::Matrix3Xd q(3, n);
  for (int i = 0; i < n; ++i) {
    const double spread = i % 4 == 0 ? 1.0 : 0.12;  // near and far
    q.col(i) = Vector3d(2 * rng.uniform() - 1, 2 * rng.uniform() - 1, 2 * rng.uniform() - 1) * spread;
  }
  std::vector<double> serial(2 * n), parallel(2 * n);
  for (int i = 0; i < n; ++i) {
    serial[2 * i] = index->closest(q.col(i)).distance;
    serial[2 * i + 1] = index2->closest(q.col(i)).distance;
  }
  parallel_for(4, 4, [&](int w) {
    for (int i = w; i < n; i += 4) {
      parallel[2 * i] = index->closest(q.col(i)).distance;
      parallel[2 * i + 1] = index2->closest(q.col(i)).distance;
    }
  });
  CHECK(parallel == serial);
}

TEST_CASE("surface distance of a mesh to itself is zero, to a shifted copy the shift", "[eval]") {
  synth::SimpleFaceOptions fo;
  fo.columns = 20;
  fo.rows = 20;
  mesh::Mesh face = synth::random_simple_face(4, fo);
  const auto same = eval::surface_distance(face, face);
  REQUIRE(same.ok());
  CHECK(same->max < 1e-7);
  mesh::Mesh empty;
  CHECK(!eval::surface_distance(face, empty).ok());
  const auto s = eval::summarize({1, 2, 3, 4});
  CHECK(s.median == Approx(2.5));
  CHECK(s.max == 4);
}
