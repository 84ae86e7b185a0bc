// Dense correspondence (core/fit/correspond): issue 9's comparison of methods on synth scans the model
// has not seen, with ground truth.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <vector>

#include "fit/fit_fixture.hpp"
#include "rmorph/eval/correspondence.hpp"
#include "rmorph/eval/surface_distance.hpp"
#include "rmorph/fit/correspond.hpp"

using namespace rmorph;

TEST_CASE("correspond: fit + flow against closest points, zero flow, fit only and the reference flow", "[fit][correspond]") {
  // Issue 9: scans with their own tessellation, 30 % missing with artificial boundaries, ±15°, noise; a
  // model built from other faces in true correspondence.
  const auto model = test::fit_model(60, 0.0002, 20, 0.0005);
  const std::vector<fit::CorrespondMethod> methods = {
      fit::CorrespondMethod::kClosestMean, fit::CorrespondMethod::kReferenceFlow, fit::CorrespondMethod::kZeroFlow,
      fit::CorrespondMethod::kFitOnly, fit::CorrespondMethod::kFitFlow};
  std::vector<std::vector<double>> mean_err(methods.size());
#if defined(__SANITIZE_ADDRESS__)
  const std::vector<std::uint64_t> seeds = {72};  // sanitizers run ~10x slower: one scan there
#else
  const std::vector<std::uint64_t> seeds = {71, 72, 73};
#endif
  for (const std::uint64_t seed : seeds) {
    const auto scan = *synth::make_scan(test::fit_class(), test::fit_scan_options(0.3, 15, 1000), seed);
    for (std::size_t m = 0; m < methods.size(); ++m) {
      fit::CorrespondOptions o;
      o.method = methods[m];
      const auto c = fit::correspond(model, scan.mesh, o);
      REQUIRE(c.ok());
      const auto e = eval::correspondence_error(c->warped, scan.face.positions);
      REQUIRE(e.ok());
      mean_err[m].push_back(e->mean);
      // Every vertex claimed lies on the scan (within 3× its noise).
      mesh::Mesh claimed_scan = c->pose.inverse().apply(scan.mesh);
      Matrix3Xf pts(3, e->claimed);
      Eigen::Index j = 0;
      for (Eigen::Index i = 0; i < c->warped.num_vertices(); ++i)
        if (c->warped.valid[i]) pts.col(j++) = c->warped.positions.col(i);
      const auto d = eval::point_to_surface(pts, claimed_scan);
      REQUIRE(d.ok());
      CHECK(d->maxCoeff() <= 3 * scan.noise_m);
      std::printf("correspond seed %d %-14s mean %.3f mm, p95 %.3f mm, max %.3f mm, found %.3f, farthest from scan %.4f mm\n",
                  static_cast<int>(seed), fit::method_name(methods[m]), e->mean * 1e3, e->p95 * 1e3, e->max * 1e3,
                  e->claimed_fraction, d->maxCoeff() * 1e3);
    }
  }
  const auto avg = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s / static_cast<double>(v.size());
  };
  const double closest_mean = avg(mean_err[0]), fit_only = avg(mean_err[3]), fit_flow = avg(mean_err[4]);
  std::printf("correspond mean over scans: closest-mean %.3f, reference-flow %.3f, zero-flow %.3f, fit-only %.3f, "
              "fit+flow %.3f mm\n", closest_mean * 1e3, avg(mean_err[1]) * 1e3, avg(mean_err[2]) * 1e3, fit_only * 1e3,
              fit_flow * 1e3);
  CHECK(fit_flow <= 0.5 * closest_mean);
  CHECK(fit_only <= 0.5 * closest_mean);
  // Measured here: the flow does not yet improve on the fit (fit+flow 0.74 mm against fit-only 0.34 mm;
  // the fit-only error is at the scan noise, 0.2 mm): issue 9 keeps this open, the default method is
  // fit-only (correspond.hpp, which says why; tools/bench/bench_correspond.cpp measures it).
  if (fit_flow >= fit_only) WARN("fit+flow does not beat fit-only on these scans");
}

TEST_CASE("correspond --reference: the reference's unit is guessed, so a millimetre reference meets a millimetre scan",
          "[fit][correspond]") {
  // A complete scan as the reference, a partial scan of another face, both in the same unit: before, the
  // reference model was always in metres and no vertex matched a millimetre scan.
  for (const double unit_factor : {1000.0, 100.0, 1.0, 1000.0 / 25.4}) {
    synth::ScanOptions ro = test::fit_scan_options(0.0, 0, unit_factor);
    ro.outlier_fraction = 0.0;
    const auto reference = synth::make_scan(test::fit_class(), ro, 81);
    REQUIRE(reference.ok());
    const auto scan = synth::make_scan(test::fit_class(), test::fit_scan_options(0.3, 10, unit_factor), 82);
    REQUIRE(scan.ok());
    auto rm = fit::reference_model(reference->mesh);
    REQUIRE(rm.ok());
    const bool inches = unit_factor < 50 && unit_factor > 30;
    CHECK(rm->model.unit == (unit_factor == 1000.0 ? "mm" : unit_factor == 100.0 ? "cm" : inches ? "mm" : "m"));
    CHECK(rm->reference_per_model_unit == Approx(inches ? 1.0 / 25.4 : 1.0));
    CHECK(rm->model.num_vertices() == reference->mesh.num_vertices());
    CHECK(rm->model.texture.mean.size() == 3 * reference->mesh.num_vertices());
    fit::CorrespondOptions o;
    o.method = fit::CorrespondMethod::kClosestMean;
    const auto c = fit::correspond(rm->model, scan->mesh, o);
    REQUIRE(c.ok());
    INFO("unit factor " << unit_factor);
    CHECK(c->found_fraction > 0.5);
  }
  // A reference must be complete; the message names it.
  mesh::Mesh holed = synth::make_scan(test::fit_class(), test::fit_scan_options(0.0, 0, 1000), 83)->mesh;
  holed.valid = MaskX::Ones(holed.num_vertices());
  holed.valid[0] = 0;
  const auto bad = fit::reference_model(holed, true, "ref.ply");
  CHECK(bad.status().code() == StatusCode::kInvalidArgument);
  CHECK(bad.status().message().find("ref.ply has missing vertices") == 0);
}
