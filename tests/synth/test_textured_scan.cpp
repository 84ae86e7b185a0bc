// Textured synthetic scans (issue 18 item 2; core/src/synth/scan.cpp, dataset.cpp, io/obj.cpp): the
// texture's geometry is the scan's own (φ, h), its vertex colours are the image's at the vertices, the
// skin detail is fixed to the class's surface (the same factor on the same surface point of two different
// faces), the geometry does not depend on the texture, and a data set writes OBJ + MTL + PNG that read
// back as the same textured mesh, with a grey variant.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <vector>

#include "rmorph/io/file.hpp"
#include "rmorph/io/gltf.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/obj.hpp"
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

synth::ScanOptions textured(int size, double detail = 1.0) {
  synth::ScanOptions o;
  o.min_vertices = 4000;
  o.max_vertices = 6000;
  o.texture_size = size;
  o.detail = detail;
  return o;
}

}  // namespace

TEST_CASE("textured scans: the image on the scan's (φ, h), vertex colours from it, geometry unchanged",
          "[synth][texture]") {
  const auto plain = synth::make_scan(procedural(), textured(0), 5);
  const auto tex = synth::make_scan(procedural(), textured(256), 5);
  REQUIRE(plain.ok());
  REQUIRE(tex.ok());
  CHECK_FALSE(plain->mesh.has_texture());
  REQUIRE(tex->mesh.has_texture());
  CHECK(mesh::validate(tex->mesh).ok());
  // The texture only colours: the same vertices, triangles, truth and pose as without it.
  CHECK(tex->mesh.positions == plain->mesh.positions);
  CHECK(tex->mesh.triangles == plain->mesh.triangles);
  CHECK(tex->ref_triangle == plain->ref_triangle);
  CHECK(tex->rotation == plain->rotation);
  const mesh::SurfaceTexture& t = *tex->mesh.texture;
  REQUIRE(t.images.size() == 1);
  CHECK(t.images[0]->width == 256);
  CHECK((t.image.array() == 0).all());
  // Per-vertex coordinates: every corner of a vertex has the same (u, v), inside [0, 1]².
  std::vector<Eigen::Vector2f> at(static_cast<std::size_t>(tex->mesh.num_vertices()), Eigen::Vector2f::Constant(-1));
  for (Eigen::Index f = 0; f < tex->mesh.num_triangles(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const auto v = static_cast<std::size_t>(tex->mesh.triangles(k, f));
      const Eigen::Vector2f uv = t.uv.col(3 * f + k);
      CHECK(uv.minCoeff() >= 0.0f);
      CHECK(uv.maxCoeff() <= 1.0f);
      if (at[v].x() < 0) at[v] = uv;
      CHECK(at[v] == uv);
    }
  }
  // Vertex colours are the image's at the vertex (no further noise on them).
  for (Eigen::Index v = 0; v < tex->mesh.num_vertices(); v += 97) {
    const auto uv = at[static_cast<std::size_t>(v)];
    if (uv.x() < 0) continue;
    CHECK((tex->mesh.colors.col(v) - mesh::sample_bilinear(*t.images[0], uv.x(), uv.y())).norm() < 1e-6f);
  }
  // The same seed gives the same texels.
  const auto again = synth::make_scan(procedural(), textured(256), 5);
  REQUIRE(again.ok());
  CHECK(again->mesh.texture->images[0]->rgb == t.images[0]->rgb);

  synth::ScanOptions bad = textured(-1);
  CHECK(synth::validate(bad).message() == "texture size: must be in 0..8192 texels");
  bad = textured(64, 4.5);
  CHECK(synth::validate(bad).message() == "detail: must be in [0, 4]");
}

TEST_CASE("textured scans: the skin detail is fixed to the surface, the same in every face of the class",
          "[synth][texture]") {
  // Two different faces (seeds 1 and 2), each with and without detail, no colour noise: the texel-wise
  // ratio with / without detail is the detail's factor at that surface point. It must be the same for
  // both faces (the texel ↔ surface point map is the class's (φ, h) domain), and not 1 everywhere.
  const auto ratio = [](std::uint64_t seed) {
    synth::ScanOptions with = textured(256, 1.0), without = textured(256, 0.0);
    with.color_noise = without.color_noise = 0.0;
    const auto a = synth::make_scan(procedural(), with, seed), b = synth::make_scan(procedural(), without, seed);
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    const auto& ia = *a->mesh.texture->images[0];
    const auto& ib = *b->mesh.texture->images[0];
    std::vector<double> r(ia.rgb.size(), std::nan(""));
    for (std::size_t i = 0; i < ia.rgb.size(); ++i) {
      const double base = mesh::srgb8_to_linear(ib.rgb[i]);
      if (base > 0.1) r[i] = mesh::srgb8_to_linear(ia.rgb[i]) / base;
    }
    return r;
  };
  const std::vector<double> r1 = ratio(1), r2 = ratio(2);
  std::vector<double> diff;
  int darkened = 0;
  for (std::size_t i = 0; i < r1.size(); ++i) {
    if (std::isnan(r1[i]) || std::isnan(r2[i])) continue;
    diff.push_back(std::abs(r1[i] - r2[i]));
    darkened += r1[i] < 0.9;
  }
  REQUIRE(diff.size() > 100000);
  std::sort(diff.begin(), diff.end());
  // 8-bit rounding of two images in each ratio: a few percent at most for base colours above 0.1.
  CHECK(diff[diff.size() / 2] < 0.01);
  CHECK(diff[diff.size() * 99 / 100] < 0.05);
  CHECK(darkened > 1000);  // freckles, moles, brows, pores: real detail
}

TEST_CASE("textured data set: OBJ + MTL + PNG read back as the scan, and a grey variant", "[synth][texture][io]") {
  const std::string dir = test::temp_dir("textured-dataset");
  synth::DatasetOptions d;
  d.count = 1;
  d.seed = 3;
  d.scan = textured(128);
  d.scan.min_vertices = d.scan.max_vertices = 3000;
  REQUIRE(synth::write_dataset(dir, d).ok());
  for (const char* name : {"scan_0000.obj", "scan_0000.mtl", "scan_0000_0.png", "scan_0000.grey.ply", "scan_0000.ply"}) {
    INFO(name);
    CHECK(std::filesystem::exists(dir + "/" + name));
  }
  const auto scan = synth::make_scan(procedural(), [&] { auto o = d.scan; o.unit_factor = 1000.0; return o; }(),
                                     synth::scan_seed(3, 0));
  REQUIRE(scan.ok());
  const auto back = io::read_mesh(dir + "/scan_0000.obj");
  REQUIRE(back.ok());
  REQUIRE(back->has_texture());
  REQUIRE(back->num_vertices() == scan->mesh.num_vertices());
  CHECK(back->triangles == scan->mesh.triangles);  // one face per triangle, in order, one image
  CHECK((back->positions - scan->mesh.positions).cwiseAbs().maxCoeff() < 1e-3f);  // mm, text to 7 digits
  CHECK(back->texture->images[0]->rgb == scan->mesh.texture->images[0]->rgb);     // PNG is lossless
  CHECK((back->texture->uv - scan->mesh.texture->uv).cwiseAbs().maxCoeff() < 1e-6f);
  // The reader's vertex colours are the mean of the image at the vertex's corners: the same here.
  CHECK((back->colors - scan->mesh.colors).cwiseAbs().maxCoeff() < 1e-5f);
  const auto grey = io::read_mesh(dir + "/scan_0000.grey.ply");
  REQUIRE(grey.ok());
  CHECK_FALSE(grey->has_colors());
  CHECK_FALSE(grey->has_texture());
  CHECK(grey->positions == scan->mesh.positions);
  // The manifest names both.
  const auto manifest = io::read_file(dir + "/dataset.json");
  REQUIRE(manifest.ok());
  const std::string text(manifest->begin(), manifest->end());
  CHECK(text.find("\"textured\": \"scan_0000.obj\"") != std::string::npos);
  CHECK(text.find("\"grey\": \"scan_0000.grey.ply\"") != std::string::npos);
  // As a GLB: the texture embedded as PNG with TEXCOORD_0, read back as the same textured mesh (the
  // vertices in their order: each has one texture coordinate).
  auto glb = io::mesh_to_glb(scan->mesh, 0.001);
  REQUIRE(glb.ok());
  const auto from_glb = io::read_gltf_mesh_bytes(*glb, "scan.glb");
  REQUIRE(from_glb.ok());
  REQUIRE(from_glb->has_texture());
  CHECK(from_glb->triangles == scan->mesh.triangles);
  CHECK((from_glb->positions * 1000.0f - scan->mesh.positions).cwiseAbs().maxCoeff() < 1e-3f);
  CHECK(from_glb->texture->images[0]->rgb == scan->mesh.texture->images[0]->rgb);
  CHECK(from_glb->texture->uv == scan->mesh.texture->uv);
  CHECK((from_glb->colors - scan->mesh.colors).cwiseAbs().maxCoeff() < 1e-6f);  // the texture at the vertices
  // Without a texture the OBJ writer refuses the textured form.
  CHECK(io::textured_obj_files(*grey, "x").status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("textured OBJ and GLB writers: texture coordinates that are not finite are written as 0",
          "[texture][io]") {
  // A triangle whose corner coordinates are NaN and ∞ (a reader keeps what the file says): both writers
  // give (0, 0) there and a file that reads back.
  mesh::Mesh m;
  m.positions.resize(3, 3);
  m.positions << 0, 1, 0, 0, 0, 1, 0, 0, 0;
  m.triangles.resize(3, 1);
  m.triangles << 0, 1, 2;
  auto t = std::make_shared<mesh::SurfaceTexture>();
  auto im = std::make_shared<mesh::TextureImage>();
  im->width = im->height = 1;
  im->rgb = {10, 20, 30};
  t->images.push_back(im);
  t->uv.resize(2, 3);
  t->uv << std::nanf(""), 0.5f, 1.0f, 0.25f, std::numeric_limits<float>::infinity(), 0.0f;
  t->image = Eigen::VectorXi::Zero(1);
  m.texture = t;
  auto files = io::textured_obj_files(m, "q");
  REQUIRE(files.ok());
  REQUIRE(files->back().name == "q.obj");
  const std::string text(files->back().bytes.begin(), files->back().bytes.end());
  CHECK(text.find("vt 0 1\n") != std::string::npos);  // NaN, 0.25 → (0, 0) → OBJ's v = 1
  CHECK(text.find("nan") == std::string::npos);
  CHECK(text.find("inf") == std::string::npos);
  auto glb = io::mesh_to_glb(m);
  REQUIRE(glb.ok());
  const auto back = io::read_gltf_mesh_bytes(*glb, "q.glb");
  REQUIRE(back.ok());
  REQUIRE(back->has_texture());
  CHECK(back->texture->uv.allFinite());
}
