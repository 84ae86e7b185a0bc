// Tests of the rmorph model file (GLB with morph targets and asset.extras.rmorph) and of mesh GLB export.
// GLBs are inspected by parsing their JSON chunk with nlohmann and reading their BIN chunk by hand, so
// these tests do not depend on tinygltf. model.glb and mesh.glb are left in tests/tmp/model_file-<pid> for
// the gltf-validator check of the npm side.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "test_util.hpp"

namespace {

using json = nlohmann::json;
using rmorph::StatusCode;
namespace io = rmorph::io;
namespace model = rmorph::model;
using Bytes = std::vector<std::uint8_t>;

/// One folder for the whole run (temp_dir empties it, so it is made once).
const std::string& out_dir() {
  static const std::string dir = rmorph::test::temp_dir("model_file");
  return dir;
}

std::uint32_t get_u32(const Bytes& b, std::size_t at) {
  return static_cast<std::uint32_t>(b[at]) | (static_cast<std::uint32_t>(b[at + 1]) << 8) |
         (static_cast<std::uint32_t>(b[at + 2]) << 16) | (static_cast<std::uint32_t>(b[at + 3]) << 24);
}
void put_u32(Bytes& b, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
}

/// A GLB taken apart: its JSON and its BIN chunk payload.
struct Glb {
  json doc;
  Bytes bin;
};

Glb split(const Bytes& glb) {
  REQUIRE(glb.size() >= 20);
  REQUIRE(get_u32(glb, 0) == 0x46546C67u);
  REQUIRE(get_u32(glb, 4) == 2u);
  REQUIRE(get_u32(glb, 8) == glb.size());
  const std::size_t json_len = get_u32(glb, 12);
  REQUIRE(get_u32(glb, 16) == 0x4E4F534Au);
  REQUIRE(json_len % 4 == 0);
  Glb g;
  g.doc = json::parse(glb.begin() + 20, glb.begin() + 20 + static_cast<std::ptrdiff_t>(json_len));
  const std::size_t pos = 20 + json_len;
  if (pos < glb.size()) {
    const std::size_t bin_len = get_u32(glb, pos);
    REQUIRE(get_u32(glb, pos + 4) == 0x004E4942u);
    REQUIRE(pos + 8 + bin_len == glb.size());
    g.bin.assign(glb.begin() + static_cast<std::ptrdiff_t>(pos + 8), glb.end());
  }
  return g;
}

/// A GLB container with correct lengths around `doc` and `bin`.
Bytes join(const json& doc, const Bytes& bin) {
  std::string text = doc.dump();
  while (text.size() % 4 != 0) text.push_back(' ');
  Bytes padded_bin = bin;
  while (padded_bin.size() % 4 != 0) padded_bin.push_back(0);
  const std::size_t total = 12 + 8 + text.size() + (bin.empty() ? 0 : 8 + padded_bin.size());
  Bytes out(20, 0);
  put_u32(out, 0, 0x46546C67u);
  put_u32(out, 4, 2);
  put_u32(out, 8, static_cast<std::uint32_t>(total));
  put_u32(out, 12, static_cast<std::uint32_t>(text.size()));
  put_u32(out, 16, 0x4E4F534Au);
  out.insert(out.end(), text.begin(), text.end());
  if (!bin.empty()) {
    const std::size_t at = out.size();
    out.resize(at + 8);
    put_u32(out, at, static_cast<std::uint32_t>(padded_bin.size()));
    put_u32(out, at + 4, 0x004E4942u);
    out.insert(out.end(), padded_bin.begin(), padded_bin.end());
  }
  return out;
}

template <typename Edit>
Bytes edited(const Bytes& glb, Edit edit) {
  Glb g = split(glb);
  edit(g.doc, g.bin);
  return join(g.doc, g.bin);
}

/// Byte offset in the BIN chunk of accessor `a`'s first element.
std::size_t data_offset(const json& doc, int a) {
  const json& acc = doc["accessors"][static_cast<std::size_t>(a)];
  const json& view = doc["bufferViews"][acc["bufferView"].get<std::size_t>()];
  return view.value("byteOffset", std::size_t{0}) + acc.value("byteOffset", std::size_t{0});
}

/// The floats of a tightly packed FLOAT accessor (zeros when it has no bufferView).
std::vector<float> accessor_floats(const Glb& g, int a) {
  const json& acc = g.doc["accessors"][static_cast<std::size_t>(a)];
  REQUIRE(acc["componentType"] == 5126);
  const std::size_t comps = acc["type"] == "VEC3" ? 3 : (acc["type"] == "VEC4" ? 4 : 1);
  std::vector<float> out(acc["count"].get<std::size_t>() * comps, 0.0f);
  if (!acc.contains("bufferView")) return out;
  const std::size_t off = data_offset(g.doc, a);
  REQUIRE(off + out.size() * 4 <= g.bin.size());
  std::memcpy(out.data(), g.bin.data() + off, out.size() * 4);
  return out;
}

std::vector<std::uint32_t> accessor_indices(const Glb& g, int a) {
  const json& acc = g.doc["accessors"][static_cast<std::size_t>(a)];
  REQUIRE(acc["componentType"] == 5125);
  std::vector<std::uint32_t> out(acc["count"].get<std::size_t>());
  const std::size_t off = data_offset(g.doc, a);
  REQUIRE(off + out.size() * 4 <= g.bin.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = get_u32(g.bin, off + 4 * i);
  return out;
}

/// Per-component min and max of VEC3 data.
void bounds3(const float* v, std::size_t count, double lo[3], double hi[3]) {
  for (int c = 0; c < 3; ++c) {
    lo[c] = std::numeric_limits<double>::infinity();
    hi[c] = -lo[c];
  }
  for (std::size_t i = 0; i < count; ++i) {
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], static_cast<double>(v[3 * i + static_cast<std::size_t>(c)]));
      hi[c] = std::max(hi[c], static_cast<double>(v[3 * i + static_cast<std::size_t>(c)]));
    }
  }
}

template <typename A, typename B>
bool bit_equal(const A& a, const B& b) {
  const std::size_t bytes = sizeof(typename A::Scalar) * static_cast<std::size_t>(a.size());
  return a.rows() == b.rows() && a.cols() == b.cols() && (bytes == 0 || std::memcmp(a.data(), b.data(), bytes) == 0);
}

/// A g×g grid sheet with a bump, in `unit` (the same physical size whatever the unit), and random
/// orthogonal bases with column norms wᵢ (descending).
model::MorphableModel make_model(int g, int ks, int kt, bool textured, const std::string& unit, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const double scale = unit == "mm" ? 1000.0 : (unit == "cm" ? 100.0 : 1.0);
  const Eigen::Index n = g * g;
  model::MorphableModel m;
  m.unit = unit;
  m.num_examples = 17;
  m.generator = "test_model_file (seed " + std::to_string(seed) + ")";
  m.shape.mean.resize(3 * n);
  for (int j = 0; j < g; ++j) {
    for (int i = 0; i < g; ++i) {
      const Eigen::Index v = j * g + i;
      m.shape.mean[3 * v + 0] = static_cast<float>(scale * (0.013 * i - 0.05 + 1e-4 * uniform(rng)));
      m.shape.mean[3 * v + 1] = static_cast<float>(scale * (0.017 * j + 0.1));
      m.shape.mean[3 * v + 2] = static_cast<float>(scale * 0.02 * std::sin(0.7 * i) * std::cos(0.5 * j));
    }
  }
  m.triangles.resize(3, 2 * (g - 1) * (g - 1));
  Eigen::Index t = 0;
  for (int j = 0; j + 1 < g; ++j) {
    for (int i = 0; i + 1 < g; ++i) {
      const int a = j * g + i;
      m.triangles.col(t++) << a, a + 1, a + g + 1;
      m.triangles.col(t++) << a, a + g + 1, a + g;
    }
  }
  auto basis = [&](Eigen::Index d, int k, double w0, model::LinearModel* lm) {
    Eigen::MatrixXd q(d, k);
    for (Eigen::Index r = 0; r < d; ++r) {
      for (int c = 0; c < k; ++c) q(r, c) = normal(rng);
    }
    for (int c = 0; c < k; ++c) {  // Gram-Schmidt
      for (int p = 0; p < c; ++p) q.col(c) -= q.col(p).dot(q.col(c)) * q.col(p);
      q.col(c).normalize();
    }
    lm->w.resize(k);
    for (int c = 0; c < k; ++c) lm->w[c] = w0 * std::pow(0.7, c) * (1.0 + 0.01 * uniform(rng));
    lm->basis = (q * lm->w.asDiagonal()).cast<float>();
  };
  basis(3 * n, ks, 0.01 * scale, &m.shape);
  m.shape.sigma2 = 1e-6 * scale * scale / 3.0;
  if (textured) {
    m.texture.mean.resize(3 * n);
    for (Eigen::Index i = 0; i < 3 * n; ++i) m.texture.mean[i] = static_cast<float>(0.2 + 0.6 * uniform(rng));
    basis(3 * n, kt, 0.1, &m.texture);
    m.texture.sigma2 = 0.001 / 7.0;
  }
  return m;
}

rmorph::mesh::Mesh grid_mesh(int g, bool colored) {
  const model::MorphableModel m = make_model(g, 0, 0, colored, "m", 5);
  rmorph::mesh::Mesh mesh;
  mesh.positions = Eigen::Map<const rmorph::Matrix3Xf>(m.shape.mean.data(), 3, m.num_vertices());
  if (colored) mesh.colors = Eigen::Map<const rmorph::Matrix3Xf>(m.texture.mean.data(), 3, m.num_vertices());
  mesh.triangles = m.triangles;
  return mesh;
}

/// The model as a GLB with float32 targets: the layout most tests below take apart (the compact storage,
/// the default, has its own tests at the end).
Bytes to_glb(const model::MorphableModel& m) {
  io::GlbWriteOptions options;
  options.targets = io::TargetStorage::kFloat32;
  auto glb = io::model_to_glb(m, options);
  INFO(glb.status().message());
  REQUIRE(glb.ok());
  return std::move(glb).value();
}

/// model_from_glb must fail with `code` and a message "bad.glb: …" containing `part`.
void expect_refused(const Bytes& bytes, StatusCode code, const std::string& part) {
  const auto r = io::model_from_glb(bytes, "bad.glb");
  REQUIRE_FALSE(r.ok());
  INFO(r.status().message());
  CHECK(r.status().code() == code);
  CHECK(r.status().message().rfind("bad.glb: ", 0) == 0);
  CHECK(r.status().message().find(part) != std::string::npos);
}

int position_accessor(const json& doc) {
  return doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"].get<int>();
}

#ifndef __EMSCRIPTEN__  // Draco is native only
TEST_CASE("a Draco model: base mesh within quantization, vertex order and targets exact", "[model_file][draco]") {
  const model::MorphableModel m = make_model(9, 5, 3, true, "m", 21);
  io::GlbWriteOptions options;
  options.draco = true;
  options.targets = io::TargetStorage::kFloat32;
  const auto glb = io::model_to_glb(m, options);
  REQUIRE(glb.ok());
  const Glb g = split(*glb);
  // The extension is used and required; the base primitive's attributes have no bufferView, the morph
  // targets do (plain accessors, as KHR_draco_mesh_compression requires).
  CHECK(g.doc["extensionsRequired"] == json::array({"KHR_draco_mesh_compression"}));
  const json& prim = g.doc["meshes"][0]["primitives"][0];
  REQUIRE(prim["extensions"].contains("KHR_draco_mesh_compression"));
  CHECK_FALSE(g.doc["accessors"][prim["attributes"]["POSITION"].get<int>()].contains("bufferView"));
  CHECK(g.doc["accessors"][prim["targets"][0]["POSITION"].get<int>()].contains("bufferView"));
  const auto r = io::model_from_glb(*glb, "draco.glb");
  REQUIRE(r.ok());
  CHECK(r->triangles == m.triangles);  // sequential encoding: the order is kept
  CHECK(r->shape.basis == m.shape.basis);
  CHECK(r->texture.basis == m.texture.basis);
  CHECK(r->shape.w == m.shape.w);
  // Positions are quantized to 14 bits over the bounding box, colours to 10 bits over [0, 1].
  const double extent = [&] {
    const Eigen::Map<const rmorph::Matrix3Xf> p(m.shape.mean.data(), 3, m.num_vertices());
    return static_cast<double>((p.rowwise().maxCoeff() - p.rowwise().minCoeff()).maxCoeff());
  }();
  const double tol = extent / 16383.0 * 0.5 * 1.01 + 1e-6;
  CHECK((r->shape.mean - m.shape.mean).cwiseAbs().maxCoeff() <= tol);
  CHECK((r->texture.mean - m.texture.mean).cwiseAbs().maxCoeff() <= 1.0 / 1023.0 * 0.5 * 1.01 + 1e-6);
  CHECK(glb->size() < to_glb(m).size());
}

#endif

}  // namespace

TEST_CASE("meters_per_unit knows m, cm and mm", "[model_file]") {
  CHECK(io::meters_per_unit("m") == 1.0);
  CHECK(io::meters_per_unit("cm") == 0.01);
  CHECK(io::meters_per_unit("mm") == 0.001);
  CHECK(io::meters_per_unit("ft") == 0.0);
  CHECK(io::meters_per_unit("") == 0.0);
  CHECK(io::meters_per_unit("M") == 0.0);
}

TEST_CASE("a textured model in metres round-trips bit-exactly", "[model_file]") {
  const model::MorphableModel m = make_model(7, 5, 3, true, "m", 1);
  REQUIRE(m.check().ok());
  const auto back = io::model_from_glb(to_glb(m), "model.glb");
  INFO(back.status().message());
  REQUIRE(back.ok());
  CHECK(bit_equal(back->shape.mean, m.shape.mean));
  CHECK(bit_equal(back->shape.basis, m.shape.basis));
  CHECK(bit_equal(back->shape.w, m.shape.w));
  CHECK(back->shape.sigma2 == m.shape.sigma2);
  CHECK(bit_equal(back->texture.mean, m.texture.mean));
  CHECK(bit_equal(back->texture.basis, m.texture.basis));
  CHECK(bit_equal(back->texture.w, m.texture.w));
  CHECK(back->texture.sigma2 == m.texture.sigma2);
  CHECK(bit_equal(back->triangles, m.triangles));
  CHECK(back->unit == "m");
  CHECK(back->num_examples == 17);
  CHECK(back->generator == m.generator);
}

TEST_CASE("an untextured model has no COLOR_0 and no texture components", "[model_file]") {
  const model::MorphableModel m = make_model(5, 3, 0, false, "m", 2);
  const Bytes glb = to_glb(m);
  const Glb g = split(glb);
  const json& prim = g.doc["meshes"][0]["primitives"][0];
  CHECK_FALSE(prim["attributes"].contains("COLOR_0"));
  REQUIRE(prim["targets"].size() == 3);
  for (const json& t : prim["targets"]) {
    CHECK(t.size() == 1);
    CHECK(t.contains("POSITION"));
  }
  const json& tex = g.doc["asset"]["extras"]["rmorph"]["texture"];
  CHECK(tex["components"] == 0);
  CHECK(tex["w"] == json::array());  // an array, not null
  const auto back = io::model_from_glb(glb, "plain.glb");
  INFO(back.status().message());
  REQUIRE(back.ok());
  CHECK_FALSE(back->has_texture());
  CHECK(back->texture.components() == 0);
  CHECK(back->texture.mean.size() == 0);
  CHECK(bit_equal(back->shape.basis, m.shape.basis));
}

TEST_CASE("a textured model without texture components keeps its mean colour", "[model_file]") {
  const model::MorphableModel m = make_model(4, 2, 0, true, "m", 3);
  const Bytes glb = to_glb(m);
  const Glb g = split(glb);
  for (const json& t : g.doc["meshes"][0]["primitives"][0]["targets"]) {
    CHECK(t.contains("COLOR_0"));  // the same attribute set in every target
    CHECK_FALSE(g.doc["accessors"][t["COLOR_0"].get<std::size_t>()].contains("bufferView"));
  }
  const auto back = io::model_from_glb(glb, "m.glb");
  INFO(back.status().message());
  REQUIRE(back.ok());
  CHECK(back->has_texture());
  CHECK(back->texture.components() == 0);
  CHECK(bit_equal(back->texture.mean, m.texture.mean));
}

TEST_CASE("a model in mm or cm is stored in metres and read back in its unit", "[model_file]") {
  const std::string unit = GENERATE(std::string("mm"), std::string("cm"));
  const double mpu = io::meters_per_unit(unit);
  const model::MorphableModel m = make_model(6, 4, 2, true, unit, 4);
  const Bytes glb = to_glb(m);
  const Glb g = split(glb);
  const json& prim = g.doc["meshes"][0]["primitives"][0];
  // The POSITION bounds are the model's, times meters_per_unit.
  double lo[3], hi[3];
  bounds3(m.shape.mean.data(), static_cast<std::size_t>(m.num_vertices()), lo, hi);
  const json& pos = g.doc["accessors"][position_accessor(g.doc)];
  for (int c = 0; c < 3; ++c) {
    CHECK(pos["min"][c].get<double>() == Approx(lo[c] * mpu).epsilon(1e-6));
    CHECK(pos["max"][c].get<double>() == Approx(hi[c] * mpu).epsilon(1e-6));
  }
  CHECK(hi[1] * mpu == Approx(0.017 * 5 + 0.1).epsilon(1e-5));  // the same physical head in every unit
  // So are the first shape target's.
  bounds3(m.shape.basis.col(0).data(), static_cast<std::size_t>(m.num_vertices()), lo, hi);
  const json& t0 = g.doc["accessors"][prim["targets"][0]["POSITION"].get<std::size_t>()];
  for (int c = 0; c < 3; ++c) {
    CHECK(t0["min"][c].get<double>() == Approx(lo[c] * mpu).epsilon(1e-6));
    CHECK(t0["max"][c].get<double>() == Approx(hi[c] * mpu).epsilon(1e-6));
  }
  CHECK(g.doc["asset"]["extras"]["rmorph"]["unit"] == unit);

  const auto back = io::model_from_glb(glb, "model.glb");
  INFO(back.status().message());
  REQUIRE(back.ok());
  CHECK(back->unit == unit);
  const float tol_mean = 4e-7f * m.shape.mean.cwiseAbs().maxCoeff();
  CHECK((back->shape.mean - m.shape.mean).cwiseAbs().maxCoeff() <= tol_mean);
  const float tol_basis = 4e-7f * m.shape.basis.cwiseAbs().maxCoeff();
  CHECK((back->shape.basis - m.shape.basis).cwiseAbs().maxCoeff() <= tol_basis);
  CHECK(bit_equal(back->texture.basis, m.texture.basis));  // colours are unitless
  CHECK(bit_equal(back->shape.w, m.shape.w));               // wᵢ and σ² stay in the model's unit
  CHECK(back->shape.sigma2 == m.shape.sigma2);
}

TEST_CASE("a model with an expression part and landmarks: version 2, its targets after the shape's", "[model_file]") {
  model::MorphableModel m = make_model(6, 4, 3, true, "mm", 6);
  m.expression.mean = rmorph::VectorXf::Constant(m.shape.dim(), 0.5f);
  m.expression.basis = m.shape.basis.leftCols(2) * 0.5f;
  m.expression.w = m.shape.w.head(2) * 0.5;
  m.expression.sigma2 = 0.125;
  m.landmarks = {model::Landmark{"nose", rmorph::Vector3d(1, 2, 3)}, model::Landmark{"chin", rmorph::Vector3d(-1, 0.5, 2)}};
  const std::vector<std::uint8_t> bytes = to_glb(m);
  const Glb g = split(bytes);
  const json& rm = g.doc["asset"]["extras"]["rmorph"];
  CHECK(rm["version"] == 2);
  // `rmorph info` reports the file's version, not the newest this build reads.
  CHECK(*io::model_file_version(bytes, "e.glb") == 2);
  model::MorphableModel plain = make_model(6, 4, 3, true, "mm", 6);
  CHECK(*io::model_file_version(to_glb(plain), "p.glb") == 1);
  const auto none = io::model_file_version(std::vector<std::uint8_t>{}, "empty.glb");
  REQUIRE_FALSE(none.ok());
  CHECK(none.status().message() == "empty.glb: empty file");
  CHECK(rm["expression"]["components"] == 2);
  CHECK(rm["landmarks"][1]["name"] == "chin");
  const json& names = g.doc["meshes"][0]["extras"]["targetNames"];
  REQUIRE(names.size() == 4 + 2 + 1 + 3);
  CHECK(names[4] == "expression_0");
  CHECK(names[6] == "expression_mean");
  CHECK(names[7] == "texture_0");
  auto back = io::model_from_glb(bytes, "e.glb");
  REQUIRE(back.ok());
  CHECK(back->expression.components() == 2);
  CHECK((back->expression.mean - m.expression.mean).cwiseAbs().maxCoeff() < 1e-6f);
  CHECK((back->expression.basis - m.expression.basis).cwiseAbs().maxCoeff() < 1e-6f);
  CHECK(back->expression.sigma2 == 0.125);
  REQUIRE(back->landmarks.size() == 2);
  CHECK(back->landmarks[1].point == rmorph::Vector3d(-1, 0.5, 2));
  CHECK((back->texture.basis - m.texture.basis).cwiseAbs().maxCoeff() < 1e-6f);
  // γ moves the instance by C_e γ.
  rmorph::VectorXd gamma(2);
  gamma << 1.0, -2.0;
  const rmorph::mesh::Mesh a = model::instance(*back, rmorph::VectorXd(), rmorph::VectorXd(), gamma);
  const rmorph::VectorXf expect = back->shape.mean + back->expression.basis * gamma.cast<float>();
  CHECK((model::flatten(a.positions) - expect).cwiseAbs().maxCoeff() < 1e-5f);
}

TEST_CASE("the model GLB follows the documented layout", "[model_file]") {
  const model::MorphableModel m = make_model(6, 4, 3, true, "m", 6);
  const Glb g = split(to_glb(m));
  const json& doc = g.doc;
  CHECK(doc["asset"]["version"] == "2.0");
  CHECK(doc["asset"]["generator"] == "rmorph");
  const json& rm = doc["asset"]["extras"]["rmorph"];
  CHECK(rm["format"] == "rmorph-model");
  CHECK(rm["version"] == 1);  // a model without an expression part is written as version 1
  CHECK(rm["unit"] == "m");
  CHECK(rm["vertices"] == 36);
  CHECK(rm["triangles"] == 50);
  CHECK(rm["examples"] == 17);
  CHECK(rm["generator"] == m.generator);
  CHECK(rm["shape"]["components"] == 4);
  CHECK(rm["shape"]["w"].size() == 4);
  CHECK(rm["shape"]["sigma2"].get<double>() == m.shape.sigma2);
  CHECK(rm["texture"]["components"] == 3);
  CHECK(rm["texture"]["w"].size() == 3);
  CHECK(rm["texture"]["w"][2].get<double>() == m.texture.w[2]);

  REQUIRE(doc["buffers"].size() == 1);
  CHECK_FALSE(doc["buffers"][0].contains("uri"));
  CHECK(doc["buffers"][0]["byteLength"].get<std::size_t>() == g.bin.size());
  for (const json& v : doc["bufferViews"]) {
    CHECK(v["buffer"] == 0);
    CHECK(v.value("byteOffset", 0) % 4 == 0);
    CHECK((v["target"] == 34962 || v["target"] == 34963));
    CHECK_FALSE(v.contains("byteStride"));
  }
  for (const json& a : doc["accessors"]) CHECK(a.value("byteOffset", 0) % 4 == 0);

  CHECK(doc["scene"] == 0);
  CHECK(doc["scenes"][0]["nodes"] == json::array({0}));
  CHECK(doc["nodes"][0]["mesh"] == 0);
  REQUIRE(doc["meshes"].size() == 1);
  const json& mesh = doc["meshes"][0];
  REQUIRE(mesh["primitives"].size() == 1);
  const json& prim = mesh["primitives"][0];
  CHECK(prim["mode"] == 4);
  REQUIRE(mesh["weights"].size() == 7);
  for (const json& w : mesh["weights"]) CHECK(w.get<double>() == 0.0);
  CHECK(mesh["extras"]["targetNames"] ==
        json::array({"shape_0", "shape_1", "shape_2", "shape_3", "texture_0", "texture_1", "texture_2"}));

  const json& indices = doc["accessors"][prim["indices"].get<std::size_t>()];
  CHECK(indices["componentType"] == 5125);
  CHECK(indices["type"] == "SCALAR");
  CHECK(indices["count"] == 150);
  const std::vector<std::uint32_t> idx = accessor_indices(g, prim["indices"].get<int>());
  CHECK(idx[3] == static_cast<std::uint32_t>(m.triangles(0, 1)));
  CHECK(idx[149] == static_cast<std::uint32_t>(m.triangles(2, 49)));

  const json& color = doc["accessors"][prim["attributes"]["COLOR_0"].get<std::size_t>()];
  CHECK(color["componentType"] == 5126);
  CHECK(color["type"] == "VEC3");

  // Every POSITION accessor (base and targets) declares min/max equal to its data's.
  std::vector<int> positions = {position_accessor(doc)};
  REQUIRE(prim["targets"].size() == 7);
  for (std::size_t t = 0; t < 7; ++t) {
    const json& target = prim["targets"][t];
    REQUIRE(target.contains("POSITION"));
    REQUIRE(target.contains("COLOR_0"));
    positions.push_back(target["POSITION"].get<int>());
    const bool shape = t < 4;
    // The attribute a target does not move is a zero accessor without data.
    const json& other = doc["accessors"][target[shape ? "COLOR_0" : "POSITION"].get<std::size_t>()];
    CHECK_FALSE(other.contains("bufferView"));
    const json& own = doc["accessors"][target[shape ? "POSITION" : "COLOR_0"].get<std::size_t>()];
    CHECK(own.contains("bufferView"));
  }
  for (const int a : positions) {
    const json& acc = doc["accessors"][static_cast<std::size_t>(a)];
    REQUIRE(acc.contains("min"));
    REQUIRE(acc.contains("max"));
    const std::vector<float> v = accessor_floats(g, a);
    double lo[3], hi[3];
    bounds3(v.data(), v.size() / 3, lo, hi);
    for (int c = 0; c < 3; ++c) {
      CHECK(acc["min"][c].get<double>() == lo[c]);
      CHECK(acc["max"][c].get<double>() == hi[c]);
    }
  }
  // The shape target data is the basis column.
  const std::vector<float> t2 = accessor_floats(g, prim["targets"][2]["POSITION"].get<int>());
  CHECK(std::memcmp(t2.data(), m.shape.basis.col(2).data(), t2.size() * 4) == 0);
}

TEST_CASE("w and sigma2 keep every bit of their doubles", "[model_file]") {
  model::MorphableModel m = make_model(4, 4, 2, true, "m", 7);
  m.shape.w << 123456789.12345679, 1.0 / 3.0, 0.30000000000000004, 2.2250738585072014e-308;
  m.shape.sigma2 = 0.1;
  m.texture.w << 1e300, 4.9406564584124654e-324;
  m.texture.sigma2 = 1e-7 / 3.0;
  const auto back = io::model_from_glb(to_glb(m), "m.glb");
  INFO(back.status().message());
  REQUIRE(back.ok());
  CHECK(bit_equal(back->shape.w, m.shape.w));
  CHECK(bit_equal(back->texture.w, m.texture.w));
  CHECK(back->shape.sigma2 == 0.1);
  CHECK(back->texture.sigma2 == 1e-7 / 3.0);
}

TEST_CASE("the mean mesh exports as a plain GLB in metres", "[model_file]") {
  const model::MorphableModel m = make_model(6, 2, 1, true, "mm", 8);
  rmorph::mesh::Mesh mean;
  mean.positions = Eigen::Map<const rmorph::Matrix3Xf>(m.shape.mean.data(), 3, m.num_vertices());
  mean.colors = Eigen::Map<const rmorph::Matrix3Xf>(m.texture.mean.data(), 3, m.num_vertices());
  mean.triangles = m.triangles;
  const auto glb = io::mesh_to_glb(mean, io::meters_per_unit(m.unit));
  INFO(glb.status().message());
  REQUIRE(glb.ok());
  const Glb g = split(*glb);
  CHECK(g.doc["asset"]["generator"] == "rmorph");
  CHECK_FALSE(g.doc["asset"].contains("extras"));
  const json& prim = g.doc["meshes"][0]["primitives"][0];
  CHECK_FALSE(prim.contains("targets"));
  CHECK(prim["mode"] == 4);
  const std::vector<float> pos = accessor_floats(g, prim["attributes"]["POSITION"].get<int>());
  const std::vector<float> nrm = accessor_floats(g, prim["attributes"]["NORMAL"].get<int>());
  const std::vector<float> col = accessor_floats(g, prim["attributes"]["COLOR_0"].get<int>());
  REQUIRE(pos.size() == static_cast<std::size_t>(3 * m.num_vertices()));
  CHECK(pos[4] == Approx(m.shape.mean[4] * 0.001).epsilon(1e-6));
  for (std::size_t i = 0; i < nrm.size(); i += 3) {
    CHECK(std::sqrt(nrm[i] * nrm[i] + nrm[i + 1] * nrm[i + 1] + nrm[i + 2] * nrm[i + 2]) == Approx(1.0).margin(1e-6));
  }
  CHECK(std::memcmp(col.data(), m.texture.mean.data(), col.size() * 4) == 0);
  CHECK(accessor_indices(g, prim["indices"].get<int>()).size() == static_cast<std::size_t>(3 * m.triangles.cols()));

  // A plain mesh is not a model.
  const auto r = io::model_from_glb(*glb, "mesh.glb");
  REQUIRE_FALSE(r.ok());
  CHECK(r.status().code() == StatusCode::kInvalidData);
  CHECK(r.status().message() == "mesh.glb: not an rmorph model (no asset.extras.rmorph)");
}

TEST_CASE("mesh_to_glb drops triangles that touch missing vertices", "[model_file]") {
  rmorph::mesh::Mesh mesh = grid_mesh(5, true);
  const Eigen::Index n = mesh.num_vertices();
  mesh.valid = rmorph::MaskX::Ones(n);
  mesh.valid[0] = 0;  // in triangles 0 and 1
  mesh.positions.col(0).setConstant(std::numeric_limits<float>::quiet_NaN());
  mesh.colors.col(0).setConstant(std::numeric_limits<float>::quiet_NaN());
  mesh.colors(0, 7) = 1.5f;  // clamped to [0, 1] in the file
  const auto glb = io::mesh_to_glb(mesh);
  INFO(glb.status().message());
  REQUIRE(glb.ok());
  const Glb g = split(*glb);
  const json& prim = g.doc["meshes"][0]["primitives"][0];
  const std::vector<std::uint32_t> idx = accessor_indices(g, prim["indices"].get<int>());
  CHECK(idx.size() == static_cast<std::size_t>(3 * (mesh.num_triangles() - 2)));
  CHECK(std::find(idx.begin(), idx.end(), 0u) == idx.end());
  const std::vector<float> pos = accessor_floats(g, prim["attributes"]["POSITION"].get<int>());
  CHECK(std::all_of(pos.begin(), pos.end(), [](float v) { return std::isfinite(v); }));
  const std::vector<float> nrm = accessor_floats(g, prim["attributes"]["NORMAL"].get<int>());
  CHECK(nrm[0] == 0.0f);  // vertex 0 is in no kept triangle: the (0, 0, 1) stand-in
  CHECK(nrm[1] == 0.0f);
  CHECK(nrm[2] == 1.0f);
  const std::vector<float> col = accessor_floats(g, prim["attributes"]["COLOR_0"].get<int>());
  CHECK(std::all_of(col.begin(), col.end(), [](float v) { return v >= 0.0f && v <= 1.0f; }));
  CHECK(col[21] == 1.0f);

  SECTION("with no triangle left the vertices remain as points") {
    mesh.valid.setZero();
    mesh.valid[3] = 1;
    const auto points = io::mesh_to_glb(mesh);
    INFO(points.status().message());
    REQUIRE(points.ok());
    const Glb p = split(*points);
    CHECK(p.doc["meshes"][0]["primitives"][0]["mode"] == 0);
    CHECK_FALSE(p.doc["meshes"][0]["primitives"][0].contains("indices"));
  }
}

TEST_CASE("mesh_to_glb refuses what mesh::validate refuses", "[model_file]") {
  rmorph::mesh::Mesh mesh = grid_mesh(4, false);
  SECTION("an index out of range") {
    mesh.triangles(1, 3) = 99;
    const auto r = io::mesh_to_glb(mesh);
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().code() == StatusCode::kInvalidData);
    CHECK(r.status().message() == rmorph::mesh::validate(mesh).message());
  }
  SECTION("a bad unit scale") {
    CHECK(io::mesh_to_glb(mesh, 0.0).status().code() == StatusCode::kInvalidArgument);
    CHECK(io::mesh_to_glb(mesh, std::nan("")).status().code() == StatusCode::kInvalidArgument);
  }
  SECTION("through write_mesh_glb, naming the file") {
    mesh.positions(0, 2) = std::numeric_limits<float>::infinity();
    const rmorph::Status s = io::write_mesh_glb(out_dir() + "/broken.glb", mesh);
    CHECK(s.code() == StatusCode::kInvalidData);
    CHECK(s.message().rfind("broken.glb: ", 0) == 0);
    CHECK_FALSE(std::filesystem::exists(out_dir() + "/broken.glb"));
  }
}

TEST_CASE("model_to_glb refuses invalid models", "[model_file]") {
  model::MorphableModel m = make_model(4, 2, 1, true, "m", 9);
  SECTION("an unknown unit") {
    m.unit = "ft";
    const auto r = io::model_to_glb(m);
    CHECK(r.status().code() == StatusCode::kInvalidArgument);
    CHECK(r.status().message().find("ft") != std::string::npos);
  }
  SECTION("a basis of the wrong size") {
    m.shape.basis.conservativeResize(m.shape.basis.rows() - 3, Eigen::NoChange);
    CHECK(io::model_to_glb(m).status().code() == StatusCode::kInvalidArgument);
  }
  SECTION("a negative example count") {
    m.num_examples = -1;
    CHECK(io::model_to_glb(m).status().code() == StatusCode::kInvalidArgument);
  }
  SECTION("a NaN in the mean") {
    m.shape.mean[5] = std::numeric_limits<float>::quiet_NaN();
    CHECK(io::model_to_glb(m).status().code() == StatusCode::kInvalidArgument);
  }
}

TEST_CASE("model_from_glb refuses malformed input with a message naming the file", "[model_file]") {
  const model::MorphableModel m = make_model(5, 3, 2, true, "m", 10);
  const Bytes good = to_glb(m);
  const Glb g = split(good);
  const int pos = position_accessor(g.doc);
  const std::size_t n = 25;

  SECTION("empty") {
    const auto r = io::model_from_glb(Bytes{}, "bad.glb");
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().code() == StatusCode::kInvalidData);
    CHECK(r.status().message() == "bad.glb: empty file");
  }
  SECTION("neither GLB nor JSON") {
    const std::string text = "solid cube\nfacet normal 0 0 1\n";
    expect_refused(Bytes(text.begin(), text.end()), StatusCode::kInvalidData, "not a glTF file");
    expect_refused(Bytes{0x00, 0x01, 0x02, 0xFF, 0x10}, StatusCode::kInvalidData, "not a glTF file");
  }
  SECTION("broken JSON") {
    const std::string text = "  {\"asset\": [";
    expect_refused(Bytes(text.begin(), text.end()), StatusCode::kInvalidData, "not valid glTF JSON");
    Bytes glb = good;
    glb[20] = ']';
    expect_refused(glb, StatusCode::kInvalidData, "not valid JSON");
  }
  SECTION("truncated GLB") {
    expect_refused(Bytes(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(good.size() / 2)), StatusCode::kInvalidData,
                   "truncated GLB");
    expect_refused(Bytes(good.begin(), good.begin() + 7), StatusCode::kInvalidData, "truncated GLB");
    expect_refused(Bytes(good.begin(), good.begin() + 2), StatusCode::kInvalidData, "truncated GLB");
  }
  SECTION("a glTF 1.0 binary container") {
    Bytes glb = good;
    put_u32(glb, 4, 1);
    expect_refused(glb, StatusCode::kUnsupported, "container version 1");
  }
  SECTION("glTF JSON without rmorph extras") {
    json doc = g.doc;
    doc["asset"].erase("extras");
    const std::string text = doc.dump();
    expect_refused(Bytes(text.begin(), text.end()), StatusCode::kInvalidData,
                   "not an rmorph model (no asset.extras.rmorph)");
  }
  SECTION("wrong format") {
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["format"] = "rmorph-scan"; }),
                   StatusCode::kInvalidData, "format is \"rmorph-scan\", expected \"rmorph-model\"");
  }
  SECTION("a newer version") {
    const auto v2 = io::model_from_glb(
        edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["version"] = io::kModelFileVersion + 1; }),
        "bad.glb");
    REQUIRE_FALSE(v2.ok());
    CHECK(v2.status().code() == StatusCode::kUnsupported);
    CHECK(v2.status().message() == "bad.glb: model file version 3 is newer than this rmorph reads (2)");
    const auto v7 = io::model_from_glb(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["version"] = 7; }),
                                       "bad.glb");
    CHECK(v7.status().code() == StatusCode::kUnsupported);
    CHECK(v7.status().message() == "bad.glb: model file version 7 is newer than this rmorph reads (2)");
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["version"] = "1"; }),
                   StatusCode::kInvalidData, "version");
  }
  SECTION("an unknown unit") {
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["unit"] = "ft"; }),
                   StatusCode::kInvalidData, "unit is \"ft\"");
  }
  SECTION("component counts that disagree with the morph targets") {
    expect_refused(edited(good,
                          [](json& d, Bytes&) {
                            json& s = d["asset"]["extras"]["rmorph"]["shape"];
                            s["components"] = 4;
                            s["w"].push_back(1e-9);
                          }),
                   StatusCode::kInvalidData, "5 morph targets");
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["texture"]["components"] = 3; }),
                   StatusCode::kInvalidData, "texture.w has 2 values but components is 3");
  }
  SECTION("missing or negative statistics") {
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["shape"].erase("w"); }),
                   StatusCode::kInvalidData, "asset.extras.rmorph.shape.w is missing");
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["texture"].erase("sigma2"); }),
                   StatusCode::kInvalidData, "asset.extras.rmorph.texture.sigma2 is missing");
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["shape"]["sigma2"] = -1.0; }),
                   StatusCode::kInvalidData, "shape.sigma2 is -1.0");
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["shape"]["w"][1] = -0.5; }),
                   StatusCode::kInvalidData, "shape.w[1]");
    expect_refused(edited(good, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"].erase("vertices"); }),
                   StatusCode::kInvalidData, "vertices is missing");
  }
  SECTION("w not descending fails the model check") {
    expect_refused(edited(good,
                          [](json& d, Bytes&) {
                            json& w = d["asset"]["extras"]["rmorph"]["shape"]["w"];
                            std::swap(w[0], w[2]);
                          }),
                   StatusCode::kInvalidData, "descending");
  }
  SECTION("accessors of the wrong type or count") {
    expect_refused(edited(good, [&](json& d, Bytes&) { d["accessors"][static_cast<std::size_t>(pos)]["type"] = "VEC2"; }),
                   StatusCode::kInvalidData, "POSITION (accessor 0) is VEC2, expected VEC3");
    const int color = g.doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"].get<int>();
    expect_refused(edited(good, [&](json& d, Bytes&) { d["accessors"][static_cast<std::size_t>(color)]["count"] = n - 1; }),
                   StatusCode::kInvalidData, "COLOR_0 (accessor " + std::to_string(color) + ") has 24 elements, expected 25");
    const int t1 = g.doc["meshes"][0]["primitives"][0]["targets"][1]["POSITION"].get<int>();
    expect_refused(edited(good, [&](json& d, Bytes&) { d["accessors"][static_cast<std::size_t>(t1)]["componentType"] = 5125; }),
                   StatusCode::kInvalidData, "morph target 1 (shape_1) POSITION");
    expect_refused(edited(good, [&](json& d, Bytes&) { d["meshes"][0]["primitives"][0]["targets"][4].erase("COLOR_0"); }),
                   StatusCode::kInvalidData, "morph target 4 (texture_1) has no COLOR_0");
    expect_refused(edited(good, [&](json& d, Bytes&) { d["meshes"][0]["primitives"][0]["targets"][0]["POSITION"] = 999; }),
                   StatusCode::kInvalidData, "accessor 999");
  }
  SECTION("a vertex or triangle count that disagrees with the header") {
    expect_refused(edited(good, [&](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["vertices"] = n + 1; }),
                   StatusCode::kInvalidData, "vertices is 26 but POSITION has 25 vertices");
    expect_refused(edited(good, [&](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["triangles"] = 3; }),
                   StatusCode::kInvalidData, "triangles is 3");
  }
  SECTION("non-finite values") {
    expect_refused(edited(good,
                          [&](json& d, Bytes& bin) {
                            const float nan = std::numeric_limits<float>::quiet_NaN();
                            std::memcpy(bin.data() + data_offset(d, pos) + 4 * 7, &nan, 4);
                          }),
                   StatusCode::kInvalidData, "POSITION (accessor 0): vertex 2 has a NaN value");
    const int t2 = g.doc["meshes"][0]["primitives"][0]["targets"][2]["POSITION"].get<int>();
    expect_refused(edited(good,
                          [&](json& d, Bytes& bin) {
                            const float inf = std::numeric_limits<float>::infinity();
                            std::memcpy(bin.data() + data_offset(d, t2) + 4 * 30, &inf, 4);
                          }),
                   StatusCode::kInvalidData, "morph target 2 (shape_2) POSITION");
  }
  SECTION("an index out of range") {
    const int ind = g.doc["meshes"][0]["primitives"][0]["indices"].get<int>();
    expect_refused(edited(good, [&](json& d, Bytes& bin) { put_u32(bin, data_offset(d, ind) + 4 * 5, 25); }),
                   StatusCode::kInvalidData, "triangle 1 refers to vertex 25 but the mesh has 25 vertices");
  }
  SECTION("a repeated vertex in a triangle fails mesh validation") {
    const int ind = g.doc["meshes"][0]["primitives"][0]["indices"].get<int>();
    expect_refused(edited(good,
                          [&](json& d, Bytes& bin) {
                            const std::size_t at = data_offset(d, ind);
                            put_u32(bin, at + 4, get_u32(bin, at));
                          }),
                   StatusCode::kInvalidData, "degenerate");
  }
  SECTION("structures tinygltf 2.7 would crash on") {
    expect_refused(edited(good, [](json& d, Bytes&) { d["buffers"][0]["byteLength"] = 0; }), StatusCode::kInvalidData,
                   "buffer 0: byteLength must be a positive integer");
    expect_refused(edited(good, [](json& d, Bytes&) { d["bufferViews"][1]["byteOffset"] = 1u << 30; }),
                   StatusCode::kInvalidData, "runs past the end of buffer 0");
    expect_refused(edited(good,
                          [](json& d, Bytes&) {
                            d["images"] = json::array({json{{"uri", "data:image/png;base64,"}}});
                          }),
                   StatusCode::kInvalidData, "image 0 has an empty or malformed data URI");
    expect_refused(edited(good,
                          [](json& d, Bytes&) {
                            json deep = json::array();
                            for (int i = 0; i < 200; ++i) deep = json::array({deep});
                            d["asset"]["extras"]["deep"] = deep;
                          }),
                   StatusCode::kInvalidData, "nests deeper");
    expect_refused(edited(good, [](json& d, Bytes&) { d["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = 12345; }),
                   StatusCode::kInvalidData, "attribute NORMAL refers to accessor 12345");
  }
  SECTION("external buffers") {
    expect_refused(edited(good, [](json& d, Bytes&) { d["buffers"][0]["uri"] = "model.bin"; }),
                   StatusCode::kUnsupported, "buffer 0 refers to the external file \"model.bin\"");
  }
  SECTION("extensions it cannot honour") {
    expect_refused(edited(good, [](json& d, Bytes&) { d["extensionsRequired"] = json::array({"EXT_meshopt_compression"}); }),
                   StatusCode::kUnsupported, "EXT_meshopt_compression");
  }
  SECTION("more than one primitive") {
    expect_refused(edited(good,
                          [](json& d, Bytes&) {
                            json& prims = d["meshes"][0]["primitives"];
                            prims.push_back(prims[0]);
                          }),
                   StatusCode::kInvalidData, "the mesh has 2 primitives, expected 1");
  }
  SECTION("a non-zero colour delta in a shape target") {
    const int t0c = g.doc["meshes"][0]["primitives"][0]["targets"][0]["COLOR_0"].get<int>();
    const int tex0 = g.doc["meshes"][0]["primitives"][0]["targets"][3]["COLOR_0"].get<int>();
    expect_refused(edited(good,
                          [&](json& d, Bytes&) {
                            d["accessors"][static_cast<std::size_t>(t0c)]["bufferView"] =
                                d["accessors"][static_cast<std::size_t>(tex0)]["bufferView"];
                          }),
                   StatusCode::kInvalidData, "morph target 0 (shape_0) COLOR_0");
  }
}

TEST_CASE("truncated models are refused without crashing", "[model_file]") {
  const Bytes good = to_glb(make_model(6, 4, 3, true, "cm", 11));
  int refused = 0;
  for (std::size_t len = 0; len < good.size(); len += 97) {
    const auto r = io::model_from_glb(std::span<const std::uint8_t>(good.data(), len), "cut.glb");
    CHECK_FALSE(r.ok());
    CHECK(r.status().message().rfind("cut.glb: ", 0) == 0);
    refused += r.ok() ? 0 : 1;
  }
  CHECK(refused > 10);
  CHECK(io::model_from_glb(good, "whole.glb").ok());
}

TEST_CASE("corrupted models never crash the reader", "[model_file]") {
  const Bytes good = to_glb(make_model(4, 2, 2, true, "m", 12));
  std::mt19937 rng(13);
  std::uniform_int_distribution<std::size_t> where(0, good.size() - 1);
  std::uniform_int_distribution<int> byte(0, 255);
  int accepted = 0;
  for (int trial = 0; trial < 400; ++trial) {
    Bytes bad = good;
    const int flips = 1 + trial % 4;
    for (int f = 0; f < flips; ++f) bad[where(rng)] = static_cast<std::uint8_t>(byte(rng));
    const auto r = io::model_from_glb(bad, "fuzz.glb");
    if (r.ok()) {
      ++accepted;
      CHECK(r->check().ok());
    } else {
      CHECK(r.status().message().rfind("fuzz.glb: ", 0) == 0);
    }
  }
  CHECK(accepted < 400);
}

TEST_CASE("write_model and read_model go through files", "[model_file]") {
  const model::MorphableModel m = make_model(5, 3, 2, true, "mm", 14);
  const std::string path = out_dir() + "/roundtrip.glb";
  const rmorph::Status s = io::write_model(path, m);
  INFO(s.message());
  REQUIRE(s.ok());
  const auto back = io::read_model(path);
  INFO(back.status().message());
  REQUIRE(back.ok());
  CHECK(back->unit == "mm");
  CHECK(bit_equal(back->shape.mean, m.shape.mean));
  CHECK(bit_equal(back->shape.w, m.shape.w));
  // The default storage quantizes the targets: within 1/16382 of each column's largest value.
  for (Eigen::Index j = 0; j < m.texture.components(); ++j) {
    CHECK((back->texture.basis.col(j) - m.texture.basis.col(j)).cwiseAbs().maxCoeff() <=
          m.texture.basis.col(j).cwiseAbs().maxCoeff() / 16382.0f * 1.001f);
  }

  const auto missing = io::read_model(out_dir() + "/no-such-model.glb");
  CHECK(missing.status().code() == StatusCode::kNotFound);
  CHECK(missing.status().message().find("no-such-model.glb") != std::string::npos);

  REQUIRE(io::write_file_atomic(out_dir() + "/text.glb", std::string("{\"asset\":{\"version\":\"2.0\"}}")).ok());
  const auto plain = io::read_model(out_dir() + "/text.glb");
  CHECK(plain.status().message() == "text.glb: not an rmorph model (no asset.extras.rmorph)");
  std::filesystem::remove(path);  // only model.glb and mesh.glb stay for the validator
  std::filesystem::remove(out_dir() + "/text.glb");
}

TEST_CASE("write_model leaves an existing file intact when the model is invalid", "[model_file]") {
  const std::string path = out_dir() + "/keep.glb";
  const model::MorphableModel good = make_model(4, 2, 0, false, "m", 15);
  REQUIRE(io::write_model(path, good).ok());
  const auto before = io::read_file(path);
  REQUIRE(before.ok());
  model::MorphableModel bad = good;
  bad.shape.w[0] = -1.0;
  const rmorph::Status s = io::write_model(path, bad);
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK(s.message().rfind("keep.glb: ", 0) == 0);
  const auto after = io::read_file(path);
  REQUIRE(after.ok());
  CHECK(*after == *before);
  CHECK(io::read_model(path).ok());
  std::filesystem::remove(path);
}

TEST_CASE("a model and a mesh GLB are left for the glTF validator", "[model_file]") {
  // tests/tmp/model_file-<pid>/model.glb (textured, 6 shape + 4 texture targets, unit mm) and mesh.glb (its
  // mean, coloured, with one missing vertex).
  const model::MorphableModel m = make_model(9, 6, 4, true, "mm", 16);
  REQUIRE(io::write_model(out_dir() + "/model.glb", m).ok());
  rmorph::mesh::Mesh mean;
  mean.positions = Eigen::Map<const rmorph::Matrix3Xf>(m.shape.mean.data(), 3, m.num_vertices());
  mean.colors = Eigen::Map<const rmorph::Matrix3Xf>(m.texture.mean.data(), 3, m.num_vertices());
  mean.triangles = m.triangles;
  mean.valid = rmorph::MaskX::Ones(m.num_vertices());
  mean.valid[40] = 0;
  REQUIRE(io::write_mesh_glb(out_dir() + "/mesh.glb", mean, io::meters_per_unit(m.unit)).ok());
  CHECK(io::read_model(out_dir() + "/model.glb").ok());
  CHECK(std::filesystem::file_size(out_dir() + "/mesh.glb") > 0);
}

TEST_CASE("a learnt model's training coefficients round-trip — malformed ones are refused", "[model_file]") {
  model::MorphableModel m = make_model(5, 3, 2, true, "mm", 4);
  m.training.names = {"scan_a.ply", "scan_b.ply"};
  m.training.alpha = {Eigen::Vector3d(0.5, -1.25, 2.0), Eigen::Vector3d(-0.1, 0.0, 3.5)};
  m.training.beta = {Eigen::Vector2d(1.0, -2.0), Eigen::Vector2d(0.25, 0.75)};
  REQUIRE(m.check().ok());
  const Bytes glb = to_glb(m);
  const auto back = io::model_from_glb(glb, "learnt.glb");
  INFO(back.status().message());
  REQUIRE(back.ok());
  CHECK(back->training.names == m.training.names);
  REQUIRE(back->training.alpha.size() == 2);
  REQUIRE(back->training.beta.size() == 2);
  for (int i = 0; i < 2; ++i) {
    CHECK(back->training.alpha[static_cast<std::size_t>(i)] == m.training.alpha[static_cast<std::size_t>(i)]);
    CHECK(back->training.beta[static_cast<std::size_t>(i)] == m.training.beta[static_cast<std::size_t>(i)]);
  }
  // A model without them writes no training object (older readers and the page see none).
  CHECK(!split(to_glb(make_model(5, 3, 2, true, "mm", 4))).doc["asset"]["extras"]["rmorph"].contains("training"));
  // Inconsistent in memory: refused before writing.
  model::MorphableModel short_alpha = m;
  short_alpha.training.alpha[1] = Eigen::Vector2d(1, 2);
  CHECK(short_alpha.check().code() == StatusCode::kInvalidArgument);
  // Malformed in a file: one message naming the place.
  expect_refused(edited(glb, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["training"]["alpha"][1] = json::array({1, 2}); }),
                 StatusCode::kInvalidData, "training.alpha[1] must be an array of 3 numbers");
  expect_refused(edited(glb, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["training"]["names"][0] = 7; }),
                 StatusCode::kInvalidData, "training.names[0]");
  expect_refused(edited(glb, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["training"].erase("alpha"); }),
                 StatusCode::kInvalidData, "training.alpha is missing");
  expect_refused(edited(glb, [](json& d, Bytes&) { d["asset"]["extras"]["rmorph"]["training"]["beta"][0][1] = "x"; }),
                 StatusCode::kInvalidData, "training.beta[0][1]");
}

TEST_CASE("compact targets: quantized shape, expression and texture targets within their bound", "[model_file][compact]") {
  model::MorphableModel m = make_model(40, 5, 3, true, "mm", 31);  // 1,600 vertices: meshopt pays off
  m.expression.mean = rmorph::VectorXf::Constant(m.shape.dim(), 0.25f);
  m.expression.basis = m.shape.basis.leftCols(2) * 0.5f;
  m.expression.w = m.shape.w.head(2) * 0.5;
  io::GlbWriteOptions float32, int16, compact;
  float32.targets = io::TargetStorage::kFloat32;
  int16.targets = io::TargetStorage::kInt16;
  const auto f = io::model_to_glb(m, float32);
  const auto q = io::model_to_glb(m, int16);
  const auto c = io::model_to_glb(m, compact);  // the default
  REQUIRE(f.ok());
  REQUIRE(q.ok());
  REQUIRE(c.ok());
  const Glb gq = split(*q);
  CHECK(gq.doc["extensionsRequired"] == json::array({"KHR_mesh_quantization"}));
  const json& prim = gq.doc["meshes"][0]["primitives"][0];
  const json& t0 = gq.doc["accessors"][prim["targets"][0]["POSITION"].get<std::size_t>()];
  CHECK(t0["componentType"] == 5122);
  CHECK(t0["normalized"] == true);
  CHECK(gq.doc["bufferViews"][t0["bufferView"].get<std::size_t>()]["byteStride"] == 8);
  const json& rm = gq.doc["asset"]["extras"]["rmorph"];
  REQUIRE(rm["shape"]["target_scale"].size() == 5);
  REQUIRE(rm["expression"]["target_scale"].size() == 3);  // two components and the mean
  REQUIRE(rm["texture"]["target_scale"].size() == 3);
#ifndef __EMSCRIPTEN__
  const Glb gc = split(*c);
  CHECK(gc.doc["extensionsRequired"] == json::array({"KHR_mesh_quantization", "EXT_meshopt_compression"}));
  CHECK(gc.doc["buffers"].size() == 2);
  CHECK(gc.doc["buffers"][1]["extensions"]["EXT_meshopt_compression"]["fallback"] == true);
  CHECK(c->size() < q->size());
#endif
  INFO("float32 " << f->size() << " B, int16 " << q->size() << " B, compact " << c->size() << " B");
  CHECK(q->size() < f->size());

  const auto rq = io::model_from_glb(*q, "q.glb");
  const auto rc = io::model_from_glb(*c, "c.glb");
  REQUIRE(rq.ok());
  REQUIRE(rc.ok());
  // meshopt is lossless: the compact file decodes to the int16 file's values exactly.
  CHECK(bit_equal(rc->shape.basis, rq->shape.basis));
  CHECK(bit_equal(rc->expression.basis, rq->expression.basis));
  CHECK(bit_equal(rc->texture.basis, rq->texture.basis));
  CHECK(bit_equal(rc->shape.w, m.shape.w));
  CHECK(bit_equal(rc->shape.mean, rq->shape.mean));
  // Quantization: each target within half its step δ_j = s_j / 32767 (model unit), plus float rounding.
  const auto within = [](const rmorph::MatrixXf& got, const rmorph::MatrixXf& want, const json& scales) {
    for (Eigen::Index j = 0; j < want.cols(); ++j) {
      const double step_mm = scales[static_cast<std::size_t>(j)].get<double>() / 0.001 / 32767.0;
      const double err = (got.col(j) - want.col(j)).cwiseAbs().maxCoeff();
      CHECK(err <= 0.5 * step_mm * 1.0001 + 1e-6 * want.col(j).cwiseAbs().maxCoeff());
    }
  };
  within(rc->shape.basis, m.shape.basis, rm["shape"]["target_scale"]);
  within(rc->expression.basis, m.expression.basis, rm["expression"]["target_scale"]);
  for (Eigen::Index j = 0; j < m.texture.components(); ++j) {
    const double step = rm["texture"]["target_scale"][static_cast<std::size_t>(j)].get<double>() / 32767.0;
    CHECK((rc->texture.basis.col(j) - m.texture.basis.col(j)).cwiseAbs().maxCoeff() <= 0.5 * step * 1.0001 + 1e-7);
    // At least 13 bits of each column's range (io::GlbWriteOptions::quantization_min_bits).
    CHECK(step <= m.texture.basis.col(j).cwiseAbs().maxCoeff() / 8191.0 * 1.0001);
  }
  // An instance with α in [−3, 3] moves by at most the documented Σ|α_j| δ_j / 2 per coordinate.
  // (C'α − Cα in double, so that float rounding of the instances does not blur the bound.)
  rmorph::VectorXd alpha = rmorph::VectorXd::LinSpaced(5, -3.0, 3.0);
  const rmorph::VectorXd moved = (rc->shape.basis.cast<double>() - m.shape.basis.cast<double>()) * alpha;
  double bound = 0;
  for (int j = 0; j < 5; ++j) bound += std::abs(alpha[j]) * rm["shape"]["target_scale"][j].get<double>() / 0.001 / 65534.0;
  CHECK(moved.cwiseAbs().maxCoeff() <= bound * 1.0001);
}

TEST_CASE("compact targets: a broken meshopt stream or extension is one message naming the bufferView", "[model_file][compact]") {
  const model::MorphableModel m = make_model(6, 3, 0, false, "m", 32);
  io::GlbWriteOptions options;
  options.targets = io::TargetStorage::kInt16Meshopt;
  const auto glb = io::model_to_glb(m, options);
#ifdef __EMSCRIPTEN__
  CHECK(glb.status().code() == StatusCode::kUnsupported);  // no encoder in wasm
#else
  REQUIRE(glb.ok());
  int view = -1;
  const Glb g = split(*glb);
  for (std::size_t i = 0; i < g.doc["bufferViews"].size(); ++i) {
    if (g.doc["bufferViews"][i].contains("extensions")) view = static_cast<int>(i);
  }
  REQUIRE(view >= 0);
  const auto vname = "bufferView " + std::to_string(view) + " (EXT_meshopt_compression)";
  expect_refused(edited(*glb, [&](json& d, Bytes&) { d["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]["mode"] = "TRIANGLES"; }),
                 StatusCode::kUnsupported, vname + ": mode TRIANGLES");
  expect_refused(edited(*glb, [&](json& d, Bytes&) { d["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]["filter"] = "OCTAHEDRAL"; }),
                 StatusCode::kUnsupported, "filter");
  expect_refused(edited(*glb, [&](json& d, Bytes&) { d["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]["byteLength"] = 7; }),
                 StatusCode::kInvalidData, vname + ": meshopt stream");
  expect_refused(edited(*glb, [&](json& d, Bytes&) { d["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]["byteOffset"] = 1u << 30; }),
                 StatusCode::kInvalidData, "runs past the binary chunk");
  expect_refused(edited(*glb, [&](json& d, Bytes&) { d["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]["count"] = 1u << 30; }),
                 StatusCode::kInvalidData, "far more than the file holds");
  expect_refused(edited(*glb, [&](json& d, Bytes&) { d["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]["byteStride"] = 6; }),
                 StatusCode::kInvalidData, "byteStride");
#endif
}
