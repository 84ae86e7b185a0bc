// Statismo / Basel Face Model HDF5 files (rmorph/io/statismo.hpp), natively. The files with known content
// are written here with raw libhdf5 calls (not rmorph's writer), so the reader is checked against an
// independent writer and the writer against the reader.
#include <hdf5.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <algorithm>
#include <fstream>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "rmorph/fit/fit.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/statismo.hpp"
#include "rmorph/model/linear_model.hpp"
#include "io/hdf5_raw.hpp"
#include "test_util.hpp"

namespace rmorph {
namespace {

using Catch::Matchers::Contains;
using RowMatrixf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// ---- an independent statismo writer (raw libhdf5) --------------------------------------------------

struct RawGroup {
  VectorXf mean;      // 3n
  MatrixXf u;         // 3n × k, orthonormal columns
  VectorXf variance;  // k (any order)
  float noise = 0;
};

struct RawFile {
  int minor = 9;  // 8: pcaBasis = U·√λ; 9: U
  bool scalar_shape_one = false;  // scalars with shape (1,) instead of ()
  Matrix3Xf points;
  Matrix3Xi cells;
  RawGroup shape;
  std::optional<RawGroup> color, expression;
  std::string landmarks_json, landmarks_text;
};

void put(hid_t f, const std::string& path, hid_t type, const std::vector<hsize_t>& dims, const void* data) {
  REQUIRE(test::hdf5::put(f, path, type, dims, data));
}

void put_string(hid_t f, const std::string& path, const std::string& s) { REQUIRE(test::hdf5::put_string(f, path, s)); }

void put_group(hid_t f, const RawFile& r, const std::string& name, const RawGroup& g) {
  const std::vector<hsize_t> one = r.scalar_shape_one ? std::vector<hsize_t>{1} : std::vector<hsize_t>{};
  const auto d = static_cast<hsize_t>(g.mean.size()), k = static_cast<hsize_t>(g.u.cols());
  put(f, name + "/model/mean", H5T_NATIVE_FLOAT, {d}, g.mean.data());
  MatrixXf basis = g.u;
  if (r.minor == 8) {
    for (Eigen::Index j = 0; j < basis.cols(); ++j) basis.col(j) *= std::sqrt(g.variance[j]);
  }
  const RowMatrixf rows = basis;
  put(f, name + "/model/pcaBasis", H5T_NATIVE_FLOAT, {d, k}, rows.data());
  put(f, name + "/model/pcaVariance", H5T_NATIVE_FLOAT, {k}, g.variance.data());
  put(f, name + "/model/noiseVariance", H5T_NATIVE_FLOAT, one, &g.noise);
  const Eigen::Matrix<float, 3, Eigen::Dynamic, Eigen::RowMajor> p = r.points;
  const Eigen::Matrix<int, 3, Eigen::Dynamic, Eigen::RowMajor> c = r.cells;
  put(f, name + "/representer/points", H5T_NATIVE_FLOAT, {3, static_cast<hsize_t>(p.cols())}, p.data());
  put(f, name + "/representer/cells", H5T_NATIVE_INT, {3, static_cast<hsize_t>(c.cols())}, c.data());
}

void write_raw(const std::string& path, const RawFile& r) {
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  REQUIRE(f >= 0);
  const std::vector<hsize_t> one = r.scalar_shape_one ? std::vector<hsize_t>{1} : std::vector<hsize_t>{};
  const int major = 0;
  put(f, "version/majorVersion", H5T_NATIVE_INT, one, &major);
  put(f, "version/minorVersion", H5T_NATIVE_INT, one, &r.minor);
  put_group(f, r, "shape", r.shape);
  if (r.color) put_group(f, r, "color", *r.color);
  if (r.expression) put_group(f, r, "expression", *r.expression);
  if (!r.landmarks_json.empty()) put_string(f, "metadata/landmarks/json", r.landmarks_json);
  if (!r.landmarks_text.empty()) put_string(f, "metadata/landmarks/text", r.landmarks_text);
  H5Fclose(f);
}

// A small grid mesh of nx × ny vertices (z a bump), so the model has a valid surface.
// `normal_only`: shape and expression bases move vertices along z only (the grid's normal), which a
// surface fit can observe; otherwise every coordinate.
RawFile raw_model(std::mt19937& rng, int minor, bool color, bool expression, bool landmarks, bool normal_only = false) {
  const int nx = 8, ny = 6, n = nx * ny;
  RawFile r;
  r.minor = minor;
  r.points.resize(3, n);
  for (int y = 0; y < ny; ++y) {
    for (int x = 0; x < nx; ++x) {
      r.points.col(y * nx + x) = Vector3f(10.0f * x, 10.0f * y, 5.0f * std::sin(0.5f * x) * std::cos(0.4f * y));
    }
  }
  std::vector<Eigen::Vector3i> tris;
  for (int y = 0; y + 1 < ny; ++y) {
    for (int x = 0; x + 1 < nx; ++x) {
      const int a = y * nx + x;
      tris.emplace_back(a, a + 1, a + nx + 1);
      tris.emplace_back(a, a + nx + 1, a + nx);
    }
  }
  r.cells.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (std::size_t t = 0; t < tris.size(); ++t) r.cells.col(static_cast<Eigen::Index>(t)) = tris[t];
  std::normal_distribution<float> g(0, 1);
  const auto group = [&](int k, const VectorXf& mean, float scale, bool along_z = false) {
    RawGroup out;
    out.mean = mean;
    MatrixXf a(3 * n, k);
    for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = along_z && (i % (3 * n)) % 3 != 2 ? 0.0f : g(rng);
    out.u = Eigen::HouseholderQR<MatrixXf>(a).householderQ() * MatrixXf::Identity(3 * n, k);
    out.variance.resize(k);
    for (int j = 0; j < k; ++j) out.variance[j] = scale * static_cast<float>(1 + (j * 7) % k);  // distinct, unsorted
    out.noise = 0.25f * scale;
    return out;
  };
  r.shape = group(6, model::flatten(r.points), 4.0f, normal_only);
  if (color) {
    VectorXf c(3 * n);
    for (Eigen::Index i = 0; i < c.size(); ++i) c[i] = 0.3f + 0.4f * static_cast<float>(i % 5) / 5.0f;
    r.color = group(5, c, 0.001f);
  }
  if (expression) {
    VectorXf e(3 * n);
    for (Eigen::Index i = 0; i < e.size(); ++i) e[i] = 0.1f * g(rng);
    r.expression = group(4, e, 1.0f, normal_only);
  }
  if (landmarks) {
    if (minor == 9) {
      r.landmarks_json = R"([{"id":"nose.tip","coordinates":[35.0,25.0,4.5]},{"id":"chin","coordinates":[30,0,1]}])";
    } else {
      r.landmarks_text = "nose.tip 1 35.0 25.0 4.5\nchin 30 0 1\n";
    }
  }
  return r;
}

/// The largest principal angle (radians) between the column spaces of a and b (same rank).
double max_principal_angle(const MatrixXd& a, const MatrixXd& b) {
  const MatrixXd qa = Eigen::HouseholderQR<MatrixXd>(a).householderQ() * MatrixXd::Identity(a.rows(), a.cols());
  const MatrixXd qb = Eigen::HouseholderQR<MatrixXd>(b).householderQ() * MatrixXd::Identity(b.rows(), b.cols());
  const VectorXd s = Eigen::JacobiSVD<MatrixXd>(qa.transpose() * qb).singularValues();
  return std::acos(std::min(1.0, s.minCoeff()));
}

/// w² sorted descending.
VectorXd sorted_variances(const VectorXf& v) {
  std::vector<double> x(v.data(), v.data() + v.size());
  std::sort(x.rbegin(), x.rend());
  return Eigen::Map<VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
}

void check_group(const model::LinearModel& got, const RawGroup& want, const VectorXf& want_mean) {
  REQUIRE(got.components() == want.u.cols());
  CHECK((got.mean - want_mean).cwiseAbs().maxCoeff() < 1e-4f * (1.0f + want_mean.cwiseAbs().maxCoeff()));
  const VectorXd w2 = got.w.cwiseAbs2();
  const VectorXd expect = sorted_variances(want.variance);
  CHECK((w2 - expect).cwiseAbs().maxCoeff() < 1e-5 * expect.maxCoeff());
  CHECK(std::abs(got.sigma2 - want.noise) < 1e-6 * (1.0 + want.noise));
  CHECK(max_principal_angle(got.basis.cast<double>(), want.u.cast<double>()) < 1e-4);
  // Columns orthogonal with norms w (model::LinearModel's invariant).
  const MatrixXd gram = got.basis.cast<double>().transpose() * got.basis.cast<double>();
  CHECK((gram - MatrixXd(w2.asDiagonal())).cwiseAbs().maxCoeff() < 1e-4 * w2.maxCoeff());
}

/// Same model within float32 precision: means (relative `mean_tolerance`, absolute near 0), variances,
/// σ², landmarks, spans (principal angles below 1e-3 rad).
void check_same(const model::MorphableModel& a, const model::MorphableModel& b, float mean_tolerance = 1e-5f) {
  REQUIRE(a.num_vertices() == b.num_vertices());
  CHECK(a.triangles == b.triangles);
  CHECK(a.unit == b.unit);
  const auto same = [mean_tolerance](const model::LinearModel& x, const model::LinearModel& y) {
    REQUIRE(x.components() == y.components());
    REQUIRE(x.dim() == y.dim());
    if (x.dim() == 0) return;
    CHECK((x.mean - y.mean).cwiseAbs().maxCoeff() <= mean_tolerance * (1.0f + x.mean.cwiseAbs().maxCoeff()));
    CHECK((x.w - y.w).cwiseAbs().maxCoeff() <= 1e-4 * x.w.maxCoeff());
    CHECK(std::abs(x.sigma2 - y.sigma2) <= 1e-6 * (1.0 + x.sigma2));
    if (x.components() > 0) CHECK(max_principal_angle(x.basis.cast<double>(), y.basis.cast<double>()) < 1e-3);
  };
  same(a.shape, b.shape);
  same(a.texture, b.texture);
  same(a.expression, b.expression);
  REQUIRE(a.landmarks.size() == b.landmarks.size());
  for (std::size_t i = 0; i < a.landmarks.size(); ++i) {
    CHECK(a.landmarks[i].name == b.landmarks[i].name);
    CHECK((a.landmarks[i].point - b.landmarks[i].point).norm() < 1e-5 * (1.0 + a.landmarks[i].point.norm()));
  }
}

TEST_CASE("statismo: v0.8 and v0.9 files with known content read as their models, and export → import keeps them",
          "[io][statismo]") {
  const int minor = GENERATE(8, 9);
  const bool color = GENERATE(false, true);
  const bool expression = GENERATE(false, true);
  const bool landmarks = GENERATE(false, true);
  const bool scalar_one = GENERATE(false, true);
  CAPTURE(minor, color, expression, landmarks, scalar_one);
  std::mt19937 rng(static_cast<unsigned>(minor * 16 + color * 8 + expression * 4 + landmarks * 2 + scalar_one));
  RawFile raw = raw_model(rng, minor, color, expression, landmarks);
  raw.scalar_shape_one = scalar_one;
  const std::string dir = test::temp_dir("statismo-known");
  const std::string path = dir + "/known.h5";
  write_raw(path, raw);

  auto m = io::read_statismo(path);
  REQUIRE(m.ok());
  CHECK(m->unit == "mm");
  CHECK(m->num_vertices() == raw.points.cols());
  CHECK(m->triangles == raw.cells);
  // The mean face is s̄ + ē; the expression keeps ē apart.
  const VectorXf face = expression ? VectorXf(raw.shape.mean + raw.expression->mean) : raw.shape.mean;
  check_group(m->shape, raw.shape, face);
  CHECK(m->has_texture() == color);
  if (color) check_group(m->texture, *raw.color, raw.color->mean);
  CHECK(m->has_expression() == expression);
  if (expression) check_group(m->expression, *raw.expression, raw.expression->mean);
  if (landmarks) {
    REQUIRE(m->landmarks.size() == 2);
    CHECK(m->landmarks[0].name == "nose.tip");
    CHECK((m->landmarks[0].point - Vector3d(35, 25, 4.5)).norm() < 1e-12);
    CHECK(m->landmarks[1].name == "chin");
  } else {
    CHECK(m->landmarks.empty());
  }

  // import → export → import, and through the model GLB.
  REQUIRE(io::write_statismo(dir + "/exported.h5", *m).ok());
  auto again = io::read_statismo(dir + "/exported.h5");
  REQUIRE(again.ok());
  check_same(*m, *again);
  io::GlbWriteOptions exact;
  exact.targets = io::TargetStorage::kFloat32;
  REQUIRE(io::write_model(dir + "/model.glb", *m, exact).ok());
  auto glb = io::read_model(dir + "/model.glb");
  REQUIRE(glb.ok());
  check_same(*m, *glb);
  // Through the default (compact, quantized) GLB, as `rmorph import` then `rmorph export` go: the same
  // variances, σ², landmarks and spans; means within the quantization step (expression mean) or exact.
  REQUIRE(io::write_model(dir + "/compact.glb", *m).ok());
  auto compact = io::read_model(dir + "/compact.glb");
  REQUIRE(compact.ok());
  REQUIRE(io::write_statismo(dir + "/via_glb.h5", *compact).ok());
  auto via = io::read_statismo(dir + "/via_glb.h5");
  REQUIRE(via.ok());
  check_same(*m, *via, /*mean_tolerance=*/1e-3);

  // The unit: statismo has none; rmorph's export records it (metadata/rmorph/unit), an option overrides.
  model::MorphableModel in_cm = *m;
  in_cm.unit = "cm";
  REQUIRE(io::write_statismo(dir + "/cm.h5", in_cm).ok());
  auto cm = io::read_statismo(dir + "/cm.h5");
  REQUIRE(cm.ok());
  CHECK(cm->unit == "cm");
  io::StatismoOptions as_m;
  as_m.unit = "m";
  auto forced = io::read_statismo(dir + "/cm.h5", as_m);
  REQUIRE(forced.ok());
  CHECK(forced->unit == "m");
}

TEST_CASE("statismo: an expression model fits a scan with an expression better than its shape alone", "[io][statismo][fit]") {
  std::mt19937 rng(7);
  const RawFile raw = raw_model(rng, 9, false, true, false, /*normal_only=*/true);
  const std::string dir = test::temp_dir("statismo-fit");
  write_raw(dir + "/m.h5", raw);
  auto m = io::read_statismo(dir + "/m.h5");
  REQUIRE(m.ok());
  // The scan: the model's own instance with α and γ, in the model frame.
  VectorXd alpha(6), gamma(4);
  alpha << 1.0, -0.5, 0.3, 0.0, 0.2, -0.1;
  gamma << 1.5, -1.0, 0.5, 0.8;
  const mesh::Mesh scan = model::instance(*m, alpha, VectorXd(), gamma);
  model::MorphableModel neutral = *m;
  neutral.expression = {};
  fit::FitOptions fo;
  fo.initial_pose = fit::Pose{};
  fo.refuse_mean_alpha2 = 0;
  fo.samples_first = fo.samples_last = static_cast<int>(scan.num_vertices());
  fo.components_first = 10;
  fo.sigma2_data = 1e-4;  // the data, not the prior, decides (the scan is noise-free)
  auto with = fit::fit(*m, scan, fo);
  auto without = fit::fit(neutral, scan, fo);
  REQUIRE(with.ok());
  REQUIRE(without.ok());
  REQUIRE(with->gamma.size() == 4);
  CHECK(without->gamma.size() == 0);
  const auto rms = [&](const mesh::Mesh& a) {
    return std::sqrt((a.positions - scan.positions).colwise().squaredNorm().mean());
  };
  INFO("rms with expression " << rms(with->approximation) << ", without " << rms(without->approximation));
  CHECK(rms(with->approximation) < 0.5 * rms(without->approximation));
  CHECK((with->gamma - gamma).norm() < 0.5 * gamma.norm());
  // The eq. 8 reconstruction solves shape and expression jointly too.
  auto rec = model::Reconstructor::create(*m, scan);
  REQUIRE(rec.ok());
  CHECK(rec->expression_coefficients(0.0).size() == 4);
  CHECK(rms(rec->at(0.0, 0.0)) < 1e-3);
  // Through the page's shared InferenceBasis (the joint [C_s | C_e] made once): the same solution.
  auto shared = model::Reconstructor::create(*m, scan, model::InferenceBasis::make(*m, true));
  REQUIRE(shared.ok());
  CHECK(shared->shape_coefficients(1e-6) == rec->shape_coefficients(1e-6));
  CHECK(shared->expression_coefficients(1e-6) == rec->expression_coefficients(1e-6));
  CHECK(model::Reconstructor::create(neutral, scan, model::InferenceBasis::make(*m, false)).status().message() ==
        "the inference basis was made for another model");
}

TEST_CASE("statismo: the scalismo-faces test models read, export and read back the same", "[io][statismo][shared]") {
  const std::string dir = std::string(RMORPH_SHARED_STATISMO_DIR);
  struct Expect {
    const char* file;
    Eigen::Index vertices, shape, color, expression;
    std::size_t landmarks;
    double sigma2;
  };
  const Expect e = GENERATE(Expect{"random-momo.h5", 25, 10, 10, 10, 5, 0.1},
                            Expect{"random-l4.h5", 1529, 19, 19, 0, 0, 0.01234});
  const std::string path = dir + "/" + e.file;
  if (!std::filesystem::exists(path)) {
    WARN("skipped: " << path << " is absent (../shared/data/statismo)");
    return;
  }
  auto m = io::read_statismo(path);
  REQUIRE(m.ok());
  CHECK(m->num_vertices() == e.vertices);
  CHECK(m->shape.components() == e.shape);
  CHECK(m->texture.components() == e.color);
  CHECK(m->expression.components() == e.expression);
  if (e.landmarks > 0) CHECK(m->landmarks.size() == e.landmarks);
  if (std::string(e.file) == "random-l4.h5") CHECK(m->landmarks.size() > 10);  // text landmarks, one per line
  CHECK(std::abs(m->shape.sigma2 - e.sigma2) < 1e-6);
  const std::string tmp = test::temp_dir("statismo-shared");
  REQUIRE(io::write_statismo(tmp + "/out.h5", *m).ok());
  auto again = io::read_statismo(tmp + "/out.h5");
  REQUIRE(again.ok());
  check_same(*m, *again);
}

// ---- broken files --------------------------------------------------------------------------------

TEST_CASE("statismo: broken files give one message naming what is wrong", "[io][statismo][bad]") {
  const std::string dir = test::temp_dir("statismo-bad");
  std::mt19937 rng(3);
  const auto expect = [](const std::string& path, const std::string& part) {
    auto m = io::read_statismo(path);
    REQUIRE_FALSE(m.ok());
    INFO(m.status().message());
    CHECK_THAT(m.status().message(), Contains(io::file_name(path) + ": "));
    CHECK_THAT(m.status().message(), Contains(part));
  };
  { std::ofstream(dir + "/empty.h5"); }
  expect(dir + "/empty.h5", "empty file");
  { std::ofstream(dir + "/text.h5") << "this is not a model\n"; }
  expect(dir + "/text.h5", "not an HDF5 file");
  expect(dir + "/missing.h5", "cannot open");

  const RawFile good = raw_model(rng, 9, true, true, true);
  write_raw(dir + "/good.h5", good);
  auto bytes = io::read_file(dir + "/good.h5");
  REQUIRE(bytes.ok());
  {  // truncated: the first 40 % of a good file
    std::vector<std::uint8_t> part(bytes->begin(), bytes->begin() + static_cast<std::ptrdiff_t>(bytes->size() * 2 / 5));
    REQUIRE(io::write_file_atomic(dir + "/truncated.h5", std::span<const std::uint8_t>(part)).ok());
    auto m = io::read_statismo(dir + "/truncated.h5");
    REQUIRE_FALSE(m.ok());
    CHECK_THAT(m.status().message(), Contains("truncated.h5: "));
  }
  {
    RawFile r = good;
    r.shape.mean[12] = std::nanf("");
    write_raw(dir + "/nan.h5", r);
    expect(dir + "/nan.h5", "shape/model/mean[12] is not finite");
  }
  {
    RawFile r = good;
    r.cells(1, 3) = 999;
    write_raw(dir + "/cells.h5", r);
    expect(dir + "/cells.h5", "refers to vertex 999 of 48");
  }
  {
    RawFile r = good;
    r.shape.variance[2] = -1;
    write_raw(dir + "/negative.h5", r);
    expect(dir + "/negative.h5", "pcaVariance[2]");
  }
  {
    RawFile r = good;
    r.color->mean.conservativeResize(30);
    r.color->u.conservativeResize(30, Eigen::NoChange);
    write_raw(dir + "/color_size.h5", r);
    expect(dir + "/color_size.h5", "color/model/mean has 10 vertices, shape 48");
  }
  {
    RawFile r = good;
    r.landmarks_json = "[{\"id\":\"x\",\"coordinates\":[1,2]}]";
    write_raw(dir + "/landmarks.h5", r);
    expect(dir + "/landmarks.h5", "metadata/landmarks/json[0].coordinates");
  }
  {  // a model without a shape group
    const hid_t f = H5Fcreate((dir + "/noshape.h5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    const int v = 9;
    put(f, "version/minorVersion", H5T_NATIVE_INT, {}, &v);
    H5Fclose(f);
    expect(dir + "/noshape.h5", "shape/model/mean is missing");
  }
  // Nothing was written beside the inputs.
  CHECK_FALSE(std::filesystem::exists(dir + "/truncated.glb"));
}

TEST_CASE("statismo: the broken-file corpus gives one clean message each", "[io][statismo][bad]") {
  const std::filesystem::path dir = test::data_path("statismo");
  int seen = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".h5" || entry.path().filename().string().rfind("bad_", 0) != 0) continue;
    ++seen;
    auto m = io::read_statismo(entry.path().string());
    INFO(entry.path().filename().string());
    REQUIRE_FALSE(m.ok());
    CHECK_THAT(m.status().message(), Contains(entry.path().filename().string() + ": "));
    CHECK(m.status().message().find('\n') == std::string::npos);
  }
  CHECK(seen >= 8);
}

}  // namespace
}  // namespace rmorph
