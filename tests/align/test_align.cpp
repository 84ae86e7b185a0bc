// Tests of core/align: similarity algebra, Umeyama's estimate (exact on noise-free pairs, weights,
// reflections, degenerate input), the unit guess, and the landmark-free initial alignment of synthetic
// scans (own tessellation, holes, noise, unknown rotation, scale and unit) to the class's reference.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include "rmorph/align/align.hpp"
#include "rmorph/align/similarity.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "synth/face_crop.hpp"
#include "synth/shoulders.hpp"

using namespace rmorph;
using align::Similarity;

namespace {

Similarity random_similarity(std::mt19937& rng, double max_deg = 180.0) {
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Similarity s;
  const Vector3d axis = Vector3d(g(rng), g(rng), g(rng)).normalized();
  s.rotation = Eigen::AngleAxisd(max_deg * std::numbers::pi / 180.0 * u(rng), axis).toRotationMatrix();
  s.scale = 0.2 + 3.0 * u(rng);
  s.translation = Vector3d(g(rng), g(rng), g(rng));
  return s;
}

Eigen::Matrix3Xd random_points(std::mt19937& rng, int n) {
  std::normal_distribution<double> g;
  Eigen::Matrix3Xd p(3, n);
  for (int i = 0; i < n; ++i) p.col(i) = Vector3d(g(rng), 0.5 * g(rng), 0.2 * g(rng));
  return p;
}

const synth::FaceClass& face_class() {
  static const synth::FaceClass fc = *synth::procedural_face_class({.columns = 64, .rows = 64});
  return fc;
}

/// The class with its identity modes switched off: every scan is of the mean face, so the reference is
/// the scanned surface itself and the true similarity is the unique best alignment.
const synth::FaceClass& mean_only_class() {
  static const synth::FaceClass fc = [] {
    synth::FaceClass c = face_class();
    c.shape_modes.setZero();
    return c;
  }();
  return fc;
}

/// Scans of 3,000–4,000 vertices, `missing` of the surface removed, turned by up to `rotate_deg`.
synth::ScanOptions small_scans(double missing, double rotate_deg) {
  synth::ScanOptions o;
  o.min_vertices = 3000;
  o.max_vertices = 4000;
  o.missing = missing;
  o.rotate_deg = rotate_deg;
  return o;
}

struct Errors {
  double rotation_deg, translation_mm, scale_rel;
};

/// Compares the found scan → reference transform with the truth (reference = face frame, metres).
Errors errors(const Similarity& found, const synth::Scan& scan) {
  Similarity truth;  // face → scan
  truth.rotation = scan.rotation;
  truth.scale = scan.unit_factor * scan.scale;
  truth.translation = scan.unit_factor * scan.translation;
  const Similarity d = found * truth;  // face → face, ideally the identity
  // Translation error over the face: the largest displacement of the face's own vertices (metres → mm).
  double worst = 0.0;
  for (Eigen::Index i = 0; i < scan.face.num_vertices(); ++i) {
    const Vector3d x = scan.face.positions.col(i).cast<double>();
    worst = std::max(worst, (d.apply(x) - x).norm());
  }
  return {d.rotation_degrees(), 1000.0 * worst, std::abs(d.scale - 1.0)};
}

/// The best similarity of a face onto the class mean, through their true vertex correspondence (Umeyama
/// over all vertices): what alignment to the mean can at best find when the face differs from it.
Similarity oracle(const synth::Scan& scan, const mesh::Mesh& mean) {
  return *align::umeyama(scan.face.positions.cast<double>(), mean.positions.cast<double>());
}

/// Errors of `found` (scan → reference) against the face → reference transform `ideal`.
Errors errors_against(const Similarity& found, const synth::Scan& scan, const Similarity& ideal) {
  Similarity truth;
  truth.rotation = scan.rotation;
  truth.scale = scan.unit_factor * scan.scale;
  truth.translation = scan.unit_factor * scan.translation;
  const Similarity d = found * truth * ideal.inverse();  // reference → reference, ideally the identity
  double worst = 0.0;
  for (Eigen::Index i = 0; i < scan.face.num_vertices(); ++i) {
    const Vector3d x = ideal.apply(Vector3d(scan.face.positions.col(i).cast<double>()));
    worst = std::max(worst, (d.apply(x) - x).norm());
  }
  return {d.rotation_degrees(), 1000.0 * worst, std::abs(d.scale - 1.0)};
}

synth::ScanOptions issue_scan_options(double unit) {
  synth::ScanOptions o;
  o.min_vertices = 3000;
  o.max_vertices = 5000;
  o.missing = 0.3;
  o.rotate_deg = 20;
  o.scale_jitter = 0.2;
  o.unit_factor = unit;
  return o;
}


// Two alignments are the same to the last bit: transform and every start's screening RMS.
void check_same_alignment(const align::AlignReport& a, const align::AlignReport& b) {
  CHECK(a.transform.rotation == b.transform.rotation);
  CHECK(a.transform.translation == b.transform.translation);
  CHECK(a.transform.scale == b.transform.scale);
  CHECK(a.start_rms == b.start_rms);
}

}  // namespace

TEST_CASE("similarity: apply, compose, inverse and the 4×4 matrix agree", "[align]") {
  std::mt19937 rng(1);
  for (int k = 0; k < 20; ++k) {
    const Similarity a = random_similarity(rng), b = random_similarity(rng);
    const Eigen::Matrix3Xd p = random_points(rng, 10);
    for (int i = 0; i < 10; ++i) {
      const Vector3d x = p.col(i);
      CHECK(((a * b).apply(x) - a.apply(b.apply(x))).norm() < 1e-12 * (1 + x.norm()) * 10);
      CHECK((a.inverse().apply(a.apply(x)) - x).norm() < 1e-11);
      const Eigen::Vector4d h = a.matrix() * x.homogeneous();
      CHECK((h.head<3>() - a.apply(x)).norm() < 1e-12 * 10);
    }
    auto back = align::similarity_from_matrix(a.matrix());
    REQUIRE(back.ok());
    CHECK(back->scale == Approx(a.scale).epsilon(1e-12));
    CHECK((back->rotation - a.rotation).norm() < 1e-12);
    CHECK((back->translation - a.translation).norm() < 1e-12);
  }
  Eigen::Matrix4d reflect = Eigen::Matrix4d::Identity();
  reflect(0, 0) = -1;
  CHECK(align::similarity_from_matrix(reflect).status().code() == StatusCode::kInvalidArgument);
  Eigen::Matrix4d shear = Eigen::Matrix4d::Identity();
  shear(0, 1) = 0.3;
  CHECK(align::similarity_from_matrix(shear).status().code() == StatusCode::kInvalidArgument);
  Eigen::Matrix4d proj = Eigen::Matrix4d::Identity();
  proj(3, 0) = 0.1;
  CHECK(align::similarity_from_matrix(proj).status().code() == StatusCode::kInvalidArgument);
  // Meshes: positions moved, the rest kept; a missing vertex is left alone.
  mesh::Mesh m;
  m.positions = Matrix3Xf::Random(3, 4);
  m.triangles = Matrix3Xi(3, 1);
  m.triangles << 0, 1, 2;
  m.valid = MaskX::Ones(4);
  m.valid[3] = 0;
  const Similarity a = random_similarity(rng);
  const mesh::Mesh moved = a.apply(m);
  CHECK((moved.positions.col(1).cast<double>() - a.apply(Vector3d(m.positions.col(1).cast<double>()))).norm() < 1e-5);
  CHECK(moved.positions.col(3) == m.positions.col(3));
  CHECK(moved.triangles == m.triangles);
  CHECK(std::abs(Similarity{}.rotation_degrees()) < 1e-12);
  Similarity yaw90;
  yaw90.rotation = Eigen::AngleAxisd(std::numbers::pi / 2, Vector3d::UnitY()).toRotationMatrix();
  CHECK(yaw90.rotation_degrees() == Approx(90.0));
}

TEST_CASE("umeyama recovers similarities and rigid transforms exactly from noise-free pairs", "[align]") {
  std::mt19937 rng(2);
  for (int k = 0; k < 30; ++k) {
    const Similarity t = random_similarity(rng);
    const int n = 3 + k % 20;
    const Eigen::Matrix3Xd src = random_points(rng, n);
    Eigen::Matrix3Xd dst(3, n);
    for (int i = 0; i < n; ++i) dst.col(i) = t.apply(Vector3d(src.col(i)));
    auto s = align::umeyama(src, dst);
    REQUIRE(s.ok());
    CHECK(s->scale == Approx(t.scale).epsilon(1e-9));
    CHECK((s->rotation - t.rotation).norm() < 1e-9);
    CHECK((s->translation - t.translation).norm() < 1e-9);
    CHECK(s->rotation.determinant() == Approx(1.0).epsilon(1e-12));
    // Rigid: scale 1 data gives the transform, with s fixed to 1.
    Similarity r = t;
    r.scale = 1.0;
    for (int i = 0; i < n; ++i) dst.col(i) = r.apply(Vector3d(src.col(i)));
    auto rr = align::umeyama(src, dst, {}, {.estimate_scale = false});
    REQUIRE(rr.ok());
    CHECK(rr->scale == 1.0);
    CHECK((rr->rotation - r.rotation).norm() < 1e-9);
    CHECK((rr->translation - r.translation).norm() < 1e-9);
  }
}

TEST_CASE("umeyama: weights select the pairs, reflections give a proper rotation, degenerate input fails", "[align]") {
  std::mt19937 rng(3);
  const Similarity t = random_similarity(rng);
  const Eigen::Matrix3Xd src = random_points(rng, 12);
  Eigen::Matrix3Xd dst(3, 12);
  for (int i = 0; i < 12; ++i) dst.col(i) = t.apply(Vector3d(src.col(i)));
  // Corrupt 4 pairs and give them zero weight: the result is still exact.
  VectorXd w = VectorXd::Ones(12);
  for (int i = 0; i < 4; ++i) {
    dst.col(i) += Vector3d(5, -3, 2);
    w[i] = 0.0;
  }
  auto s = align::umeyama(src, dst, w);
  REQUIRE(s.ok());
  CHECK((s->rotation - t.rotation).norm() < 1e-9);
  CHECK(s->scale == Approx(t.scale).epsilon(1e-9));
  // With the outliers weighted in, it is not exact (the weights matter).
  auto u = align::umeyama(src, dst);
  REQUIRE(u.ok());
  CHECK((u->rotation - t.rotation).norm() > 1e-3);
  // A mirrored target: the best proper rotation, det +1.
  Eigen::Matrix3Xd mirrored = src;
  mirrored.row(0) *= -1.0;
  auto m = align::umeyama(src, mirrored);
  REQUIRE(m.ok());
  CHECK(m->rotation.determinant() == Approx(1.0).epsilon(1e-12));
  // Errors.
  Eigen::Matrix3Xd line(3, 5);
  for (int i = 0; i < 5; ++i) line.col(i) = Vector3d(i, 2 * i, 3 * i);
  CHECK(align::umeyama(line, line).status().code() == StatusCode::kInvalidArgument);
  CHECK(align::umeyama(src.leftCols(2), dst.leftCols(2)).status().code() == StatusCode::kInvalidArgument);
  CHECK(align::umeyama(src, dst.leftCols(11)).status().code() == StatusCode::kInvalidArgument);
  CHECK(align::umeyama(src, dst, VectorXd::Zero(12)).status().code() == StatusCode::kInvalidArgument);
  VectorXd neg = VectorXd::Ones(12);
  neg[3] = -1;
  CHECK(align::umeyama(src, dst, neg).status().code() == StatusCode::kInvalidArgument);
  Eigen::Matrix3Xd nan = src;
  nan(1, 1) = std::nan("");
  CHECK(align::umeyama(nan, dst).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("unit guess picks m, cm, mm or inch by the size of a face, and an override wins", "[align]") {
  synth::ScanOptions o;
  o.min_vertices = 3000;
  o.max_vertices = 4000;
  o.scale_jitter = 0.2;
  o.missing = 0.3;
  o.rotate_deg = 90;
  struct Case {
    double factor;
    const char* unit;
  };
  for (const Case c : {Case{1000.0, "mm"}, Case{100.0, "cm"}, Case{1.0, "m"}, Case{1.0 / 0.0254, "inch"}}) {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      o.unit_factor = c.factor;
      auto scan = synth::make_scan(face_class(), o, seed);
      REQUIRE(scan.ok());
      auto g = align::guess_unit(scan->mesh);
      REQUIRE(g.ok());
      INFO("unit " << c.unit << " seed " << seed << ": size " << g->size);
      CHECK(g->unit == c.unit);
      CHECK(g->units_per_metre == Approx(c.factor).epsilon(1e-9));
      // The size is that of a face: 0.1–0.35 m.
      CHECK(g->size / c.factor > 0.1);
      CHECK(g->size / c.factor < 0.35);
    }
  }
  auto scan = synth::make_scan(face_class(), o, 9);
  REQUIRE(scan.ok());
  align::UnitOptions given;
  given.units_per_metre = 254.0;
  auto g = align::guess_unit(scan->mesh, given);
  REQUIRE(g.ok());
  CHECK(g->units_per_metre == 254.0);
  CHECK(g->unit == "given");
  given.units_per_metre = -1.0;
  CHECK(align::guess_unit(scan->mesh, given).status().code() == StatusCode::kInvalidArgument);
  // The documented boundaries: a box of the given largest extent.
  mesh::Mesh box;
  box.positions = Matrix3Xf::Zero(3, 2000);
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (Eigen::Index i = 0; i < 2000; ++i) box.positions.col(i) = Vector3f(u(rng), 0.7f * u(rng), 0.4f * u(rng));
  box.triangles = Matrix3Xi(3, 0);
  auto at = [&](double extent) {
    mesh::Mesh b = box;
    b.positions *= static_cast<float>(extent);
    return align::guess_unit(b)->unit;
  };
  // Near the documented boundaries (12.5 cm/inch, 63.2 mm/cm, 1.25 inch/m): a margin for the quantiles.
  CHECK(at(70.0) == "mm");
  CHECK(at(57.0) == "cm");
  CHECK(at(14.0) == "cm");
  CHECK(at(11.0) == "inch");
  CHECK(at(1.4) == "inch");
  CHECK(at(1.1) == "m");
}

TEST_CASE("initial alignment recovers the true similarity of scans of the mean face", "[align]") {
  // Scans of the mean face itself (own tessellation, 30 % missing, noise 0.2 mm, outliers, rotation up to
  // 20°, scale ±20 %, unit m/cm/mm): the true similarity is the exact answer.
  const synth::FaceClass& fc = mean_only_class();
  auto aligner = align::Aligner::create(fc.reference);
  REQUIRE(aligner.ok());
  std::uint64_t seed = 100;
  for (double unit : {1000.0, 100.0, 1.0}) {
    auto scan = synth::make_scan(fc, issue_scan_options(unit), ++seed);
    REQUIRE(scan.ok());
    auto r = aligner->align(scan->mesh);
    REQUIRE(r.ok());
    const Errors e = errors(r->transform, *scan);
    INFO("unit " << unit << " seed " << seed << ": rotation " << e.rotation_deg << "°, translation " << e.translation_mm
                 << " mm, scale " << e.scale_rel << ", rms " << r->rms * 1000 << " mm, overlap " << r->overlap
                 << ", iterations " << r->iterations << ", start " << r->start_names[static_cast<std::size_t>(r->start)]);
    CHECK(e.rotation_deg < 0.5);
    CHECK(e.translation_mm < 1.0);
    CHECK(e.scale_rel < 0.005);
    CHECK(r->overlap > 0.95);
    CHECK(r->rms < 1e-3);
    CHECK(r->converged);
    CHECK(r->scan_unit.units_per_metre == Approx(unit));
    CHECK(r->start_rms.size() == 28);  // 24 axis rotations + 4 PCA
  }
}

TEST_CASE("initial alignment ignores vertices no triangle uses (stray vertices at the origin)", "[align]") {
  // A registered example written to a format without a mask keeps its missing vertices, unused, at the
  // origin (here as many as 40 % of the scan's vertices). Before they were ignored, they pulled the
  // centroid, axes and size guess and the alignment failed.
  const synth::FaceClass& fc = mean_only_class();
  auto aligner = align::Aligner::create(fc.reference);
  REQUIRE(aligner.ok());
  auto scan = synth::make_scan(fc, issue_scan_options(1000.0), 131);
  REQUIRE(scan.ok());
  mesh::Mesh stray = scan->mesh;
  const Eigen::Index n = stray.num_vertices(), extra = n * 2 / 3;
  stray.positions.conservativeResize(3, n + extra);
  stray.positions.rightCols(extra).setZero();
  if (stray.has_colors()) {
    stray.colors.conservativeResize(3, n + extra);
    stray.colors.rightCols(extra).setZero();
  }
  if (stray.has_mask()) {
    stray.valid.conservativeResize(n + extra);
    stray.valid.tail(extra).setOnes();  // observed, as a format without a mask reads them
  }
  REQUIRE(mesh::validate(stray).ok());
  auto g = align::guess_unit(stray);
  REQUIRE(g.ok());
  CHECK(g->units_per_metre == Approx(1000.0));
  auto r = aligner->align(stray);
  REQUIRE(r.ok());
  const Errors e = errors(r->transform, *scan);
  CAPTURE(e.rotation_deg, e.translation_mm, e.scale_rel);
  CHECK(e.rotation_deg < 0.5);
  CHECK(e.translation_mm < 1.0);
  CHECK(e.scale_rel < 0.005);
}

TEST_CASE("initial alignment of scans of random faces finds the best similarity onto the class mean", "[align]") {
  // A random face differs from the mean (head size among its modes), so the true placement is not the
  // answer; the similarity that best maps the face onto the mean through their true correspondence is.
  const synth::FaceClass& fc = face_class();
  auto aligner = align::Aligner::create(fc.reference);
  REQUIRE(aligner.ok());
  std::uint64_t seed = 200;
  for (double unit : {1000.0, 100.0, 1.0}) {
    auto scan = synth::make_scan(fc, issue_scan_options(unit), ++seed);
    REQUIRE(scan.ok());
    auto r = aligner->align(scan->mesh);
    REQUIRE(r.ok());
    const Similarity ideal = oracle(*scan, fc.reference);
    const Errors e = errors_against(r->transform, *scan, ideal);
    // ICP's own objective over all scan vertices: what it found is no worse than the ideal placement.
    Similarity truth;
    truth.rotation = scan->rotation;
    truth.scale = scan->unit_factor * scan->scale;
    truth.translation = scan->unit_factor * scan->translation;
    const Eigen::Matrix3Xd pts = scan->mesh.positions.cast<double>();
    const double rms_found = aligner->trimmed_rms(pts, r->transform);
    const double rms_ideal = aligner->trimmed_rms(pts, ideal * truth.inverse());
    INFO("unit " << unit << " seed " << seed << ": rotation " << e.rotation_deg << "°, translation " << e.translation_mm
                 << " mm, scale " << e.scale_rel << ", rms " << rms_found * 1000 << " mm (ideal placement "
                 << rms_ideal * 1000 << " mm), overlap " << r->overlap << ", start "
                 << r->start_names[static_cast<std::size_t>(r->start)]);
    CHECK(rms_found <= rms_ideal * 1.02);
    // Searched first within a smaller radius (cheaper), the trimmed RMS is the same number, bit for bit,
    // whether most points lie within that radius or few do.
    for (const double radius : {1e-4, 1e-3, 0.01, 0.05}) {
      CHECK(aligner->trimmed_rms(pts, r->transform, radius * aligner->reference_diagonal()) == rms_found);
      CHECK(aligner->trimmed_rms(pts, ideal * truth.inverse(), radius * aligner->reference_diagonal()) == rms_ideal);
    }
    CHECK(e.rotation_deg < 2.0);
    CHECK(e.translation_mm < 10.0);
    CHECK(e.scale_rel < 0.05);
  }
}

TEST_CASE("alignment figures over many scans (run by name: \"[.align-measure]\")", "[.align-measure]") {
  for (bool mean_only : {true, false}) {
    const synth::FaceClass& fc = mean_only ? mean_only_class() : face_class();
    auto aligner = align::Aligner::create(fc.reference);
    REQUIRE(aligner.ok());
    for (double unit : {1000.0, 100.0, 1.0}) {
      double worst_r = 0, worst_t = 0, worst_s = 0, worst_rt = 0, worst_tt = 0, worst_st = 0;
      for (std::uint64_t seed = 1; seed <= 10; ++seed) {
        auto scan = synth::make_scan(fc, issue_scan_options(unit), 1000 + seed);
        REQUIRE(scan.ok());
        auto r = aligner->align(scan->mesh);
        REQUIRE(r.ok());
        const Errors et = errors(r->transform, *scan);
        const Errors eo = mean_only ? et : errors_against(r->transform, *scan, oracle(*scan, fc.reference));
        if (!mean_only && unit == 1000.0) {
          Similarity truth;
          truth.rotation = scan->rotation;
          truth.scale = scan->unit_factor * scan->scale;
          truth.translation = scan->unit_factor * scan->translation;
          const Eigen::Matrix3Xd pts = scan->mesh.positions.cast<double>();
          WARN("seed " << seed << ": " << eo.rotation_deg << " deg, " << eo.translation_mm << " mm, scale " << eo.scale_rel
               << ", rms found " << 1000 * aligner->trimmed_rms(pts, r->transform) << " mm, ideal "
               << 1000 * aligner->trimmed_rms(pts, oracle(*scan, fc.reference) * truth.inverse()) << " mm, start "
               << r->start_names[static_cast<std::size_t>(r->start)] << ", missing " << scan->missing_fraction);
        }
        worst_r = std::max(worst_r, eo.rotation_deg);
        worst_t = std::max(worst_t, eo.translation_mm);
        worst_s = std::max(worst_s, eo.scale_rel);
        worst_rt = std::max(worst_rt, et.rotation_deg);
        worst_tt = std::max(worst_tt, et.translation_mm);
        worst_st = std::max(worst_st, et.scale_rel);
      }
      WARN((mean_only ? "mean face" : "random faces") << ", unit " << unit << ", 10 scans, worst vs best-possible: "
           << worst_r << " deg, " << worst_t << " mm, scale " << worst_s << "; vs true placement: " << worst_rt
           << " deg, " << worst_tt << " mm, scale " << worst_st);
    }
  }
}

TEST_CASE("alignment from any orientation: the starts find a scan turned upside down or around", "[align]") {
  const synth::FaceClass& fc = mean_only_class();
  auto aligner = align::Aligner::create(fc.reference);
  REQUIRE(aligner.ok());
  synth::ScanOptions o = small_scans(0.2, 0);
  o.scale_jitter = 0.1;
  auto scan = synth::make_scan(fc, o, 7);
  REQUIRE(scan.ok());
  for (const Eigen::Matrix3d& turn : {Eigen::Matrix3d(Eigen::AngleAxisd(std::numbers::pi, Vector3d::UnitX())),
                                      Eigen::Matrix3d(Eigen::AngleAxisd(std::numbers::pi, Vector3d::UnitY())),
                                      Eigen::Matrix3d(Eigen::AngleAxisd(2.0, Vector3d(1, 2, 3).normalized()))}) {
    synth::Scan s = *scan;
    Similarity t;
    t.rotation = turn;
    s.mesh = t.apply(s.mesh);
    s.rotation = turn * s.rotation;
    s.translation = turn * s.translation;
    auto r = aligner->align(s.mesh);
    REQUIRE(r.ok());
    const Errors e = errors(r->transform, s);
    INFO("start " << r->start_names[static_cast<std::size_t>(r->start)] << ": rotation " << e.rotation_deg << "°, translation "
                  << e.translation_mm << " mm");
    CHECK(e.rotation_deg < 0.5);
    CHECK(e.translation_mm < 1.0);
    // The starts are screened on AlignOptions::threads workers, each into its own slot, and the later
    // ICP steps match their samples in blocks on as many, kept in sample order: one thread and four give
    // the same alignment, bit for bit (serial under Emscripten, where both are one thread).
    align::AlignOptions one, four;
    one.threads = 1;
    four.threads = 4;
    auto r1 = aligner->align(s.mesh, one), r4 = aligner->align(s.mesh, four);
    REQUIRE(r1.ok());
    REQUIRE(r4.ok());
    check_same_alignment(*r1, *r4);
    CHECK(r1->start == r->start);
  }
}

TEST_CASE("alignment of face-sized scans in other scanners' axes and in no unit", "[align]") {
  // Issue 17 items 4 and 5: a face facing +X (a Cyberware scan, as ../shared/data/scans/fran), facing −Z,
  // lying Z-up, and one in no unit at all (photogrammetry: 13.7 units per metre, read as inches by the
  // size rule, 2.9 times too small, beyond the ICP's scale bound of 1.6). 40 % of each face missing.
  const synth::FaceClass& fc = mean_only_class();
  auto aligner = align::Aligner::create(fc.reference);
  REQUIRE(aligner.ok());
  auto scan = synth::make_scan(fc, small_scans(0.4, 5), 17);
  REQUIRE(scan.ok());
  struct Case {
    const char* name;
    Eigen::Matrix3d turn;
    double units_per_metre;  // applied on top of the scan's mm
  };
  const std::vector<Case> cases{
      {"faces +X", Eigen::Matrix3d(Eigen::AngleAxisd(std::numbers::pi / 2, Vector3d::UnitY())), 1.0},
      {"faces -Z", Eigen::Matrix3d(Eigen::AngleAxisd(std::numbers::pi, Vector3d::UnitY())), 1.0},
      {"Z-up", Eigen::Matrix3d(Eigen::AngleAxisd(std::numbers::pi / 2, Vector3d::UnitX())), 1.0},
      {"Z-up facing -X", Eigen::Matrix3d(Eigen::AngleAxisd(-std::numbers::pi / 2, Vector3d::UnitZ()) *
                                         Eigen::AngleAxisd(std::numbers::pi / 2, Vector3d::UnitX())), 1.0},
      {"no unit", Eigen::Matrix3d(Eigen::Matrix3d::Identity()), 13.7 / 1000.0}};
  for (const Case& c : cases) {
    synth::Scan s = *scan;
    Similarity t;
    t.rotation = c.turn;
    t.scale = c.units_per_metre;
    s.mesh = t.apply(s.mesh);
    s.rotation = c.turn * s.rotation;
    s.translation = c.units_per_metre * (c.turn * s.translation);
    s.scale *= c.units_per_metre;
    auto r = aligner->align(s.mesh);
    REQUIRE(r.ok());
    const Errors e = errors(r->transform, s);
    INFO(c.name << ": start " << r->start_names[static_cast<std::size_t>(r->start)] << " (" << r->scale_source
                << "), rotation " << e.rotation_deg << "°, translation " << e.translation_mm << " mm, scale "
                << e.scale_rel);
    CHECK(e.rotation_deg < 0.5);
    CHECK(e.translation_mm < 1.0);
    CHECK(e.scale_rel < 0.005);
    CHECK(r->scale_source == (c.units_per_metre == 1.0 ? "unit guess" : "size x1"));
  }
}

TEST_CASE("alignment of a face crop in its unit: the size hypotheses are skipped when the whole scan lies on the face", "[align]") {
  // A face-only scan in mm covers a small part of the reference (uncovered above scale_search_cover), which
  // used to send it through the size hypotheses too (three searches for one answer). Lying whole on the
  // reference at the unit's scale, inside the scale bound, it keeps the unit guess's result; with the skip
  // off (scale_search_overlap above 1) the same start wins, at the same transform.
  const synth::FaceClass& fc = mean_only_class();
  auto aligner = align::Aligner::create(fc.reference);
  REQUIRE(aligner.ok());
  const auto scan = synth::make_scan(fc, small_scans(0.1, 10), 31);
  REQUIRE(scan.ok());
  const mesh::Mesh crop = test::face_crop(*scan, 0.3);
  align::AlignOptions always;
  always.scale_search_overlap = 2.0;
  auto skipped = aligner->align(crop);
  auto searched = aligner->align(crop, always);
  REQUIRE(skipped.ok());
  REQUIRE(searched.ok());
  const Errors e = errors(skipped->transform, *scan);
  INFO("crop of " << crop.num_vertices() << " vertices: uncovered " << skipped->uncovered << ", overlap "
                  << skipped->overlap << ", rotation " << e.rotation_deg << "°, translation " << e.translation_mm
                  << " mm, scale " << e.scale_rel << "; searched " << searched->hypotheses << " hypotheses ("
                  << searched->scale_source << ")");
  CHECK(skipped->uncovered >= align::AlignOptions{}.scale_search_cover);  // the case the size search ran for
  CHECK(skipped->overlap >= 0.95);
  CHECK(skipped->hypotheses == 1);
  CHECK(skipped->scale_source == "unit guess");
  CHECK(searched->hypotheses >= 2);
  CHECK(searched->scale_source == "unit guess");
  CHECK(searched->start == skipped->start);
  CHECK((searched->transform.matrix() - skipped->transform.matrix()).norm() < 1e-12);
  CHECK(e.rotation_deg < 0.5);
  CHECK(e.translation_mm < 1.0);
  CHECK(e.scale_rel < 0.005);
}

TEST_CASE("alignment of a head-and-shoulders scan: the region search finds the face in any axes", "[align]") {
  // A body larger than the face pulls the whole scan's centroid and axes, and scan → reference ICP keeps
  // 80 % of the scan's points: without the region search (region_size_ratio = 0) these scans came out
  // 177–178° off, 250 mm away and 37 % too small (seen).
  const synth::FaceClass& fc = mean_only_class();
  auto aligner = align::Aligner::create(fc.reference);
  REQUIRE(aligner.ok());
  for (const std::uint64_t seed : {21, 22}) {
    const auto scan = synth::make_scan(fc, small_scans(0.3, 10), seed);
    REQUIRE(scan.ok());
    auto plain = aligner->align(scan->mesh);
    REQUIRE(plain.ok());
    CHECK(plain->start_names.size() == 28);  // a face-sized scan: no region search; 24 axis rotations + 4 PCA
    for (const Eigen::Matrix3d& turn : {Eigen::Matrix3d(Eigen::Matrix3d::Identity()),
                                        Eigen::Matrix3d(Eigen::AngleAxisd(std::numbers::pi / 2, Vector3d::UnitX())),
                                        Eigen::Matrix3d(Eigen::AngleAxisd(2.0, Vector3d(1, 2, 3).normalized()))}) {
      synth::Scan s = *scan;
      s.mesh = test::with_shoulders(*scan);
      Similarity t;  // the scanner's frame: turned, and 1 m away
      t.rotation = turn;
      t.translation = s.unit_factor * Vector3d(0.5, -0.3, 1.0);
      s.mesh = t.apply(s.mesh);
      s.rotation = turn * s.rotation;
      s.translation = turn * s.translation + Vector3d(0.5, -0.3, 1.0);
      auto r = aligner->align(s.mesh);
      REQUIRE(r.ok());
      const Errors e = errors(r->transform, s);
      const std::string& start = r->start_names[static_cast<std::size_t>(r->start)];
      INFO("seed " << seed << ", start " << start << " of " << r->start_names.size() << ": rotation " << e.rotation_deg
                   << "°, translation " << e.translation_mm << " mm, scale " << e.scale_rel);
      CHECK(start.rfind("region ", 0) == 0);
      CHECK(e.rotation_deg < 0.5);
      CHECK(e.translation_mm < 1.0);
      CHECK(e.scale_rel < 0.005);
      if (seed == 21) {
        // ICP's first search radius (IcpOptions::first_radius) changes the cost only: searching every step
        // within its gate at once (0), or first within half the last trim distance (0.5, so that most
        // steps search again within the gate), gives the default's alignment, bit for bit, the
        // screening's RMS included.
        for (const double first : {0.0, 0.5}) {
          INFO("first radius " << first);
          align::AlignOptions other;
          other.icp.first_radius = first;
          auto w = aligner->align(s.mesh, other);
          REQUIRE(w.ok());
          check_same_alignment(*w, *r);
          CHECK(w->rms == r->rms);
          CHECK(w->start == r->start);
        }
      }
    }
  }
}

TEST_CASE("alignment with landmarks, progress, cancel and bad options", "[align]") {
  const synth::FaceClass& fc = mean_only_class();
  synth::ScanOptions o;
  o.min_vertices = 3000;
  o.max_vertices = 4000;
  o.rotate_deg = 120;
  auto scan = synth::make_scan(fc, o, 12);
  REQUIRE(scan.ok());
  // Landmarks: five reference vertices and where the scan's true similarity puts them.
  align::AlignOptions ao;
  align::Landmarks lm;
  lm.reference.resize(3, 5);
  lm.scan.resize(3, 5);
  const Eigen::Matrix4d tm = scan->transform();
  for (int k = 0; k < 5; ++k) {
    const Vector3d x = fc.reference.positions.col(k * 800 + 300).cast<double>();
    lm.reference.col(k) = x;
    lm.scan.col(k) = (tm * x.homogeneous()).head<3>();
  }
  ao.landmarks = lm;
  ao.refine_landmarks = false;
  auto exact = align::align_to_reference(scan->mesh, fc.reference, ao);
  REQUIRE(exact.ok());
  CHECK(exact->start_names == std::vector<std::string>{"landmarks"});
  const Errors e = errors(exact->transform, *scan);
  CHECK(e.rotation_deg < 1e-6);
  CHECK(e.translation_mm < 1e-6);
  ao.refine_landmarks = true;
  auto refined = align::align_to_reference(scan->mesh, fc.reference, ao);
  REQUIRE(refined.ok());
  CHECK(errors(refined->transform, *scan).rotation_deg < 0.5);

  int reports = 0;
  double last = -1.0;
  CallbackProgress progress([&](std::string_view phase, double f, std::string_view) {
    CHECK(phase == "align");
    CHECK(f >= last);
    last = f;
    ++reports;
  });
  // One worker: every start's screening reports (with more, only those the calling thread screens do).
  align::AlignOptions serial;
  serial.threads = 1;
  auto r = align::align_to_reference(scan->mesh, fc.reference, serial, &progress);
  REQUIRE(r.ok());
  CHECK(reports >= 9);
  CHECK(last == 1.0);
  CancelToken cancel;
  cancel.cancel();
  CHECK(align::align_to_reference(scan->mesh, fc.reference, {}, nullptr, &cancel).status().code() == StatusCode::kCancelled);

  align::AlignOptions bad;
  bad.icp.trim_fraction = 0.0;
  CHECK(align::Aligner::create(fc.reference, bad).status().code() == StatusCode::kInvalidArgument);
  bad = {};
  bad.icp.max_scale_change = 0.5;
  CHECK(align::Aligner::create(fc.reference, bad).status().code() == StatusCode::kInvalidArgument);
  for (int k = 0; k < 11; ++k) {
    bad = {};
    if (k == 9) bad.scale_search_overlap = -0.5;
    if (k == 10) bad.scale_search_overlap = std::nan("");
    if (k == 7) bad.icp.first_radius = -1.0;
    if (k == 8) bad.icp.first_radius = std::numeric_limits<double>::infinity();
    if (k == 5) bad.prescreen_iterations = -1;
    if (k == 6) bad.prescreen_keep = 0;
    if (k == 0) bad.region_size_ratio = -1.0;
    if (k == 1) bad.max_regions = 0;
    if (k == 2) bad.region_spacing = 0.0;
    if (k == 3) bad.region_coarse_points = 5;
    if (k == 4) bad.threads = -1;
    CHECK(align::Aligner::create(fc.reference, bad).status().code() == StatusCode::kInvalidArgument);
  }
  // The two-round screening (the default) against one round: on this scan, turned up to 120°, the same
  // winning start, and the same transform to within the final refinement's tolerance.
  align::AlignOptions one_round;
  one_round.prescreen_iterations = 0;
  const auto two = align::align_to_reference(scan->mesh, fc.reference, {});
  const auto one = align::align_to_reference(scan->mesh, fc.reference, one_round);
  REQUIRE(two.ok());
  REQUIRE(one.ok());
  CHECK(two->start_names[static_cast<std::size_t>(two->start)] == one->start_names[static_cast<std::size_t>(one->start)]);
  CHECK((two->transform.matrix() - one->transform.matrix()).norm() < 1e-3);
  mesh::Mesh tiny;
  tiny.positions = Matrix3Xf::Random(3, 5);
  tiny.triangles = Matrix3Xi(3, 0);
  auto a = align::Aligner::create(fc.reference);
  REQUIRE(a.ok());
  CHECK(a->align(tiny).status().code() == StatusCode::kInvalidArgument);
}
