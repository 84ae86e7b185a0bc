// The shape-only refinement (core/fit/refine): non-rigid ICP of an approximation onto a scan. Checked on
// surfaces whose answer is known: a rigid shift (a constant displacement costs the membrane nothing, so
// it is found exactly up to the tie μ = 1e-6 α), a bump the template lacks, a feature that moved
// sideways, a hole (its vertices stay missing), and bad input.
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "rmorph/fit/refine.hpp"
#include "rmorph/mesh/surface_index.hpp"

using namespace rmorph;

namespace {

constexpr double kMm = 0.001;  // the meshes are in millimetres: metres per unit

/// A regular grid of (cols × rows) vertices, `step` mm apart, centred on the origin, z = height(x, y);
/// `jitter` (fraction of the step) moves the samples in x and y deterministically, so that the scan has
/// its own tessellation.
template <class F>
mesh::Mesh grid(int cols, int rows, double step, F height, double jitter = 0.0) {
  mesh::Mesh m;
  m.positions.resize(3, static_cast<Eigen::Index>(cols) * rows);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const int i = r * cols + c;
      const double jx = jitter * step * std::sin(12.9898 * i), jy = jitter * step * std::cos(78.233 * i);
      const double x = (c - (cols - 1) / 2.0) * step + jx, y = (r - (rows - 1) / 2.0) * step + jy;
      m.positions.col(i) = Vector3f(static_cast<float>(x), static_cast<float>(y), static_cast<float>(height(x, y)));
    }
  }
  m.triangles.resize(3, static_cast<Eigen::Index>(cols - 1) * (rows - 1) * 2);
  Eigen::Index t = 0;
  for (int r = 0; r + 1 < rows; ++r) {
    for (int c = 0; c + 1 < cols; ++c) {
      const int a = r * cols + c, b = a + 1, d = a + cols, e = d + 1;
      m.triangles.col(t++) = Eigen::Vector3i(a, b, e);  // counter-clockwise seen from +z
      m.triangles.col(t++) = Eigen::Vector3i(a, e, d);
    }
  }
  return m;
}

double bump(double x, double y, double x0 = 0.0) {
  const double r2 = (x - x0) * (x - x0) + y * y;
  return 4.0 * std::exp(-r2 / (2.0 * 6.0 * 6.0));  // 4 mm high, σ 6 mm
}

}  // namespace

TEST_CASE("refine: a rigid shift is found exactly", "[fit][refine]") {
  const mesh::Mesh approx = grid(41, 41, 1.0, [](double, double) { return 0.0; });
  const mesh::Mesh scan = grid(61, 61, 0.8, [](double, double) { return 2.0; }, 0.2);  // 2 mm above, larger
  const auto r = fit::refine(approx, scan, kMm);
  REQUIRE(r.ok());
  CHECK(r->found_fraction == Approx(1.0));
  double worst = 0.0;
  for (Eigen::Index i = 0; i < approx.num_vertices(); ++i) {
    const Vector3d d = (r->deformed.positions.col(i) - approx.positions.col(i)).cast<double>();
    worst = std::max(worst, (d - Vector3d(0, 0, 2.0)).norm());
  }
  CHECK(worst < 0.01);  // mm; the tie μ = 1e-6 α pulls back by at most 1.6e-3 × 2 mm, and only at the stiffest stage
  CHECK(r->rms_mm < 0.01);  // the solves stop at a relative residual of 1e-2

  // Only the half x > 0 may be pulled: the other half follows the membrane (the shift costs it nothing)
  // and stays out of the correspondence.
  mesh::Mesh half = approx;
  half.valid = MaskX::Zero(approx.num_vertices());
  for (Eigen::Index i = 0; i < approx.num_vertices(); ++i) half.valid[i] = approx.positions(0, i) > 0 ? 1 : 0;
  const auto h = fit::refine(half, scan, kMm);
  REQUIRE(h.ok());
  int claimed_masked = 0;
  double worst_masked = 0.0;
  for (Eigen::Index i = 0; i < approx.num_vertices(); ++i) {
    if (half.valid[i]) continue;
    claimed_masked += h->warped.valid[i];
    worst_masked = std::max(worst_masked, std::abs(h->deformed.positions(2, i) - 2.0));
  }
  CHECK(claimed_masked == 0);
  CHECK(worst_masked < 0.05);  // mm: carried 20 mm across by the membrane
  CHECK(h->found_fraction == Approx(20.0 * 41 / (41 * 41)));
}

TEST_CASE("refine: a bump the approximation lacks is followed, a hole stays missing", "[fit][refine]") {
  const mesh::Mesh approx = grid(41, 41, 1.0, [](double, double) { return 0.0; });
  mesh::Mesh scan = grid(61, 61, 0.8, [](double x, double y) { return bump(x, y); }, 0.2);
  // A hole of radius 4 mm at (−10, 10): its vertices are missing.
  scan.valid = MaskX::Ones(scan.num_vertices());
  for (Eigen::Index i = 0; i < scan.num_vertices(); ++i) {
    const double dx = scan.positions(0, i) + 10.0, dy = scan.positions(1, i) - 10.0;
    if (dx * dx + dy * dy < 16.0) scan.valid[i] = 0;
  }
  const auto index = mesh::SurfaceIndex::build(scan);
  REQUIRE(index.ok());
  const auto r = fit::refine(approx, scan, kMm);
  REQUIRE(r.ok());
  // Before: the flat approximation is up to 4 mm from the bump, 1.0 mm RMS. After (measured): 0.24 mm
  // RMS, at worst 1.2 mm.
  double worst_on = 0.0;
  int in_hole = 0, in_hole_claimed = 0;
  for (Eigen::Index i = 0; i < approx.num_vertices(); ++i) {
    const Vector3d p = r->deformed.positions.col(i).cast<double>();
    REQUIRE(p.allFinite());
    const double dx = approx.positions(0, i) + 10.0, dy = approx.positions(1, i) - 10.0;
    if (dx * dx + dy * dy < 4.0) {  // well inside the hole
      ++in_hole;
      in_hole_claimed += r->warped.valid[i];
      continue;
    }
    if (std::abs(approx.positions(0, i)) > 15 || std::abs(approx.positions(1, i)) > 15) continue;  // the interior
    if (r->warped.valid[i]) worst_on = std::max(worst_on, index->closest(p).distance);
  }
  CHECK(in_hole > 5);
  CHECK(in_hole_claimed == 0);  // no data, no correspondence
  INFO("final RMS " << r->rms_mm << " mm, worst " << worst_on << " mm");
  CHECK(worst_on < 1.5);
  CHECK(r->rms_mm < 0.3);
  CHECK(r->found_fraction > 0.9);
  // The stages ran coarse to fine and reduced the distance.
  REQUIRE(r->steps.size() == 15);  // 5 stages × 3 iterations
  CHECK(r->steps.front().rms_mm > 0.9);  // the flat approximation against the 4 mm bump
  CHECK(r->steps.back().rms_mm < 0.3);
}

TEST_CASE("refine: a feature that moved sideways is tracked better than by closest points", "[fit][refine]") {
  // The approximation has the bump at x = 0, the scan at x = 3 mm: the true correspondence of a vertex on
  // the bump is 3 mm along x. Closest points from the approximation slide down the slopes; the
  // refinement carries the bump over.
  const mesh::Mesh approx = grid(41, 41, 1.0, [](double x, double y) { return bump(x, y); });
  const mesh::Mesh scan = grid(61, 61, 0.8, [](double x, double y) { return bump(x, y, 3.0); }, 0.2);
  const auto index = mesh::SurfaceIndex::build(scan);
  REQUIRE(index.ok());
  const auto r = fit::refine(approx, scan, kMm);
  REQUIRE(r.ok());
  double closest_err = 0.0, refined_err = 0.0;
  int count = 0;
  for (Eigen::Index i = 0; i < approx.num_vertices(); ++i) {
    const Vector3d v = approx.positions.col(i).cast<double>();
    if (std::hypot(v.x(), v.y()) > 6.0 || !r->warped.valid[i]) continue;  // the bump's top, within 1 σ
    const Vector3d truth(v.x() + 3.0, v.y(), bump(v.x() + 3.0, v.y(), 3.0));
    closest_err += (index->closest(v).point - truth).norm();
    refined_err += (r->warped.positions.col(i).cast<double>() - truth).norm();
    ++count;
  }
  REQUIRE(count > 50);
  closest_err /= count;
  refined_err /= count;
  INFO("closest points " << closest_err << " mm, refined " << refined_err << " mm");
  CHECK(refined_err < 0.6 * closest_err);
}

TEST_CASE("refine: the same result on any thread count", "[fit][refine]") {
  // 6,561 vertices: two chunks of the solver's passes, so that the threads share the work.
  const mesh::Mesh approx = grid(81, 81, 1.0, [](double, double) { return 0.0; });
  const mesh::Mesh scan = grid(101, 101, 0.8, [](double x, double y) { return bump(x, y, 3.0); }, 0.2);
  fit::RefineOptions one, three;
  one.threads = 1;
  three.threads = 3;
  const auto a = fit::refine(approx, scan, kMm, one);
  const auto b = fit::refine(approx, scan, kMm, three);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  CHECK(a->deformed.positions == b->deformed.positions);  // bitwise
  CHECK(a->warped.positions == b->warped.positions);
  CHECK(a->warped.valid == b->warped.valid);
  REQUIRE(a->steps.size() == b->steps.size());
  for (std::size_t i = 0; i < a->steps.size(); ++i) CHECK(a->steps[i].cg_iterations == b->steps[i].cg_iterations);
}

TEST_CASE("refine: bad input, progress and cancel", "[fit][refine]") {
  const mesh::Mesh approx = grid(11, 11, 1.0, [](double, double) { return 0.0; });
  const mesh::Mesh scan = grid(15, 15, 1.0, [](double, double) { return 0.5; });
  SECTION("options") {
    fit::RefineOptions o;
    o.smoothing_mm.clear();
    CHECK(fit::refine(approx, scan, kMm, o).status().code() == StatusCode::kInvalidArgument);
    o = {};
    o.smoothing_mm = {10.0, -1.0};
    CHECK_THAT(fit::refine(approx, scan, kMm, o).status().message(), Catch::Matchers::Contains("smoothing"));
    o = {};
    o.gate_last_mm = 20.0;
    CHECK(fit::refine(approx, scan, kMm, o).status().code() == StatusCode::kInvalidArgument);
  }
  SECTION("a non-finite approximation") {
    mesh::Mesh bad = approx;
    bad.positions(1, 7) = std::nanf("");
    const auto r = fit::refine(bad, scan, kMm);
    CHECK(r.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(r.status().message(), Catch::Matchers::Contains("finite"));
  }
  SECTION("a scan with nothing drawable") {
    mesh::Mesh empty = scan;
    empty.valid = MaskX::Zero(scan.num_vertices());
    const auto r = fit::refine(approx, empty, kMm, {}, "empty.ply");
    CHECK(r.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(r.status().message(), Catch::Matchers::Contains("empty.ply"));
  }
  SECTION("no overlap") {
    mesh::Mesh far = scan;
    far.positions.row(2).array() += 100.0f;  // 10 cm away: beyond the 10 mm gate
    const auto r = fit::refine(approx, far, kMm, {}, "far.ply");
    CHECK(r.status().code() == StatusCode::kInvalidData);
    CHECK_THAT(r.status().message(), Catch::Matchers::Contains("far.ply"));
  }
  SECTION("progress rises to 1; cancel stops") {
    std::vector<double> fractions;
    CallbackProgress sink([&](std::string_view phase, double f, std::string_view) {
      CHECK(phase == "refine");
      fractions.push_back(f);
    });
    REQUIRE(fit::refine(approx, scan, kMm, {}, "scan", &sink).ok());
    REQUIRE(fractions.size() == 16);  // one per iteration, then 1
    for (std::size_t i = 1; i < fractions.size(); ++i) CHECK(fractions[i] >= fractions[i - 1]);
    CHECK(fractions.back() == 1.0);
    CancelToken cancel;
    cancel.cancel();
    CHECK(fit::refine(approx, scan, kMm, {}, "scan", nullptr, &cancel).status().code() == StatusCode::kCancelled);
  }
}
