// The MAP fit (core/fit): issue 6's done-when list on procedural scans the model has not seen, and the
// completion's blend.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <vector>

#include <Eigen/Geometry>

#include "fit/fit_fixture.hpp"
#include "synth/face_crop.hpp"
#include "synth/shoulders.hpp"
#include "rmorph/fit/completion.hpp"
#include "rmorph/fit/fit.hpp"
#include "rmorph/model/morphable_model.hpp"

using namespace rmorph;

namespace {

constexpr double kPi = 3.14159265358979323846;

/// RMS distance between corresponding columns of a and b, over the vertices where `mask` equals `inside`
/// (all vertices without a mask).
double rms_over(const Matrix3Xf& a, const Matrix3Xf& b, const MaskX* mask = nullptr, bool inside = true) {
  double s = 0;
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < a.cols(); ++i) {
    if (mask && ((*mask)[i] != 0) != inside) continue;
    s += (a.col(i) - b.col(i)).cast<double>().squaredNorm();
    ++n;
  }
  return n ? std::sqrt(s / static_cast<double>(n)) : 0.0;
}

double rotation_error_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180.0 / kPi;
}

const model::MorphableModel& noisy_model() {
  static const model::MorphableModel m = test::fit_model(120, 0.0002, 20, 0.0005);
  return m;
}

}  // namespace

TEST_CASE("fit: unseen scans with 50 % missing are completed far better than by the mean", "[fit]") {
  // Issue 6: RMS of the completed region ≤ 1/3 of the mean face's there; observed region within 1.5× the
  // scan noise (0.2 mm, the generator's default).
  const auto& model = noisy_model();
#if defined(__SANITIZE_ADDRESS__)
  const std::vector<std::uint64_t> seeds = {11};  // sanitizers run ~10x slower: one scan there
#else
  const std::vector<std::uint64_t> seeds = {11, 12, 13};
#endif
  for (const std::uint64_t seed : seeds) {
    const auto scan = *synth::make_scan(test::fit_class(), test::fit_scan_options(0.5, 15, 1000), seed);
    const auto r = fit::fit(model, scan.mesh);
    REQUIRE(r.ok());
    const auto done = fit::complete(r->warped, r->approximation);
    REQUIRE(done.ok());
    const MaskX& observed = done->observed;
    const double completed = rms_over(done->mesh.positions, scan.face.positions, &observed, false);
    const double mean = rms_over(model::mean_mesh(model).positions, scan.face.positions, &observed, false);
    const double noise_scan = scan.noise_m * scan.unit_factor * scan.scale;
    std::printf("fit seed %d: scan missing %.2f, model matched %.2f, completed-region RMS %.3f mm (mean face %.3f mm, "
                "ratio %.3f), observed-region distance to scan %.3f noise, rotation error %.3f deg\n",
                static_cast<int>(seed), scan.missing_fraction, r->matched_fraction, completed * 1e3, mean * 1e3,
                completed / mean, r->observed_rms / noise_scan, rotation_error_deg(r->pose.rotation, scan.rotation));
    CHECK(completed <= mean / 3);
    CHECK(r->observed_rms <= 1.5 * noise_scan);
    // The completion keeps the data exactly where it exists.
    for (Eigen::Index i = 0; i < observed.size(); ++i) {
      if (observed[i]) REQUIRE(done->mesh.positions.col(i) == r->warped.positions.col(i));
    }
  }
}

TEST_CASE("fit: converges from 20 degrees, 20 % scale, and scans in m, cm or mm without flags", "[fit]") {
  const auto& model = noisy_model();
  int case_index = 0;
  for (const double unit : {1.0, 100.0, 1000.0}) {
    for (const double scale_jitter : {0.2}) {
      auto o = test::fit_scan_options(0.3, 20, unit);
      o.scale_jitter = scale_jitter;
      const auto scan = *synth::make_scan(test::fit_class(), o, 500 + case_index++);
      const auto r = fit::fit(model, scan.mesh);
      REQUIRE(r.ok());
      const double rot = rotation_error_deg(r->pose.rotation, scan.rotation);
      const double scale_ratio = r->pose.scale / (scan.scale * scan.unit_factor);
      const double err = rms_over(r->approximation.positions, scan.face.positions);
      const double mean = rms_over(model::mean_mesh(model).positions, scan.face.positions);
      std::printf("fit unit %g/m, true scale %.3f, true rotation %.1f deg: rotation error %.3f deg, scale ratio %.4f, "
                  "shape RMS %.3f mm (mean face %.3f mm)\n", unit, scan.scale,
                  Eigen::AngleAxisd(scan.rotation).angle() * 180 / kPi, rot, scale_ratio, err * 1e3, mean * 1e3);
      CHECK(rot < 1.0);
      CHECK(std::abs(scale_ratio - 1) < 0.01);
      CHECK(err < mean / 3);
    }
  }
}

TEST_CASE("fit: a head-and-shoulders scan, Z-up and far from the origin, fits like the face alone", "[fit]") {
  // Real scanners capture neck and shoulders too, in their own axes (often z up) and far from the origin;
  // only the face part may match the model. The fit must find the same pose and shape as on the face alone.
  const auto& model = noisy_model();
  const auto scan = *synth::make_scan(test::fit_class(), test::fit_scan_options(0.3, 10, 1000), 41);
  const auto alone = fit::fit(model, scan.mesh);
  REQUIRE(alone.ok());
  // Z up: the scanner frame is the scan's turned +90° about x, then moved by (0.5, −0.3, 1.0) m.
  const Eigen::Matrix3d z_up = Eigen::AngleAxisd(kPi / 2, Vector3d::UnitX()).toRotationMatrix();
  mesh::Mesh body = test::with_shoulders(scan);
  const Vector3d offset = 1000.0 * Vector3d(0.5, -0.3, 1.0);
  for (Eigen::Index i = 0; i < body.num_vertices(); ++i)
    body.positions.col(i) = (z_up * body.positions.col(i).cast<double>() + offset).cast<float>();
  const auto r = fit::fit(model, body);
  REQUIRE(r.ok());
  const double mean = rms_over(model::mean_mesh(model).positions, scan.face.positions);
  const double err_alone = rms_over(alone->approximation.positions, scan.face.positions);
  const double err = rms_over(r->approximation.positions, scan.face.positions);
  const double rot = rotation_error_deg(r->pose.rotation, z_up * scan.rotation);
  std::printf("fit head and shoulders (%lld scan vertices, %lld of them the face): matched %.2f (face alone %.2f), "
              "rotation error %.3f deg (face alone %.3f), shape RMS %.3f mm (face alone %.3f, mean face %.3f)\n",
              static_cast<long long>(body.num_vertices()), static_cast<long long>(scan.mesh.num_vertices()),
              r->matched_fraction, alone->matched_fraction, rot, rotation_error_deg(alone->pose.rotation, scan.rotation),
              err * 1e3, err_alone * 1e3, mean * 1e3);
  CHECK(rot < 1.0);
  CHECK(err < mean / 3);
  CHECK(err <= 1.2 * err_alone);
  CHECK(r->matched_fraction >= 0.9 * alone->matched_fraction);
}

TEST_CASE("fit: a face crop in no unit fits at its own scale without a misplacement warning", "[fit]") {
  // A face-only scan in no unit (photogrammetry of a face): the scan cut to a ball about the nose tip,
  // about 0.6 times the size of the model's face, in units that no standard unit reads as a face. The size rule's
  // hypothesis ("as large as the face") is then 1.6-1.7 times off; the alignment finds the scale from
  // it, and the fit must land on the true scale and not be warned as misplaced (the drift is measured
  // from the alignment's scale when the start came from the size rule, not from the size rule itself).
  const auto& model = noisy_model();
  const auto scan = *synth::make_scan(test::fit_class(), test::fit_scan_options(0.2, 10, 1000), 61);
  // Coordinates divided by 1000 / sqrt(39.37): the face's size is about 6.3 times off from 0.2 m in
  // metres and in inches, so no unit guess covers it and the size rule decides.
  const double per_mm = std::sqrt(39.37) / 1000.0;
  const mesh::Mesh crop = test::face_crop(scan, 0.32, per_mm);
  const auto r = fit::fit(model, crop);
  REQUIRE(r.ok());
  REQUIRE(r->alignment);
  const double hypothesis_off = 1.0 / (r->pose.scale * r->alignment->hypothesis_scale);  // fitted ÷ size rule's
  const double scale_ratio = r->pose.scale / (scan.scale * scan.unit_factor * per_mm);
  const double rot = rotation_error_deg(r->pose.rotation, scan.rotation);
  std::string warnings;
  for (const std::string& w : r->warnings) warnings += w + "; ";
  std::printf("fit face crop in no unit (%lld of %lld vertices): scale from %s, fitted scale %.3f times its hypothesis, "
              "scale ratio to the truth %.4f, rotation error %.3f deg, matched %.2f, warnings: %s\n",
              static_cast<long long>(crop.num_vertices()), static_cast<long long>(scan.mesh.num_vertices()),
              r->alignment->scale_source.c_str(), hypothesis_off, scale_ratio, rot, r->matched_fraction,
              warnings.empty() ? "none" : warnings.c_str());
  CHECK(r->alignment->scale_source == "size x1");
  CHECK(r->alignment->scale_from_size);
  CHECK(std::abs(std::log(hypothesis_off)) > std::log(r->alignment->max_scale_change));  // the case the old rule warned
  CHECK(std::abs(scale_ratio - 1) < 0.02);
  CHECK(rot < 2.0);
  // It covers a small part of this model's grid, so "little overlap" is due; a misplacement is not.
  CHECK(warnings.find("fitted scale") == std::string::npos);
}

TEST_CASE("fit: the sigma2 trade-off on the missing part: over-fitting at 0, the mean at large sigma2", "[fit]") {
  const auto& model = noisy_model();
  const auto scan = *synth::make_scan(test::fit_class(), test::fit_scan_options(0.5, 10, 1000), 31);
  const auto r = fit::fit(model, scan.mesh);
  REQUIRE(r.ok());
  // The paper's fig. 3 case, where the edge effect shows: the data bounded to a small region. Keep the
  // matched vertices within 4 cm and 6 cm of the nose tip (the most anterior matched vertex): 3 % and 8 %
  // of this head's vertices.
  Eigen::Index tip = -1;
  for (Eigen::Index i = 0; i < r->warped.num_vertices(); ++i) {
    if (r->warped.valid[i] && (tip < 0 || r->warped.positions(2, i) > r->warped.positions(2, tip))) tip = i;
  }
  REQUIRE(tip >= 0);
  const double s2 = model.shape.sigma2;
  for (const float radius : {0.04f, 0.06f}) {
    mesh::Mesh patch = r->warped;
    for (Eigen::Index i = 0; i < patch.num_vertices(); ++i) {
      if ((patch.positions.col(i) - patch.positions.col(tip)).norm() > radius) patch.valid[i] = 0;
    }
    const double kept = static_cast<double>(patch.num_valid()) / static_cast<double>(patch.num_vertices());
    const auto rec = model::Reconstructor::create(model, patch);
    REQUIRE(rec.ok());
    const auto missing_error = [&](double sigma2) {
      return rms_over(rec->at(sigma2, model.texture.sigma2).positions, scan.face.positions, &patch.valid, false);
    };
    std::vector<double> grid, err;
    for (double f = 1e-2; f <= 1e7; f *= std::sqrt(10.0)) {
      grid.push_back(f * s2);
      err.push_back(missing_error(f * s2));
    }
    const double e0 = missing_error(0.0);
    const double e_est = missing_error(s2);
    std::size_t best = 0;
    for (std::size_t i = 1; i < err.size(); ++i) {
      if (err[i] < err[best]) best = i;
    }
    std::printf("fit sigma2 trade-off (%.0f %% of the vertices observed): estimated sigma2 %.3g m^2; missing-part RMS "
                "at 0: %.3f mm, at the estimate: %.3f mm, at 1e7x: %.3f mm; minimum %.3f mm at %.3g x the estimate\n",
                100 * kept, s2, e0 * 1e3, e_est * 1e3, err.back() * 1e3, err[best] * 1e3, grid[best] / s2);
    // Measured: the minimum sits at 3x (3 %) and 30x (8 %) the eq. 9 estimate, which is per coordinate
    // (linear_model.hpp) while a sample PCA's trailing variances are inflated by about d/m.
    CHECK(e_est <= e0);                 // regularizing at the estimate never hurts against σ² = 0
    CHECK(e0 > 1.2 * err[best]);        // σ² = 0 over-fits: the paper's edge effect
    CHECK(err.back() > 2 * err[best]);  // a huge σ² returns the mean
    CHECK(grid[best] / s2 >= 1.0);      // the minimum lies at or above the estimate, within two decades
    CHECK(grid[best] / s2 <= 100.0);
  }
}

TEST_CASE("fit: the stepped form equals the one-off form on any thread count, and bad input is refused", "[fit]") {
  const auto model = test::fit_model(12);
  const auto scan = *synth::make_scan(test::fit_class(), test::fit_scan_options(0.3, 5, 1000), 9);
  fit::FitOptions o;
  o.iterations = 12;
  auto fitter = fit::Fitter::create(model, scan.mesh, o);
  REQUIRE(fitter.ok());
  while (!fitter->done()) REQUIRE(fitter->step().ok());
  CHECK(!fitter->step().ok());
  const auto stepped = fitter->finish();
  const auto once = fit::fit(model, scan.mesh, o);
  REQUIRE(stepped.ok());
  REQUIRE(once.ok());
  CHECK(stepped->alpha == once->alpha);
  CHECK(stepped->pose.matrix() == once->pose.matrix());
  // Each step's matches are computed per sample and kept in sample order: the same fit, bit for bit, on
  // one worker or three.
  for (const int threads : {1, 3}) {
    fit::FitOptions ot = o;
    ot.threads = threads;
    const auto t = fit::fit(model, scan.mesh, ot);
    REQUIRE(t.ok());
    CHECK(t->alpha == once->alpha);
    CHECK(t->pose.matrix() == once->pose.matrix());
  }
  // A model prepared once gives the same fit, bit for bit, for each of several scans in turn.
  const auto prepared = fit::PreparedModel::create(model);
  REQUIRE(prepared.ok());
  const auto scan2 = *synth::make_scan(test::fit_class(), test::fit_scan_options(0.3, 5, 1000), 10);
  for (const auto* s : {&scan, &scan2, &scan}) {
    const auto with = fit::fit(*prepared, s->mesh, o);
    const auto without = fit::fit(model, s->mesh, o);
    INFO((with.ok() ? std::string("ok") : with.status().message()));
    REQUIRE(with.ok());
    REQUIRE(without.ok());
    CHECK(with->alpha == without->alpha);
    CHECK(with->pose.matrix() == without->pose.matrix());
  }
  model::MorphableModel inches = model;
  inches.unit = "inch";
  CHECK(fit::PreparedModel::create(inches).status().code() == StatusCode::kInvalidArgument);
  CHECK(fit::Fitter::create(std::shared_ptr<const fit::PreparedModel>{}, scan.mesh).status().code() ==
        StatusCode::kInvalidArgument);

  fit::FitOptions bad;
  bad.iterations = 0;
  CHECK(fit::Fitter::create(model, scan.mesh, bad).status().code() == StatusCode::kInvalidArgument);
  mesh::Mesh broken = scan.mesh;
  broken.positions(1, 7) = std::nanf("");
  const auto nan = fit::Fitter::create(model, broken, {}, "head.ply");
  REQUIRE(!nan.ok());
  CHECK(nan.status().message().find("head.ply") != std::string::npos);
  CHECK(nan.status().message().find("vertex 7") != std::string::npos);
  mesh::Mesh cloud = scan.mesh;
  cloud.triangles.resize(3, 0);
  CHECK(!fit::Fitter::create(model, cloud).ok());
  // A scan far from the initial pose matches nothing: a clear error, not garbage.
  fit::FitOptions far;
  far.initial_pose = fit::Pose{};
  far.initial_pose->translation = Vector3d(1e6, 0, 0);
  const auto lost = fit::fit(model, scan.mesh, far);
  REQUIRE(!lost.ok());
  CHECK(lost.status().code() == StatusCode::kInvalidData);
  CancelToken cancel;
  cancel.cancel();
  CHECK(fit::fit(model, scan.mesh, o, "scan", nullptr, &cancel).status().code() == StatusCode::kCancelled);
}

TEST_CASE("completion: observed data kept, the difference fades across the border without a step", "[fit]") {
  // A flat grid: the approximation is the plane z = 0, the data the plane z = 1 on the left half.
  const int w = 41, h = 21;
  mesh::Mesh approx;
  approx.positions.resize(3, w * h);
  approx.colors = Matrix3Xf::Constant(3, w * h, 0.5f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) approx.positions.col(y * w + x) = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), 0);
  std::vector<Eigen::Vector3i> tris;
  for (int y = 0; y + 1 < h; ++y)
    for (int x = 0; x + 1 < w; ++x) {
      const int a = y * w + x;
      tris.emplace_back(a, a + 1, a + w + 1);
      tris.emplace_back(a, a + w + 1, a + w);
    }
  approx.triangles.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (std::size_t i = 0; i < tris.size(); ++i) approx.triangles.col(static_cast<Eigen::Index>(i)) = tris[i];
  mesh::Mesh data = approx;
  data.valid = MaskX::Zero(w * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x <= 20; ++x) {
      data.valid[y * w + x] = 1;
      data.positions(2, y * w + x) = 1.0f;
    }
  fit::CompletionOptions o;
  o.blend_width = 10.0;
  const auto c = fit::complete(data, approx, o);
  REQUIRE(c.ok());
  const int row = 10;
  for (int x = 0; x < w; ++x) {
    const float z = c->mesh.positions(2, row * w + x);
    if (x <= 20) CHECK(z == 1.0f);
    if (x >= 31) CHECK(z == Approx(0.0f).margin(1e-6));  // beyond the blend width: the approximation
    if (x > 0) CHECK(std::abs(z - c->mesh.positions(2, row * w + x - 1)) < 0.3f);  // no step (the raw jump is 1)
  }
  CHECK(c->mesh.positions(2, row * w + 21) > 0.8f);
  CHECK(c->distance[row * w + 25] == Approx(5.0f));
  mesh::Mesh empty = data;
  empty.valid.setZero();
  CHECK(!fit::complete(empty, approx).ok());
}
