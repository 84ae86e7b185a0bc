// Properties of the ground-truth scan generator (issue 3's done-when list).
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <set>
#include <tuple>

#include "rmorph/eval/surface_distance.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/synth/dataset.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "test_util.hpp"

using namespace rmorph;

namespace {

const synth::FaceClass& procedural() {
  static const synth::FaceClass fc = *synth::procedural_face_class();
  return fc;
}

synth::ScanOptions small(double missing = 0.2) {
  synth::ScanOptions o;
  o.min_vertices = 5000;
  o.max_vertices = 8000;
  o.missing = missing;
  return o;
}

}  // namespace

TEST_CASE("procedural face class has 12 orthogonal shape modes with descending variances", "[synth]") {
  const synth::FaceClass& fc = procedural();
  REQUIRE(fc.shape_components() == 12);
  REQUIRE(fc.color_components() == 6);
  REQUIRE(fc.shape_modes.rows() == 3 * fc.num_vertices());
  for (int i = 0; i < 12; ++i) {
    CHECK(fc.shape_variances[i] > 0.0);
    if (i > 0) CHECK(fc.shape_variances[i] <= fc.shape_variances[i - 1]);
    CHECK(fc.shape_modes.col(i).cast<double>().squaredNorm() == Approx(fc.shape_variances[i]).epsilon(1e-4));
    for (int j = 0; j < i; ++j) {
      const double c = fc.shape_modes.col(i).cast<double>().dot(fc.shape_modes.col(j).cast<double>());
      CHECK(std::abs(c) < 1e-4 * std::sqrt(fc.shape_variances[i] * fc.shape_variances[j]));
    }
  }
}

TEST_CASE("same seed gives the same bytes, another seed other bytes", "[synth]") {
  const auto a = synth::encode_scan(*synth::make_scan(procedural(), small(), 7), 0, "mm");
  const auto b = synth::encode_scan(*synth::make_scan(procedural(), small(), 7), 0, "mm");
  const auto c = synth::encode_scan(*synth::make_scan(procedural(), small(), 8), 0, "mm");
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  CHECK(a->ply == b->ply);
  CHECK(a->truth_bin == b->truth_bin);
  CHECK(a->face_ply == b->face_ply);
  CHECK(a->truth_json == b->truth_json);
  CHECK(a->ply != c->ply);
}

TEST_CASE("the missing fraction is within 2 points of the one asked", "[synth]") {
  for (const double ask : {0.0, 0.1, 0.3, 0.45, 0.6}) {
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      const auto scan = synth::make_scan(procedural(), small(ask), seed);
      REQUIRE(scan.ok());
      INFO("ask " << ask << " seed " << seed << " got " << scan->missing_fraction);
      CHECK(std::abs(scan->missing_fraction - ask) <= 0.02);
      const double n = static_cast<double>(scan->mesh.num_vertices());
      CHECK(std::abs((1.0 - n / static_cast<double>(scan->complete_vertices)) - scan->missing_fraction) < 1e-12);
    }
  }
}

TEST_CASE("vertex counts follow --vertices and vary between scans", "[synth]") {
  synth::ScanOptions o = small();
  std::set<Eigen::Index> counts;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const auto scan = synth::make_scan(procedural(), o, seed);
    REQUIRE(scan.ok());
    const Eigen::Index n = scan->mesh.num_vertices();
    CHECK(n >= 0.9 * o.min_vertices);
    CHECK(n <= 1.1 * o.max_vertices);
    counts.insert(n);
    CHECK(mesh::validate(scan->mesh).ok());
  }
  CHECK(counts.size() >= 3);
}

TEST_CASE("every ground-truth point lies on its scan's surface before noise", "[synth]") {
  synth::ScanOptions o = small(0.3);
  o.noise_mm = 0.0;
  o.outlier_fraction = 0.0;
  o.rotate_deg = 40.0;
  const auto scan = synth::make_scan(procedural(), o, 3);
  REQUIRE(scan.ok());
  const Matrix3Xf truth = synth::truth_points(scan->face, scan->ref_triangle, scan->barycentric);
  const Eigen::Matrix4d m = scan->transform();
  const Matrix3Xf in_scan =
      ((m.topLeftCorner<3, 3>() * truth.cast<double>()).colwise() + m.topRightCorner<3, 1>()).cast<float>();
  const auto d = eval::point_to_surface(in_scan, scan->mesh);
  REQUIRE(d.ok());
  const double size = mesh::bounds(scan->mesh).diagonal();
  INFO("max distance " << d->maxCoeff() << " of face size " << size);
  CHECK(d->maxCoeff() <= 1e-5 * size);
}

TEST_CASE("scan vertices are not reference vertices (at most 1 % coincide)", "[synth]") {
  synth::ScanOptions o = small(0.0);
  o.noise_mm = 0.0;
  o.outlier_fraction = 0.0;
  o.rotate_deg = 0.0;
  o.translate_m = 0.0;
  o.scale_jitter = 0.0;
  o.unit_factor = 1.0;
  const auto scan = synth::make_scan(procedural(), o, 5);
  REQUIRE(scan.ok());
  const double tol = 1e-6 * mesh::bounds(scan->face).diagonal();
  std::set<std::tuple<long, long, long>> cells;
  auto key = [&](const Vector3f& p, int dx, int dy, int dz) {
    return std::make_tuple(std::lround(std::floor(p.x() / tol)) + dx, std::lround(std::floor(p.y() / tol)) + dy,
                           std::lround(std::floor(p.z() / tol)) + dz);
  };
  for (Eigen::Index i = 0; i < scan->face.num_vertices(); ++i) cells.insert(key(scan->face.positions.col(i), 0, 0, 0));
  Eigen::Index same = 0;
  for (Eigen::Index i = 0; i < scan->mesh.num_vertices(); ++i) {
    bool hit = false;
    for (int dx = -1; dx <= 1 && !hit; ++dx)
      for (int dy = -1; dy <= 1 && !hit; ++dy)
        for (int dz = -1; dz <= 1 && !hit; ++dz) hit = cells.count(key(scan->mesh.positions.col(i), dx, dy, dz)) != 0;
    same += hit ? 1 : 0;
  }
  const double fraction = static_cast<double>(same) / static_cast<double>(scan->mesh.num_vertices());
  INFO("coinciding " << same << " of " << scan->mesh.num_vertices());
  CHECK(fraction <= 0.01);
}

TEST_CASE("colours are in [0, 1] even with strong colour noise", "[synth]") {
  synth::ScanOptions o = small();
  o.color_noise = 0.3;
  const auto scan = synth::make_scan(procedural(), o, 11);
  REQUIRE(scan.ok());
  REQUIRE(scan->mesh.has_colors());
  CHECK(scan->mesh.colors.minCoeff() >= 0.0f);
  CHECK(scan->mesh.colors.maxCoeff() <= 1.0f);
  CHECK(scan->face.colors.minCoeff() >= 0.0f);
  CHECK(scan->face.colors.maxCoeff() <= 1.0f);
}

TEST_CASE("bad scan options are refused with a message", "[synth]") {
  synth::ScanOptions o;
  o.missing = 0.7;
  CHECK(synth::make_scan(procedural(), o, 1).status().code() == StatusCode::kInvalidArgument);
  o = {};
  o.min_vertices = 9000;
  o.max_vertices = 8000;
  CHECK(synth::make_scan(procedural(), o, 1).status().code() == StatusCode::kInvalidArgument);
  CHECK(!synth::unit_factor("inch").ok());
  CHECK(!synth::load_face_class("bogus", "").ok());
  const std::vector<std::uint8_t> junk(100, 7);
  CHECK(synth::ict_face_class(junk, "x.bin").status().code() == StatusCode::kInvalidData);
  CHECK(synth::parse_truth_binary(junk, "t.bin").status().code() == StatusCode::kInvalidData);
}

TEST_CASE("a data set on disk: manifest, scans and truth that reads back", "[synth]") {
  const std::string dir = test::temp_dir("synth_dataset");
  synth::DatasetOptions d;
  d.count = 2;
  d.seed = 42;
  d.scan = small();
  REQUIRE(synth::write_dataset(dir, d).ok());
  for (const char* name : {"dataset.json", "reference.ply", "scan_0000.ply", "scan_0001.truth.json",
                           "scan_0001.truth.bin", "scan_0001.face.ply"}) {
    CHECK(std::filesystem::exists(dir + "/" + name));
  }
  const auto bytes = io::read_file(dir + "/scan_0001.truth.bin");
  REQUIRE(bytes.ok());
  const auto truth = synth::parse_truth_binary(*bytes, "scan_0001.truth.bin");
  REQUIRE(truth.ok());
  const auto scan = synth::make_scan(procedural(), [&] { auto o = small(); o.unit_factor = 1000.0; return o; }(),
                                     synth::scan_seed(42, 1));
  REQUIRE(scan.ok());
  CHECK(truth->ref_triangle == scan->ref_triangle);
  CHECK(truth->barycentric == scan->barycentric);
}

TEST_CASE("the packed ICT face in the repository: the default model's source, and registered examples", "[synth][ict]") {
  // tools/default-model/ict_face.bin (pack_ict_face of ICT-FaceKit's face part): in every clone.
  const auto bytes = io::read_file(RMORPH_DEFAULT_ASSET);
  REQUIRE(bytes.ok());
  const auto fc = synth::ict_face_class(*bytes, "ict_face.bin");
  REQUIRE(fc.ok());
  CHECK(fc->num_vertices() == 9409);
  CHECK(fc->shape_components() == 100);
  // ICT's modes are orthogonal over the whole head; the packed face part's are rotated to its own
  // principal axes, so they are orthogonal again (to float32 rounding, 1e-4 relative).
  const MatrixXd g = fc->shape_modes.leftCols(10).cast<double>().transpose() * fc->shape_modes.leftCols(10).cast<double>();
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < i; ++j) CHECK(std::abs(g(i, j)) < 1e-4 * std::sqrt(g(i, i) * g(j, j)));
  CHECK(fc->shape_variances[0] > fc->shape_variances[99]);
  const double width = mesh::bounds(fc->reference).size().x();  // metres: an ICT face is about 0.15–0.2 m wide
  CHECK(width > 0.10);
  CHECK(width < 0.25);
  // The packed format refuses what is not it: truncated, wrong magic, a bad count.
  std::vector<std::uint8_t> cut(bytes->begin(), bytes->end() - 7);
  CHECK(synth::ict_face_class(cut, "cut.bin").status().message().find("cut.bin: expected") == 0);
  std::vector<std::uint8_t> wrong = *bytes;
  wrong[7] = 'X';
  CHECK(synth::ict_face_class(wrong, "wrong.bin").status().message() == "wrong.bin: not an ICTFACE1 or ICTFACEQ file");
  std::vector<std::uint8_t> counts = *bytes;
  counts[8] = 0;
  CHECK(synth::ict_face_class(counts, "counts.bin").status().message().find("counts.bin: expected 9409 vertices") == 0);
  // A registered example: reference topology, holes as asked, noise along the normal, the truth beside it.
  synth::ExampleOptions eo;
  eo.missing = 0.4;
  eo.noise_mm = 0.2;
  mesh::Mesh truth;
  const auto ex = synth::make_registered_example(*fc, eo, 5, &truth);
  REQUIRE(ex.ok());
  REQUIRE(ex->num_vertices() == 9409);
  CHECK(std::abs(1.0 - static_cast<double>(ex->num_valid()) / 9409.0 - 0.4) < 0.01);
  const double rms = std::sqrt((ex->positions - truth.positions).colwise().squaredNorm().mean());
  CHECK(rms == Approx(0.2e-3).epsilon(0.1));  // metres: the 0.2 mm noise, within 10 %
  CHECK(synth::make_registered_example(*fc, {.missing = 0.7}, 5).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("the ict source reads the shared ICT identity model", "[synth][ict]") {
  const std::string path = std::string(RMORPH_ICT_PATH);
  if (!std::filesystem::exists(path)) {
    WARN("skipped: the ICT-FaceKit identity model is not at " << path);
    return;
  }
  synth::IctClassOptions io;
  io.modes = 20;
  const auto bytes = io::read_file(path);
  REQUIRE(bytes.ok());
  const auto fc = synth::ict_face_class(*bytes, "ict_face_identity.bin", io);
  REQUIRE(fc.ok());
  CHECK(fc->num_vertices() == 11248);
  CHECK(fc->shape_components() == 20);
  CHECK(fc->shape_variances[0] > fc->shape_variances[19]);
  synth::ScanOptions o = small(0.25);
  o.noise_mm = 0.0;
  o.outlier_fraction = 0.0;
  const auto scan = synth::make_scan(*fc, o, 2);
  REQUIRE(scan.ok());
  CHECK(std::abs(scan->missing_fraction - 0.25) <= 0.02);
  CHECK(scan->mesh.num_vertices() >= 4000);
  CHECK(scan->mesh.colors.minCoeff() >= 0.0f);
  CHECK(scan->mesh.colors.maxCoeff() <= 1.0f);
  const double head = mesh::bounds(scan->face).size().x();  // metres: an ICT head is about 0.15 m wide
  CHECK(head > 0.10);
  CHECK(head < 0.25);
}

TEST_CASE("exaggerate scales the true shape coefficients, nothing else", "[synth]") {
  synth::ScanOptions o = small();
  const auto plain = synth::make_scan(procedural(), o, 11);
  o.exaggerate = 2.0;
  const auto caricature = synth::make_scan(procedural(), o, 11);
  REQUIRE(plain.ok());
  REQUIRE(caricature.ok());
  CHECK((caricature->shape_coefficients - 2.0 * plain->shape_coefficients).norm() < 1e-12);
  CHECK((caricature->color_coefficients - plain->color_coefficients).norm() == 0.0);
  o.exaggerate = 6.0;
  const auto bad = synth::make_scan(procedural(), o, 11);
  CHECK(bad.status().code() == StatusCode::kInvalidArgument);
  CHECK_THAT(bad.status().message(), Catch::Matchers::Contains("exaggerate"));
}
