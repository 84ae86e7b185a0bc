// Mesh validation and differential quantities, checked against closed forms.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "rmorph/mesh/mesh.hpp"
#include "rmorph/mesh/submesh.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;
using mesh::Mesh;

namespace {
/// A unit square in the z = 0 plane, two CCW triangles seen from +z.
Mesh square() {
  Mesh m;
  m.positions.resize(3, 4);
  m.positions << 0, 1, 1, 0,  //
      0, 0, 1, 1,             //
      0, 0, 0, 0;
  m.triangles.resize(3, 2);
  m.triangles << 0, 0,  //
      1, 2,             //
      2, 3;
  return m;
}

/// An axis-aligned box [0,a]×[0,b]×[0,c] with outward CCW triangles.
Mesh box(float a, float b, float c) {
  Mesh m;
  m.positions.resize(3, 8);
  for (int i = 0; i < 8; ++i) m.positions.col(i) = Vector3f((i & 1) ? a : 0.f, (i & 2) ? b : 0.f, (i & 4) ? c : 0.f);
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  m.triangles.resize(3, 12);
  for (int q = 0; q < 6; ++q) {
    m.triangles.col(2 * q) << quads[q][0], quads[q][1], quads[q][2];
    m.triangles.col(2 * q + 1) << quads[q][0], quads[q][2], quads[q][3];
  }
  return m;
}
}  // namespace

TEST_CASE("validate accepts good meshes", "[mesh]") {
  CHECK(mesh::validate(square()).ok());
  CHECK(mesh::validate(box(1, 2, 3)).ok());
  CHECK(mesh::validate(synth::random_simple_face(5)).ok());
}

TEST_CASE("validate names the element at fault", "[mesh]") {
  Mesh m = square();
  SECTION("empty") {
    CHECK(mesh::validate(Mesh{}).message() == "the mesh is empty (no vertices)");
  }
  SECTION("NaN at an observed vertex, accepted at a missing one") {
    m.positions(1, 2) = std::numeric_limits<float>::quiet_NaN();
    const Status s = mesh::validate(m);
    CHECK(s.code() == StatusCode::kInvalidData);
    CHECK(s.message() == "vertex 2 has a NaN coordinate");
    m.valid = MaskX::Ones(4);
    m.valid[2] = 0;
    CHECK(mesh::validate(m).ok());
  }
  SECTION("infinite colour") {
    m.colors = Matrix3Xf::Constant(3, 4, 0.5f);
    m.colors(0, 3) = std::numeric_limits<float>::infinity();
    CHECK(mesh::validate(m).message() == "vertex 3 has an infinite colour");
  }
  SECTION("index out of range") {
    m.triangles(2, 1) = 9;
    CHECK(mesh::validate(m).message() == "triangle 1 refers to vertex 9 but the mesh has 4 vertices");
    m.triangles(2, 1) = -1;
    CHECK(mesh::validate(m).message() == "triangle 1 refers to vertex -1 but the mesh has 4 vertices");
  }
  SECTION("degenerate and duplicate triangles") {
    m.triangles.col(1) << 0, 2, 2;
    CHECK(mesh::validate(m).message() == "triangle 1 is degenerate (vertices 0, 2, 2)");
    m.triangles.col(1) << 2, 0, 1;  // same vertices as triangle 0, rotated
    CHECK(mesh::validate(m).message() == "triangle 1 repeats an earlier triangle (vertices 0, 1, 2)");
    // Several repetitions: the earliest repeating triangle is named.
    Mesh many = box(1, 1, 1);
    many.triangles.conservativeResize(3, 15);
    many.triangles.col(12) = many.triangles.col(7);
    many.triangles.col(13) = many.triangles.col(3);
    many.triangles.col(14) = many.triangles.col(3);
    CHECK(mesh::validate(many).message().rfind("triangle 12 repeats", 0) == 0);
    mesh::ValidateOptions lenient;
    lenient.reject_duplicate_triangles = false;
    CHECK(mesh::validate(m, lenient).ok());
  }
  SECTION("zero area only when asked") {
    m.positions.col(3) = Vector3f(2, 0, 0);  // triangle 1 = (0, 2, 3): (0,0) (1,1) (2,0) — not zero
    m.positions.col(2) = Vector3f(1, 0, 0);  // now (0, 2, 3) are collinear on the x axis
    CHECK(mesh::validate(m).ok());
    mesh::ValidateOptions strict;
    strict.reject_zero_area = true;
    CHECK(mesh::validate(m, strict).message() == "triangle 0 has zero area");
  }
  SECTION("sizes that do not match") {
    m.colors = Matrix3Xf::Zero(3, 3);
    CHECK(mesh::validate(m).message() == "the mesh has 4 vertices but 3 colours");
    m.colors.resize(3, 0);
    m.valid = MaskX::Ones(5);
    CHECK(mesh::validate(m).message() == "the mesh has 4 vertices but 5 validity flags");
  }
  SECTION("no triangles") {
    m.triangles.resize(3, 0);
    CHECK_FALSE(mesh::validate(m).ok());
    mesh::ValidateOptions cloud;
    cloud.allow_empty_triangles = true;
    CHECK(mesh::validate(m, cloud).ok());
  }
}

TEST_CASE("areas, normals and bounds match closed forms", "[mesh]") {
  const Mesh b = box(1.0f, 2.0f, 3.0f);
  const VectorXd areas = mesh::triangle_areas(b);
  CHECK(areas.sum() == Approx(2.0 * (1 * 2 + 2 * 3 + 1 * 3)).epsilon(1e-12));
  // Every corner normal of a box points along its diagonal from the centre (area-weighted: the three faces
  // meeting at a corner contribute in proportion to their areas, so the normal is (±bc, ±ac, ±ab)).
  const Matrix3Xf n = mesh::vertex_normals(b);
  const Vector3d center(0.5, 1.0, 1.5);
  for (int i = 0; i < 8; ++i) {
    CHECK(n.col(i).norm() == Approx(1.0).epsilon(1e-6));
    CHECK(n.col(i).cast<double>().dot(b.positions.col(i).cast<double>() - center) > 0.0);  // outwards
  }
  const Matrix3Xf fn = mesh::face_normals(b);
  for (int t = 0; t < 12; ++t) {
    const Vector3d c = (b.positions.col(b.triangles(0, t)) + b.positions.col(b.triangles(1, t)) +
                        b.positions.col(b.triangles(2, t))).cast<double>() / 3.0;
    CHECK(fn.col(t).cast<double>().dot(c - center) > 0.0);
  }
  const mesh::Bounds bb = mesh::bounds(b);
  CHECK(bb.lo.isApprox(Vector3d::Zero()));
  CHECK(bb.hi.isApprox(Vector3d(1, 2, 3)));
  CHECK(bb.diagonal() == Approx(std::sqrt(14.0)));
}

TEST_CASE("normals and bounds skip missing vertices", "[mesh]") {
  Mesh m = square();
  m.positions.col(3) = Vector3f(100, 100, 100);
  m.valid = MaskX::Ones(4);
  m.valid[3] = 0;
  const mesh::Bounds bb = mesh::bounds(m);
  CHECK(bb.hi.isApprox(Vector3d(1, 1, 0)));
  const Matrix3Xf n = mesh::vertex_normals(m);
  CHECK(n.col(0).isApprox(Vector3f(0, 0, 1)));
  CHECK(n.col(3).isZero());  // only in triangle 1, which touches the missing vertex
  CHECK(m.num_valid() == 3);
}

TEST_CASE("the generated face is closed under the CCW convention: normals point outwards", "[mesh][synth]") {
  const Mesh face = synth::random_simple_face(11);
  const Matrix3Xf n = mesh::vertex_normals(face);
  int outward = 0;
  for (Eigen::Index i = 0; i < face.num_vertices(); ++i) {
    const Vector3f radial(face.positions(0, i), 0.0f, face.positions(2, i));
    outward += n.col(i).dot(radial) > 0.0f ? 1 : 0;
  }
  CHECK(outward > 0.97 * face.num_vertices());
}

TEST_CASE("keep_vertices: the kept vertices renumbered in order, the triangles between them, colours kept", "[mesh]") {
  // A 3 × 2 strip of vertices 0 1 2 / 3 4 5 and its four CCW triangles; vertex 4 is missing (mask).
  Mesh m;
  m.positions.resize(3, 6);
  m.positions << 0, 1, 2, 0, 1, 2,  //
      0, 0, 0, 1, 1, 1,             //
      0, 0, 0, 0, 0, 0;
  m.colors = Matrix3Xf::Zero(3, 6);
  for (Eigen::Index i = 0; i < 6; ++i) m.colors(0, i) = 0.1f * static_cast<float>(i);
  m.triangles.resize(3, 4);
  m.triangles << 0, 0, 1, 1,  //
      1, 4, 2, 5,             //
      4, 3, 5, 4;
  m.valid = MaskX::Ones(6);
  m.valid[4] = 0;
  // Keep everything but vertex 0: vertex 4 is dropped too (missing); only triangle 2 (1, 2, 5) survives.
  const std::vector<std::uint8_t> keep{0, 1, 1, 1, 1, 1};
  const auto part = mesh::keep_vertices(m, keep);
  REQUIRE(part.ok());
  REQUIRE(part->num_vertices() == 4);  // old 1, 2, 3, 5
  CHECK(!part->has_mask());
  CHECK(part->positions.col(0) == m.positions.col(1));
  CHECK(part->positions.col(1) == m.positions.col(2));
  CHECK(part->positions.col(2) == m.positions.col(3));
  CHECK(part->positions.col(3) == m.positions.col(5));
  CHECK(part->colors(0, 3) == m.colors(0, 5));
  REQUIRE(part->num_triangles() == 1);
  CHECK(part->triangles.col(0) == Eigen::Vector3i(0, 1, 3));  // (1, 2, 5) renumbered, same orientation
  CHECK(mesh::validate(*part).ok());
  // Keeping all of a mesh without a mask gives it back.
  Mesh whole = m;
  whole.valid.resize(0);
  const auto same = mesh::keep_vertices(whole, std::vector<std::uint8_t>(6, 1));
  REQUIRE(same.ok());
  CHECK(same->positions == whole.positions);
  CHECK(same->triangles == whole.triangles);
  CHECK(same->colors == whole.colors);
  // Nothing kept: an empty mesh; flags of another size: refused.
  CHECK(mesh::keep_vertices(m, std::vector<std::uint8_t>(6, 0))->num_vertices() == 0);
  const auto wrong = mesh::keep_vertices(m, std::vector<std::uint8_t>(5, 1));
  REQUIRE(!wrong.ok());
  CHECK(wrong.status().code() == StatusCode::kInvalidArgument);
  CHECK(wrong.status().message().find("5 flags for 6 vertices") != std::string::npos);
}
