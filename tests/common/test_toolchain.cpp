// Guards against compiler faults that silently change numbers. clang 14 (Emscripten 3.1.6) with SIMD128
// and its SLP vectoriser computed an in-place 3×3 · 3 product `v = R * v` from lanes it had already
// overwritten (an error of centimetres in a test's bookkeeping of a turned scan); the wasm build turns
// the SLP vectoriser off (cmake/RmorphWarnings.cmake). These cases fail if it comes back, natively too.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <vector>

#include "rmorph/align/similarity.hpp"

namespace {

// Out of line, so the products are compiled as they are in the library, not folded into constants.
[[gnu::noinline]] void turn_in_place(Eigen::Vector3d& v, const Eigen::Matrix3d& r) { v = r * v; }
[[gnu::noinline]] void turn_members(rmorph::align::Similarity& s, const Eigen::Matrix3d& r) {
  s.rotation = r * s.rotation;
  s.translation = r * s.translation;
}
[[gnu::noinline]] Eigen::Vector3d turned(const Eigen::Matrix3d& r, const Eigen::Vector3d& v) { return r * v; }

/// An exact-arithmetic product for comparison (no Eigen expression involved).
Eigen::Vector3d by_hand(const Eigen::Matrix3d& r, const Eigen::Vector3d& v) {
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) out[i] = r(i, 0) * v[0] + r(i, 1) * v[1] + r(i, 2) * v[2];
  return out;
}

}  // namespace

TEST_CASE("in-place fixed-size products give the same numbers as written out (a clang SLP fault)", "[toolchain]") {
  // Runtime values (from a vector), so that nothing can be computed at compile time.
  const std::vector<double> seed{2.0, 1.0, 2.0, 3.0, 0.01, 0.02, -0.03};
  const Eigen::Matrix3d r(Eigen::AngleAxisd(seed[0], Eigen::Vector3d(seed[1], seed[2], seed[3]).normalized()));
  const Eigen::Vector3d v0(seed[4], seed[5], seed[6]);
  const Eigen::Vector3d expect = by_hand(r, v0);
  // Tolerance: a few ulps of the 0.04-sized result; the fault was off by 0.026.
  Eigen::Vector3d v = v0;
  turn_in_place(v, r);
  CHECK((v - expect).norm() < 1e-15);
  CHECK((turned(r, v0) - expect).norm() < 1e-15);
  rmorph::align::Similarity s;
  s.translation = v0;
  turn_members(s, r);
  CHECK((s.translation - expect).norm() < 1e-15);
  CHECK((s.rotation - r).norm() < 1e-15);
}
