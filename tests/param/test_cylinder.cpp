// Tests of the cylindrical parameterisation (core/src/param/cylinder.cpp, the paper's sec. 2.1): closed
// forms on a cylinder and a plane, triangles across the seam, layers, missing vertices, ψ⁻¹ at random
// sub-pixel positions against a brute-force search over all triangles, and the masks of synthetic scans.
#include <catch2/catch.hpp>

#include <cmath>
#include <functional>
#include <numbers>
#include <optional>
#include <random>

#include "rmorph/param/cylinder.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"

using namespace rmorph;
using param::CylImage;
using param::CylinderFrame;

namespace {

constexpr double kPi = std::numbers::pi;

/// A grid mesh over (φ, h): columns × rows vertices at φ ∈ [phi0, phi1], h ∈ [h0, h1], radius r(φ, h)
/// about the y axis, CCW seen from outside; `closed` joins the last column to the first (a full turn).
mesh::Mesh grid(int columns, int rows, double phi0, double phi1, double h0, double h1,
                const std::function<double(double, double)>& radius, bool closed = false) {
  mesh::Mesh m;
  m.positions.resize(3, columns * rows);
  m.colors.resize(3, columns * rows);
  const int steps = closed ? columns : columns - 1;
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < columns; ++i) {
      const double phi = phi0 + (phi1 - phi0) * i / steps, h = h0 + (h1 - h0) * j / (rows - 1);
      const double r = radius(phi, h);
      m.positions.col(j * columns + i) = Vector3f(static_cast<float>(r * std::sin(phi)), static_cast<float>(h),
                                                  static_cast<float>(r * std::cos(phi)));
      m.colors.col(j * columns + i) = Vector3f(static_cast<float>(0.5 + 0.1 * phi), static_cast<float>(0.3 + h), 0.25f);
    }
  }
  std::vector<Eigen::Vector3i> t;
  for (int j = 0; j + 1 < rows; ++j) {
    for (int i = 0; i < steps; ++i) {
      const int i1 = (i + 1) % columns;
      const int a = j * columns + i, b = j * columns + i1, c = (j + 1) * columns + i, d = (j + 1) * columns + i1;
      t.emplace_back(a, b, c);
      t.emplace_back(b, d, c);
    }
  }
  m.triangles.resize(3, static_cast<Eigen::Index>(t.size()));
  for (std::size_t k = 0; k < t.size(); ++k) m.triangles.col(static_cast<Eigen::Index>(k)) = t[k];
  return m;
}

/// Frame options: a w × h image about the given axis (x, z), with the given margin.
param::FrameOptions frame_options(int w, int h, std::optional<Eigen::Vector2d> axis, double margin = 0.02) {
  param::FrameOptions o;
  o.width = w;
  o.height = h;
  o.axis = axis;
  o.margin = margin;
  return o;
}

CylinderFrame frame(double phi_min, double phi_max, double h_min, double h_max, int w, int h) {
  CylinderFrame f;
  f.phi_min = phi_min;
  f.phi_max = phi_max;
  f.h_min = h_min;
  f.h_max = h_max;
  f.width = w;
  f.height = h;
  return f;
}

/// Brute force ψ⁻¹: over every triangle of the mesh, the largest-r one containing image position q.
std::optional<param::SurfacePoint> brute_inverse(const param::Parameterization& pz, const mesh::Mesh& m,
                                                 const Eigen::Vector2d& q) {
  std::optional<param::SurfacePoint> best;
  const Eigen::Matrix3Xd cc = param::cylinder_coordinates(m, pz.frame());
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    const auto p = pz.triangle_in_image(t, q);
    if (!p) continue;
    auto cr = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
      return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    };
    const double area = cr(p->col(0), p->col(1), p->col(2));
    const Vector3d l(cr(p->col(1), p->col(2), q) / area, cr(p->col(2), p->col(0), q) / area,
                     cr(p->col(0), p->col(1), q) / area);
    if (l.minCoeff() < -1e-9) continue;
    double r = 0;
    for (int k = 0; k < 3; ++k) r += l[k] * cc(2, m.triangles(k, t));
    if (!best || r > best->r) best = param::SurfacePoint{t, l, Vector3d::Zero(), r};
  }
  return best;
}

}  // namespace

TEST_CASE("cylinder frame conversions are inverse to each other", "[param]") {
  CylinderFrame f = frame(-2.0, 2.5, -0.1, 0.2, 300, 200);
  f.axis_x = 0.01;
  f.axis_z = -0.03;
  REQUIRE(param::validate(f).ok());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Vector3d p(u(rng), u(rng), u(rng));
    const param::CylCoord c = f.to_cylinder(p);
    CHECK((f.from_cylinder(c) - p).norm() < 1e-12);
    CHECK(c.phi >= 0.25 - kPi);
    CHECK(c.phi < 0.25 + kPi);
    CHECK(c.r == Approx(std::hypot(p.x() - 0.01, p.z() + 0.03)).epsilon(1e-14));
    const Eigen::Vector2d xy = f.to_image(c.phi, c.h);
    CHECK((f.from_image(xy) - Eigen::Vector2d(c.phi, c.h)).norm() < 1e-12);
  }
  // Pixel edges at the range ends; the row grows with decreasing h; φ = 0 is at the nose (+z).
  CHECK(f.to_image(-2.0, 0.2).isApprox(Eigen::Vector2d(-0.5, -0.5)));
  CHECK(f.to_image(2.5, -0.1).isApprox(Eigen::Vector2d(299.5, 199.5)));
  CHECK(std::abs(f.to_cylinder(Vector3d(0.01, 0, 1)).phi) < 1e-15);
  CHECK(f.to_cylinder(Vector3d(1.01, 0, -0.03)).phi == Approx(kPi / 2));

  CylinderFrame bad = f;
  bad.phi_max = bad.phi_min + 7.0;
  CHECK(param::validate(bad).code() == StatusCode::kInvalidArgument);
  bad = f;
  bad.width = 0;
  CHECK(param::validate(bad).code() == StatusCode::kInvalidArgument);
  bad = f;
  bad.h_max = std::nan("");
  CHECK(param::validate(bad).code() == StatusCode::kInvalidArgument);
}

TEST_CASE("a cylinder rasterises to its closed-form r, colour and coverage", "[param]") {
  const double R = 0.09, a = 1.2;
  const mesh::Mesh m = grid(61, 41, -a, a, -0.1, 0.1, [&](double, double) { return R; });
  const CylinderFrame f = frame(-1.5, 1.5, -0.12, 0.12, 128, 96);
  auto ci = param::rasterize(m, f);
  REQUIRE(ci.ok());
  int covered = 0;
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) {
      const Eigen::Vector2d ph = f.from_image(Eigen::Vector2d(x, y));
      const bool inside = std::abs(ph.x()) <= a && std::abs(ph.y()) <= 0.1;
      const bool strictly = std::abs(ph.x()) < a - 1e-6 && std::abs(ph.y()) < 0.1 - 1e-6;
      const bool cov = ci->image.covered(y, x);
      if (strictly) CHECK(cov);
      if (!inside) CHECK_FALSE(cov);
      if (!cov) {
        CHECK(ci->triangle[static_cast<std::size_t>(y * f.width + x)] == -1);
        CHECK(ci->image.at(0, y, x) == 0.0f);
        continue;
      }
      ++covered;
      // r and the colours (linear in φ and h at the vertices) are reproduced exactly by interpolation.
      CHECK(ci->image.at(CylImage::kR, y, x) == Approx(R).epsilon(1e-6));
      CHECK(ci->image.at(CylImage::kRed, y, x) == Approx(0.5 + 0.1 * ph.x()).margin(1e-5));
      CHECK(ci->image.at(CylImage::kGreen, y, x) == Approx(0.3 + ph.y()).margin(1e-5));
      CHECK(ci->image.at(CylImage::kBlue, y, x) == Approx(0.25).margin(1e-6));
      const Vector3f b = ci->barycentric.col(y * f.width + x);
      CHECK(b.minCoeff() >= 0.0f);
      CHECK(b.sum() == Approx(1.0).epsilon(1e-6));
    }
  }
  CHECK(covered > 4000);
}

TEST_CASE("a plane z = z0 rasterises to r = z0 / cos φ and ψ⁻¹ lands on it", "[param]") {
  const double z0 = 0.1;
  // Vertices on the plane: r(φ) = z0 / cos φ over φ ∈ [−π/4, π/4].
  const mesh::Mesh m = grid(121, 61, -kPi / 4, kPi / 4, -0.05, 0.05, [&](double phi, double) { return z0 / std::cos(phi); });
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i) REQUIRE(std::abs(m.positions(2, i) - z0) < 1e-6);
  const CylinderFrame f = frame(-0.8, 0.8, -0.06, 0.06, 160, 120);
  auto pz = param::Parameterization::build(m, f);
  REQUIRE(pz.ok());
  // Linear interpolation of the convex 1/cos between vertices Δφ = π/240 apart: error <= Δφ²/8 · max (z0/cos)''
  // (= z0 · 3√2 at π/4), about 2.3e-5 · 0.1.
  const double dphi = kPi / 2 / 120, bound = dphi * dphi / 8 * z0 * 3 * std::sqrt(2.0) + 1e-6;
  int n = 0;
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) {
      if (!pz->image().covered(y, x)) continue;
      const double phi = f.from_image(Eigen::Vector2d(x, y)).x();
      CHECK(std::abs(pz->image().at(0, y, x) - z0 / std::cos(phi)) <= bound);
      ++n;
    }
  }
  CHECK(n > 8000);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> ux(0, 159), uy(0, 119);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector2d q(ux(rng), uy(rng));
    const auto sp = pz->inverse(q);
    const Eigen::Vector2d ph = f.from_image(q);
    const bool inside = std::abs(ph.x()) < kPi / 4 - 1e-6 && std::abs(ph.y()) < 0.05 - 1e-6;
    if (!inside) continue;
    REQUIRE(sp);
    CHECK(std::abs(sp->point.z() - z0) < 1e-6);
    CHECK(std::abs(sp->point.y() - ph.y()) < 1e-7);
    // φ of a chord point against the interpolated φ: x = z0 tan φ is linear on the chord, so the
    // difference is at most about Δφ²/8 · (tan)''/(tan)' <= Δφ²/4 (4.3e-5 rad here).
    CHECK(std::abs(std::atan2(sp->point.x(), sp->point.z()) - ph.x()) < dphi * dphi / 4 + 1e-6);
  }
}

TEST_CASE("ψ⁻¹ at random sub-pixel positions is exact on the triangle and matches a brute-force search", "[param]") {
  // A bumpy partial head: r varies with φ and h, so the triangles are not all alike.
  const mesh::Mesh m = grid(40, 30, -1.6, 1.6, -0.1, 0.12,
                            [](double phi, double h) { return 0.08 + 0.01 * std::cos(3 * phi) + 0.02 * h + 0.005 * std::sin(40 * h); });
  auto fr = param::frame_from_mesh(m, frame_options(96, 80, Eigen::Vector2d(0, 0)));
  REQUIRE(fr.ok());
  auto pz = param::Parameterization::build(m, *fr);
  REQUIRE(pz.ok());
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ux(-0.5, 95.5), uy(-0.5, 79.5);
  double worst_x = 0, worst_y = 0;
  int found = 0;
  for (int i = 0; i < 600; ++i) {
    const Eigen::Vector2d q(ux(rng), uy(rng));
    const auto sp = pz->inverse(q);
    const auto bf = brute_inverse(*pz, m, q);
    REQUIRE(sp.has_value() == bf.has_value());
    if (!sp) continue;
    ++found;
    CHECK(sp->triangle == bf->triangle);
    CHECK(sp->barycentric.minCoeff() >= 0.0);
    CHECK(sp->barycentric.sum() == Approx(1.0).epsilon(1e-12));
    // The barycentrics reproduce the position in the image plane exactly.
    const auto tri = pz->triangle_in_image(sp->triangle, q);
    REQUIRE(tri);
    CHECK((*tri * sp->barycentric - q).norm() < 1e-9);
    // The point lies on the triangle: the same barycentrics of its corners.
    Vector3d x = Vector3d::Zero();
    for (int k = 0; k < 3; ++k) x += sp->barycentric[k] * m.positions.col(m.triangles(k, sp->triangle)).cast<double>();
    CHECK((x - sp->point).norm() < 1e-12);
    // Its projection is the position: h exactly, φ up to the chord–arc difference of the triangle.
    const Eigen::Vector2d back = fr->project(sp->point);
    worst_x = std::max(worst_x, std::abs(back.x() - q.x()));
    worst_y = std::max(worst_y, std::abs(back.y() - q.y()));
  }
  CHECK(found > 300);
  INFO("largest projection error: x " << worst_x << " px, y " << worst_y << " px");
  CHECK(worst_y < 1e-5);
  // The chord–arc difference: for corners Δφ = 0.08 rad apart with r changing by up to 3 %, about
  // Δφ · (Δr / r) / 4 = 6e-4 rad, 0.02 px at 0.035 rad per column; 0.05 px allowed.
  CHECK(worst_x < 0.05);
  CHECK(pz->inverse(Eigen::Vector2d(1e6, 3)) == std::nullopt);
  CHECK(pz->inverse(Eigen::Vector2d(std::nan(""), 3)) == std::nullopt);
}

TEST_CASE("triangles across the seam are drawn on both sides, and a frame centred at the back keeps them whole", "[param]") {
  // A full turn, columns δ = 2π/48 apart from −π + δ/2: the closing column of triangles spans φ from π − δ/2
  // to π + δ/2, across the seam of the frame [−π, π].
  const double R = 0.1;
  const mesh::Mesh full = grid(48, 20, -kPi + kPi / 48, kPi + kPi / 48, -0.1, 0.1, [&](double, double) { return R; }, true);
  const CylinderFrame f = frame(-kPi, kPi, -0.1, 0.1, 100, 40);
  auto pz = param::Parameterization::build(full, f);
  REQUIRE(pz.ok());
  for (int y = 1; y < f.height - 1; ++y) {
    for (int x = 0; x < f.width; ++x) {
      REQUIRE(pz->image().covered(y, x));
      CHECK(pz->image().at(0, y, x) == Approx(R).epsilon(1e-6));
    }
  }
  // The seam triangles are the last column: indices from 2·47 per row on.
  auto seam = [](std::int32_t t) { return t % (2 * 48) >= 2 * 47; };
  CHECK(seam(pz->cyl().triangle[static_cast<std::size_t>(20 * 100 + 0)]));
  CHECK(seam(pz->cyl().triangle[static_cast<std::size_t>(20 * 100 + 99)]));
  for (double x : {-0.45, -0.2, 99.3, 99.45}) {
    const auto sp = pz->inverse(Eigen::Vector2d(x, 20.3));
    REQUIRE(sp);
    CHECK(seam(static_cast<std::int32_t>(sp->triangle)));
    CHECK(std::abs(f.project(sp->point).x() - x) < 0.01);
  }
  // A patch around the back of the head: frame_from_mesh centres φ on π and the image has no gap.
  const mesh::Mesh back = grid(30, 10, kPi - 0.6, kPi + 0.6, 0.0, 0.05, [&](double, double) { return R; });
  auto fb = param::frame_from_mesh(back, frame_options(64, 16, Eigen::Vector2d(0, 0), 0.0));
  REQUIRE(fb.ok());
  CHECK(std::abs(std::abs(0.5 * (fb->phi_min + fb->phi_max)) - kPi) < 1e-6);
  CHECK(fb->phi_max - fb->phi_min == Approx(1.2).epsilon(1e-5));
  auto cb = param::rasterize(back, *fb);
  REQUIRE(cb.ok());
  for (int y = 1; y < 15; ++y)
    for (int x = 1; x < 63; ++x) CHECK(cb->image.covered(y, x));
}

TEST_CASE("of two layers the outermost wins, whatever the triangle order", "[param]") {
  const mesh::Mesh inner = grid(20, 10, -1.0, 1.0, -0.05, 0.05, [](double, double) { return 0.08; });
  const mesh::Mesh outer = grid(20, 10, -0.5, 0.5, -0.05, 0.05, [](double, double) { return 0.1; });
  auto join = [](const mesh::Mesh& a, const mesh::Mesh& b) {
    mesh::Mesh m;
    const Eigen::Index na = a.num_vertices();
    m.positions.resize(3, na + b.num_vertices());
    m.positions << a.positions, b.positions;
    m.colors.resize(3, na + b.num_vertices());
    m.colors << a.colors, b.colors;
    m.triangles.resize(3, a.num_triangles() + b.num_triangles());
    m.triangles << a.triangles, (b.triangles.array() + static_cast<std::int32_t>(na)).matrix();
    return m;
  };
  const CylinderFrame f = frame(-1.2, 1.2, -0.06, 0.06, 120, 24);
  for (const mesh::Mesh& m : {join(inner, outer), join(outer, inner)}) {
    auto pz = param::Parameterization::build(m, f);
    REQUIRE(pz.ok());
    for (int x = 0; x < f.width; ++x) {
      const double phi = f.from_image(Eigen::Vector2d(x, 12)).x();
      if (std::abs(phi) < 0.49) CHECK(pz->image().at(0, 12, x) == Approx(0.1).epsilon(1e-6));
      if (std::abs(phi) > 0.51 && std::abs(phi) < 0.99) CHECK(pz->image().at(0, 12, x) == Approx(0.08).epsilon(1e-6));
    }
    const auto sp = pz->inverse(Eigen::Vector2d(f.to_image(0.1, 0.01)));
    REQUIRE(sp);
    CHECK(sp->r == Approx(0.1).epsilon(1e-6));  // float32 positions
  }
}

TEST_CASE("triangles at missing vertices and degenerate ones are not drawn", "[param]") {
  mesh::Mesh m = grid(20, 20, -1.0, 1.0, -0.1, 0.1, [](double, double) { return 0.1; });
  m.valid = MaskX::Ones(m.num_vertices());
  const int missing = 10 * 20 + 10;
  m.valid[missing] = 0;
  m.positions.col(missing).setConstant(std::nanf(""));
  // A degenerate triangle (all corners at one point) appended over the hole.
  m.triangles.conservativeResize(3, m.num_triangles() + 1);
  m.triangles.col(m.num_triangles() - 1) = Eigen::Vector3i(missing + 1, missing + 1, missing + 1);
  const CylinderFrame f = frame(-1.1, 1.1, -0.11, 0.11, 88, 88);
  auto ci = param::rasterize(m, f);
  REQUIRE(ci.ok());
  int hole = 0;
  for (std::size_t i = 0; i < ci->triangle.size(); ++i) {
    const std::int32_t t = ci->triangle[i];
    if (t < 0) continue;
    for (int k = 0; k < 3; ++k) CHECK(m.triangles(k, t) != missing);
    CHECK(t != m.num_triangles() - 1);
  }
  // The pixel under the missing vertex's place (φ = 10/19·2 − 1, h = 0.1·(2·10/19 − 1)) is uncovered.
  const Eigen::Vector2d p = f.to_image(-1.0 + 2.0 * 10 / 19, -0.1 + 0.2 * 10 / 19);
  CHECK_FALSE(ci->image.covered(static_cast<int>(std::round(p.y())), static_cast<int>(std::round(p.x()))));
  for (std::uint8_t c : ci->image.mask) hole += c == 0;
  CHECK(hole > 0);
  mesh::Mesh bad = m;
  bad.triangles(0, 0) = 100000;
  CHECK(param::rasterize(bad, f).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("masks of synthetic scans follow their holes and match a brute-force coverage", "[param]") {
  const synth::FaceClass fc = *synth::procedural_face_class({.columns = 64, .rows = 64});
  auto fr = param::frame_from_mesh(fc.reference, frame_options(128, 128, Eigen::Vector2d(0, fc.axis_z)));
  REQUIRE(fr.ok());
  auto ref = param::rasterize(fc.reference, *fr);
  REQUIRE(ref.ok());
  std::size_t ref_cov = 0;
  for (std::uint8_t c : ref->image.mask) ref_cov += c;
  for (double missing : {0.0, 0.3}) {
    synth::ScanOptions o;
    o.min_vertices = o.max_vertices = 4000;
    o.missing = missing;
    o.noise_mm = 0.0;
    o.outlier_fraction = 0.0;
    auto scan = synth::make_scan(fc, o, 21);
    REQUIRE(scan.ok());
    // Back into the face frame (metres) with the true similarity.
    mesh::Mesh m = scan->mesh;
    for (Eigen::Index i = 0; i < m.num_vertices(); ++i) {
      const Vector3d x = m.positions.col(i).cast<double>() / scan->unit_factor;
      m.positions.col(i) = (scan->rotation.transpose() * (x - scan->translation) / scan->scale).cast<float>();
    }
    auto pz = param::Parameterization::build(m, *fr);
    REQUIRE(pz.ok());
    std::size_t cov = 0, both = 0;
    for (std::size_t i = 0; i < pz->image().mask.size(); ++i) {
      cov += pz->image().mask[i];
      both += pz->image().mask[i] & ref->image.mask[i];
    }
    const double frac = static_cast<double>(cov) / static_cast<double>(ref_cov);
    INFO("missing " << missing << ": covered " << cov << " of the reference's " << ref_cov << " pixels");
    CHECK(both >= cov * 98 / 100);  // the scan lies on the reference surface region
    if (missing == 0.0) CHECK(frac > 0.8);
    if (missing > 0.0) {
      CHECK(frac < 0.85);
      CHECK(frac > 0.45);
    }
    // Every pixel's record agrees with a brute-force search over all scan triangles (a sample of pixels).
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> u(0, 127);
    for (int k = 0; k < 150; ++k) {
      const int x = u(rng), y = u(rng);
      const auto bf = brute_inverse(*pz, m, Eigen::Vector2d(x, y));
      CHECK(pz->image().covered(y, x) == bf.has_value());
      if (bf) CHECK(pz->image().at(0, y, x) == Approx(bf->r).epsilon(1e-6));
    }
  }
}

TEST_CASE("frame_from_mesh finds the axis of a circular section and rejects bad input", "[param]") {
  // Vertices on a circle of radius 0.09 about (0.02, −0.05): Kåsa's fit recovers the centre.
  mesh::Mesh m = grid(30, 5, -1.5, 1.5, 0.0, 0.2, [](double, double) { return 0.09; });
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i) {
    m.positions(0, i) += 0.02f;
    m.positions(2, i) -= 0.05f;
  }
  auto f = param::frame_from_mesh(m);
  REQUIRE(f.ok());
  CHECK(f->axis_x == Approx(0.02).margin(1e-6));
  CHECK(f->axis_z == Approx(-0.05).margin(1e-6));
  CHECK(f->phi_min == Approx(-1.5 - 0.06).margin(1e-5));
  CHECK(f->phi_max == Approx(1.5 + 0.06).margin(1e-5));
  CHECK(f->h_min == Approx(-0.004).margin(1e-6));
  CHECK(f->h_max == Approx(0.204).margin(1e-6));
  CHECK(f->width == 256);
  const Eigen::Matrix2Xd p = param::project_vertices(m, *f);
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i) {
    CHECK(p.col(i).isApprox(f->project(m.positions.col(i).cast<double>())));
  }
  mesh::Mesh flat = m;
  flat.positions.row(1).setZero();
  CHECK(param::frame_from_mesh(flat).status().code() == StatusCode::kInvalidArgument);
  CHECK(param::frame_from_mesh(m, frame_options(0, 10, std::nullopt)).status().code() == StatusCode::kInvalidArgument);
  mesh::Mesh none = m;
  none.valid = MaskX::Zero(m.num_vertices());
  CHECK(param::frame_from_mesh(none).status().code() == StatusCode::kInvalidArgument);
}
