// A head-and-shoulders scan for tests: a synth scan with a neck and shoulders appended, as real scanners
// capture them (test_fit.cpp, test_align.cpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>

#include "rmorph/mesh/mesh.hpp"
#include "rmorph/synth/scan.hpp"

namespace rmorph::test {

/// Appends a neck and shoulders below the face of `scan` (in its own frame and unit): a real scanner's
/// head-and-shoulders capture, much larger than the face (0.46 m wide, 0.3 m tall), so its centroid,
/// principal axes and extent are the body's rather than the face's. Built in the face frame (metres; y up,
/// the face towards +z) and mapped by the scan's true similarity: an elliptic tube of 40 rings × 96
/// vertices, radius 55 mm at the neck widening to 230 × 120 mm at the shoulders, in a skin colour.
inline mesh::Mesh with_shoulders(const synth::Scan& scan) {
  const Matrix3Xf& f = scan.face.positions;
  const double bottom = f.row(1).minCoeff(), cx = f.row(0).mean(), cz = f.row(2).mean() - 0.03;
  constexpr int kRings = 40, kAround = 96;
  mesh::Mesh out = scan.mesh;
  const Eigen::Index base = out.num_vertices();
  out.positions.conservativeResize(3, base + kRings * kAround);
  if (out.has_colors()) out.colors.conservativeResize(3, base + kRings * kAround);
  for (int j = 0; j < kRings; ++j) {
    const double t = j / double(kRings - 1), y = bottom + 0.02 - 0.3 * t;
    const double grow = std::clamp((t - 0.3) / 0.2, 0.0, 1.0);
    const double ax = 0.055 + (0.230 - 0.055) * grow, az = 0.055 + (0.120 - 0.055) * grow;
    for (int k = 0; k < kAround; ++k) {
      const double a = 2 * std::numbers::pi * k / kAround;
      const Vector3d x_face(cx + ax * std::sin(a), y, cz + az * std::cos(a));
      const Vector3d x = scan.unit_factor * (scan.scale * scan.rotation * x_face + scan.translation);
      out.positions.col(base + j * kAround + k) = x.cast<float>();
      if (out.has_colors()) out.colors.col(base + j * kAround + k) = Eigen::Vector3f(0.55f, 0.38f, 0.30f);
    }
  }
  const Eigen::Index tri0 = out.triangles.cols();
  out.triangles.conservativeResize(3, tri0 + 2 * (kRings - 1) * kAround);
  Eigen::Index t = tri0;
  for (int j = 0; j + 1 < kRings; ++j) {
    for (int k = 0; k < kAround; ++k) {
      const int a = static_cast<int>(base) + j * kAround + k, b = static_cast<int>(base) + j * kAround + (k + 1) % kAround;
      const int c = a + kAround, d = b + kAround;
      out.triangles.col(t++) = Eigen::Vector3i(a, c, b);
      out.triangles.col(t++) = Eigen::Vector3i(b, c, d);
    }
  }
  if (out.has_mask()) {
    out.valid.conservativeResize(out.num_vertices());
    out.valid.tail(kRings * kAround).setOnes();
  }
  return out;
}


}  // namespace rmorph::test
