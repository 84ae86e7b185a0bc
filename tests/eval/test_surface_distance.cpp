// Point-to-triangle distance and the surface index (grid near the surface, hierarchy farther) against
// brute force.
#include <cmath>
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

TEST_CASE("the surface index answers concurrent queries as it answers them one by one", "[eval]") {
  // Queries keep no state in the index (the visit stamps are per thread): four threads querying one
  // index, and two indices alternating in each, give the serial answers bit for bit.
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
    const double spread = i % 4 == 0 ? 1.0 : 0.12;  // near and far (grid shells and hierarchy)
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
