// Tests of the OBJ, STL and glTF mesh readers and writers and of the format dispatcher
// (core/src/io/{obj,stl,gltf_mesh,mesh_io}.cpp): round trips, the variants real files use, textures.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "io/io_test_meshes.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/gltf.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/obj.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/io/stl.hpp"
#include "test_util.hpp"

namespace {

using rmorph::StatusOr;
using rmorph::io::MeshFormat;
using rmorph::io::MeshReadOptions;
using rmorph::mesh::Mesh;
using rmorph::test::bytes_of;
using rmorph::test::octahedron;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;

StatusOr<Mesh> obj(const std::string& text, const MeshReadOptions& options = {}) {
  return rmorph::io::read_obj_bytes(bytes_of(text), "scan.obj", options);
}

void require_same_geometry(const Mesh& got, const Mesh& want) {
  REQUIRE(got.num_vertices() == want.num_vertices());
  REQUIRE(got.num_triangles() == want.num_triangles());
  CHECK(got.positions == want.positions);  // bit-exact
  CHECK(got.triangles == want.triangles);
}

float srgb_of(float linear) { return rmorph::io::linear_to_srgb(linear); }

TEST_CASE("OBJ round trip: positions and triangles bit-exact, colours to float precision", "[io][obj]") {
  const bool colors = GENERATE(false, true);
  CAPTURE(colors);
  const Mesh m = octahedron(colors);
  const auto text = rmorph::io::write_obj_text(m);
  REQUIRE(text.ok());
  const auto r = obj(*text);
  REQUIRE(r.ok());
  require_same_geometry(*r, m);
  REQUIRE(r->has_colors() == colors);
  if (colors) {
    // Written as sRGB floats with 9 digits; sRGB → linear in float is the only loss.
    CHECK((r->colors - m.colors).cwiseAbs().maxCoeff() <= 2e-6f);
  }
}

TEST_CASE("OBJ faces in every index form, negative indices, comments and polygons", "[io][obj]") {
  const std::string text =
      "# comment\n"
      "o thing\n"
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
      "vn 0 0 1\n"
      "g a\ns 1\n"
      "f 1 2 3\n"
      "f 1/1 3/3 4/4\n"
      "f 1//1 2//1 4//1   # trailing comment\n"
      "f 1/1/1 2/2/1 3/3/1\r\n"
      "f -4/-4/-1 -3/-3/-1 -2/-2/-1 -1/-1/-1\n"
      "l 1 2\np 3\n";
  MeshReadOptions options;
  options.validate.reject_duplicate_triangles = false;  // the same triangles in several index forms
  const auto r = obj(text, options);
  REQUIRE(r.ok());
  CHECK(r->num_vertices() == 4);
  // 4 triangles + the quad as 2.
  REQUIRE(r->num_triangles() == 6);
  CHECK(r->triangles.col(1) == Eigen::Vector3i(0, 2, 3));
  CHECK(r->triangles.col(2) == Eigen::Vector3i(0, 1, 3));
  // The negative quad is 1 2 3 4; both its triangles are counter-clockwise (+z).
  const auto normals = rmorph::mesh::face_normals(*r);
  for (int t = 4; t < 6; ++t) CHECK(normals(2, t) == Approx(1.0f));
  CHECK_FALSE(r->has_colors());
}

TEST_CASE("OBJ concave polygon is ear-clipped, not fanned across its notch", "[io][obj]") {
  // An arrow-head quad whose reflex corner is vertex 3 (0.5, 0.3): a fan from vertex 1 would be valid
  // here, so start the face at the reflex corner, where a fan leaves the polygon.
  const std::string text = "v 0 0 0\nv 1 0 0\nv 0.5 1 0\nv 0.5 0.3 0\n f 4 2 3 1\n";
  const auto r = obj(text);
  REQUIRE(r.ok());
  REQUIRE(r->num_triangles() == 2);
  const auto areas = rmorph::mesh::triangle_areas(*r);
  // The polygon's area (shoelace): 0.5·|x1y2 − …| = 0.35; a fan from the reflex corner would cover more.
  CHECK(areas.sum() == Approx(0.35).epsilon(1e-6));
  const auto normals = rmorph::mesh::face_normals(*r);
  for (int t = 0; t < 2; ++t) CHECK(normals(2, t) == Approx(1.0f));  // the face as written is counter-clockwise
}

TEST_CASE("OBJ: a polygon of 20,000 corners is fanned (large polygons are not ear-clipped)", "[io][obj]") {
  constexpr int kCorners = 20000;
  std::string text;
  std::string face = "f";
  for (int i = 0; i < kCorners; ++i) {
    const double a = 2.0 * 3.14159265358979 * i / kCorners;
    text += "v " + std::to_string(std::cos(a)) + " " + std::to_string(std::sin(a)) + " 0\n";
    face += " " + std::to_string(i + 1);
  }
  const auto r = obj(text + face + "\n");
  REQUIRE(r.ok());
  CHECK(r->num_triangles() == kCorners - 2);
  CHECK(rmorph::mesh::triangle_areas(*r).sum() == Approx(3.14159265358979).epsilon(1e-4));
}

TEST_CASE("OBJ vertex colours are read as sRGB and decoded to linear", "[io][obj]") {
  const auto r = obj("v 0 0 0 1 0 0.5\nv 1 0 0 0 1 0\nv 0 1 0 0.2 0.2 0.2\nf 1 2 3\n");
  REQUIRE(r.ok());
  REQUIRE(r->has_colors());
  CHECK(r->colors(0, 0) == Approx(1.0f));
  CHECK(r->colors(2, 0) == Approx(rmorph::io::srgb_to_linear(0.5f)));
  CHECK(r->colors(0, 2) == Approx(rmorph::io::srgb_to_linear(0.2f)));
}

TEST_CASE("OBJ .mtl map_Kd texture colours the vertices (bilinear, linear RGB)", "[io][obj]") {
  const auto r = rmorph::io::read_obj(rmorph::test::data_path("textured_quad.obj"));
  REQUIRE(r.ok());
  REQUIRE(r->has_colors());
  REQUIRE(r->num_vertices() == 5);
  // tex_2x2.png: top row red, green; bottom row blue, white; each corner samples one texel centre.
  const Eigen::Vector3f blue(0, 0, 1), white(1, 1, 1), green(0, 1, 0), red(1, 0, 0);
  CHECK((r->colors.col(0) - blue).norm() < 1e-6f);
  CHECK((r->colors.col(1) - white).norm() < 1e-6f);
  CHECK((r->colors.col(2) - green).norm() < 1e-6f);
  CHECK((r->colors.col(3) - red).norm() < 1e-6f);
  // Vertex 5 is only in a face of the untextured material: its Kd 0.5 (sRGB).
  CHECK(r->colors(0, 4) == Approx(rmorph::io::srgb_to_linear(0.5f)));
  // The surface texture: the quad's two triangles on the image with their corners' (u, 1 − v), the
  // grey face untextured (issue 18: colour between the vertices is read from the image itself).
  REQUIRE(r->has_texture());
  REQUIRE(r->texture->num_triangles() == 3);
  REQUIRE(r->texture->images.size() == 1);
  CHECK(r->texture->images[0]->width == 2);
  CHECK(r->texture->images[0]->factor == Eigen::Vector3f::Ones());
  CHECK(r->texture->image == Eigen::Vector3i(0, 0, -1));
  for (Eigen::Index t = 0; t < 2; ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = r->triangles(k, t);  // vt i belongs to vertex i here
      const Eigen::Vector2f want(v == 0 || v == 3 ? 0.25f : 0.75f, v < 2 ? 0.75f : 0.25f);
      CHECK((r->texture->uv.col(3 * t + k) - want).norm() < 1e-7f);
    }
  }
  // Read through the texture at a corner, the colour is that corner's vertex colour.
  auto sampler = rmorph::mesh::TextureSampler::build(r->texture);
  REQUIRE(sampler.ok());
  CHECK((sampler->color(0, Eigen::Vector3d(1, 0, 0), 1.0).value() - r->colors.col(r->triangles(0, 0))).norm() < 1e-6f);
  // From bytes with no way to open the .mtl: no colours, same geometry.
  const auto bytes = rmorph::io::read_file(rmorph::test::data_path("textured_quad.obj"));
  REQUIRE(bytes.ok());
  const auto plain = rmorph::io::read_obj_bytes(*bytes, "textured_quad.obj");
  REQUIRE(plain.ok());
  CHECK_FALSE(plain->has_colors());
  CHECK_FALSE(plain->has_texture());
  CHECK(plain->positions == r->positions);
  // A sample halfway between texels is the mean of their linear values.
  MeshReadOptions options;
  options.open_related = [](const std::string& name) -> StatusOr<std::vector<std::uint8_t>> {
    if (name == "m.mtl") return bytes_of("newmtl t\nmap_Kd tex_2x2.png\n");
    return rmorph::io::read_file(rmorph::test::data_path(name));
  };
  const auto half = obj("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.5 0.25\nusemtl t\nf 1/1 2/1 3/1\n", options);
  REQUIRE(half.ok());
  CHECK((half->colors.col(0) - Eigen::Vector3f(0.5f, 0.5f, 1.0f)).norm() < 1e-6f);  // mean of blue and white
}

TEST_CASE("OBJ: a missing .mtl or texture leaves the mesh uncoloured — a broken texture is an error", "[io][obj]") {
  MeshReadOptions options;
  options.open_related = [](const std::string& name) -> StatusOr<std::vector<std::uint8_t>> {
    if (name == "ok.mtl") return bytes_of("newmtl t\nmap_Kd missing.png\n");
    if (name == "bad.mtl") return bytes_of("newmtl t\nmap_Kd bad.png\n");
    if (name == "bad.png") return bytes_of("\x89PNG this is not a png");
    return rmorph::not_found(name + ": cannot open");
  };
  const std::string body = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl t\nf 1/1 2/1 3/1\n";
  const auto no_mtl = obj("mtllib nowhere.mtl\n" + body, options);
  REQUIRE(no_mtl.ok());
  CHECK_FALSE(no_mtl->has_colors());
  const auto no_tex = obj("mtllib ok.mtl\n" + body, options);
  REQUIRE(no_tex.ok());
  CHECK(no_tex->has_colors());  // the material's Kd (white by default)
  CHECK_FALSE(no_tex->has_texture());
  const auto bad = obj("mtllib bad.mtl\n" + body, options);
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), StartsWith("scan.obj: texture bad.png: "));
}

/// `m` with its vertices renumbered in order of first use by the triangles (what STL welding gives).
Mesh first_use_order(const Mesh& m) {
  std::vector<int> id(static_cast<std::size_t>(m.num_vertices()), -1);
  std::vector<int> order;
  Mesh out;
  out.triangles.resize(3, m.num_triangles());
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    for (int c = 0; c < 3; ++c) {
      int& v = id[static_cast<std::size_t>(m.triangles(c, t))];
      if (v < 0) {
        v = static_cast<int>(order.size());
        order.push_back(m.triangles(c, t));
      }
      out.triangles(c, t) = v;
    }
  }
  out.positions.resize(3, static_cast<Eigen::Index>(order.size()));
  for (std::size_t i = 0; i < order.size(); ++i) out.positions.col(static_cast<Eigen::Index>(i)) = m.positions.col(order[i]);
  return out;
}

TEST_CASE("STL binary and ascii read the same welded mesh", "[io][stl]") {
  const Mesh m = first_use_order(octahedron(false));
  const auto bin = rmorph::io::read_stl_bytes(rmorph::test::binary_stl(m), "part.stl");
  REQUIRE(bin.ok());
  require_same_geometry(*bin, m);  // welded vertices are numbered in order of first use
  const auto text = rmorph::io::read_stl_bytes(bytes_of(rmorph::test::ascii_stl(m)), "part.stl");
  REQUIRE(text.ok());
  require_same_geometry(*text, m);
  // A binary STL whose header starts with "solid" is still binary.
  const auto solid = rmorph::io::read_stl_bytes(rmorph::test::binary_stl(m, "solid but binary"), "part.stl");
  REQUIRE(solid.ok());
  require_same_geometry(*solid, m);
}

TEST_CASE("STL welding joins −0 and +0 and drops triangles it makes degenerate", "[io][stl]") {
  Mesh m;
  m.positions.resize(3, 4);
  m.positions << 0.0f, 1.0f, 0.0f, 1.0f, 0.0f, 0.0f, 1.0f, 1.0f, 0.0f, 0.0f, 0.0f, 0.0f;
  m.triangles.resize(3, 2);
  m.triangles << 0, 1, 1, 3, 2, 2;
  auto bytes = rmorph::test::binary_stl(m);
  // Triangle 1's first corner (vertex 1 = (1, 0, 0)) written with z = −0.
  const float neg_zero = -0.0f;
  std::memcpy(bytes.data() + 84 + 50 + 12 + 8, &neg_zero, 4);
  // A third triangle with two equal corners.
  rmorph::test::Bytes extra;
  for (int k = 0; k < 3; ++k) extra.put(0.0f);
  for (float v : {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 1.0f, 0.0f, 0.0f}) extra.put(v);
  extra.put(std::uint16_t{0});
  bytes.insert(bytes.end(), extra.data.begin(), extra.data.end());
  bytes[80] = 3;
  const auto r = rmorph::io::read_stl_bytes(bytes, "weld.stl");
  REQUIRE(r.ok());
  CHECK(r->num_vertices() == 4);
  CHECK(r->num_triangles() == 2);
}

TEST_CASE("glTF mesh: node transforms, several primitives, COLOR_0 and the base colour factor", "[io][gltf]") {
  // Write a coloured mesh, then read it back through read_gltf_mesh_bytes: the exact round trip.
  const Mesh m = octahedron(true);
  const auto glb = rmorph::io::mesh_to_glb(m);
  REQUIRE(glb.ok());
  const auto r = rmorph::io::read_gltf_mesh_bytes(*glb, "m.glb");
  REQUIRE(r.ok());
  require_same_geometry(*r, m);
  REQUIRE(r->has_colors());
  CHECK(r->colors == m.colors);  // float COLOR_0, bit-exact

  // A hand-written glTF JSON: one mesh of two primitives (one with COLOR_0 as normalised bytes, one with
  // a red base colour factor), instanced by two nodes: a parent translating by (10, 0, 0) with a child
  // scaling x by −1 (a mirror, so the child's triangles are flipped to stay counter-clockwise).
  rmorph::test::Bytes bin;
  for (float v : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) bin.put(v);      // 0..35 positions
  for (std::uint8_t v : {255, 0, 0, 255, 0, 255, 0, 255, 0, 0, 255, 255}) bin.put(v);  // 36..47 VEC4 colours
  for (std::uint16_t v : {0, 1, 2, 0}) bin.put(v);                                // 48..55 indices (+pad)
  const std::string b64 = rmorph::test::base64(bin.data);
  const std::string json =
      R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)"
      R"("nodes":[{"translation":[10,0,0],"mesh":0,"children":[1]},{"scale":[-1,1,1],"mesh":0}],)"
      R"("materials":[{"pbrMetallicRoughness":{"baseColorFactor":[1,0,0,1]}}],)"
      R"("meshes":[{"primitives":[{"attributes":{"POSITION":0,"COLOR_0":1},"indices":2},)"
      R"({"attributes":{"POSITION":0},"indices":2,"material":0}]}],)"
      R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},)"
      R"({"bufferView":1,"componentType":5121,"normalized":true,"count":3,"type":"VEC4"},)"
      R"({"bufferView":2,"componentType":5123,"count":3,"type":"SCALAR"}],)"
      R"("bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":12},)"
      R"({"buffer":0,"byteOffset":48,"byteLength":6}],)"
      R"("buffers":[{"byteLength":56,"uri":"data:application/octet-stream;base64,)" + b64 + R"("}]})";
  const auto g = rmorph::io::read_gltf_mesh_bytes(bytes_of(json), "two.gltf");
  REQUIRE(g.ok());
  REQUIRE(g->num_vertices() == 12);  // 2 nodes × 2 primitives × 3 vertices
  REQUIRE(g->num_triangles() == 4);
  CHECK(g->positions.col(1) == Eigen::Vector3f(11, 0, 0));   // parent, vertex 1 translated
  CHECK(g->positions.col(7) == Eigen::Vector3f(9, 0, 0));    // child: scale −1 then translate
  REQUIRE(g->has_colors());
  CHECK(g->colors.col(0) == Eigen::Vector3f(1, 0, 0));       // COLOR_0 bytes, alpha dropped
  CHECK(g->colors.col(2) == Eigen::Vector3f(0, 0, 1));
  CHECK(g->colors.col(4) == Eigen::Vector3f(1, 0, 0));       // the factor
  const auto normals = rmorph::mesh::face_normals(*g);
  for (int t = 0; t < 4; ++t) CHECK(normals(2, t) == Approx(1.0f));  // mirrored child flipped back
}

TEST_CASE("glTF mesh: the base colour texture is sampled at TEXCOORD_0 and times the factor", "[io][gltf]") {
  const auto png = rmorph::io::read_file(rmorph::test::data_path("tex_2x2.png"));
  REQUIRE(png.ok());
  rmorph::test::Bytes bin;
  for (float v : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) bin.put(v);   // 0..35 positions
  for (float v : {0.25f, 0.25f, 0.75f, 0.25f, 0.25f, 0.75f}) bin.put(v);      // 36..59 uv (v = 0 at the top)
  const std::string json =
      R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
      R"("meshes":[{"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":1},"material":0}]}],)"
      R"("materials":[{"pbrMetallicRoughness":{"baseColorFactor":[1,1,0.5,1],"baseColorTexture":{"index":0}}}],)"
      R"("textures":[{"source":0}],"images":[{"uri":"data:image/png;base64,)" + rmorph::test::base64(*png) + R"("}],)"
      R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"},)"
      R"({"bufferView":1,"componentType":5126,"count":3,"type":"VEC2"}],)"
      R"("bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":24}],)"
      R"("buffers":[{"byteLength":60,"uri":"data:application/octet-stream;base64,)" + rmorph::test::base64(bin.data) + R"("}]})";
  const auto r = rmorph::io::read_gltf_mesh_bytes(bytes_of(json), "tex.gltf");
  REQUIRE(r.ok());
  REQUIRE(r->has_colors());
  CHECK((r->colors.col(0) - Eigen::Vector3f(1, 0, 0)).norm() < 1e-6f);    // top left: red
  CHECK((r->colors.col(1) - Eigen::Vector3f(0, 1, 0)).norm() < 1e-6f);    // top right: green
  CHECK((r->colors.col(2) - Eigen::Vector3f(0, 0, 0.5f)).norm() < 1e-6f); // bottom left: blue × 0.5
  // A corrupt image used as the base colour texture is an error naming it.
  std::string broken = json;
  broken.replace(broken.find("data:image/png;base64,") + 22, 8, "AAAAAAAA");
  const auto bad = rmorph::io::read_gltf_mesh_bytes(bytes_of(broken), "tex.gltf");
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), StartsWith("tex.gltf: mesh 0 primitive 0: image 0: "));
}

#ifndef __EMSCRIPTEN__  // Draco is native only (the page decodes it in JS, tests/wasm/)
TEST_CASE("Draco GLB: round trip within quantization, all vertices kept, colours too", "[io][gltf][draco]") {
  const Mesh m = rmorph::test::grid(20, true);
  rmorph::io::GlbWriteOptions options;
  options.draco = true;
  const bool keep_order = GENERATE(false, true);
  options.draco_keep_order = keep_order;
  CAPTURE(keep_order);
  const auto glb = rmorph::io::mesh_to_glb(m, 1.0, options);
  REQUIRE(glb.ok());
  const auto plain = rmorph::io::mesh_to_glb(m);
  REQUIRE(plain.ok());
  CHECK(glb->size() < plain->size() / 2);
  const auto r = rmorph::io::read_gltf_mesh_bytes(*glb, "d.glb");
  REQUIRE(r.ok());
  REQUIRE(r->num_vertices() == m.num_vertices());
  REQUIRE(r->num_triangles() == m.num_triangles());
  REQUIRE(r->has_colors());
  // Quantization bound per axis: extent / (2^bits − 1) / 2, bits 14 (positions) and 10 (colours).
  const Eigen::Vector3f extent = m.positions.rowwise().maxCoeff() - m.positions.rowwise().minCoeff();
  const float pos_tol = extent.maxCoeff() / 16383.0f * 0.5f * 1.01f;
  const float col_tol = 1.0f / 1023.0f * 0.5f * 1.01f + 1e-6f;
  if (keep_order) {
    CHECK((r->positions - m.positions).cwiseAbs().maxCoeff() <= pos_tol);
    CHECK((r->colors - m.colors).cwiseAbs().maxCoeff() <= col_tol);
    CHECK(r->triangles == m.triangles);
  } else {
    // Edgebreaker reorders vertices: match each decoded vertex to its nearest original.
    for (Eigen::Index i = 0; i < r->num_vertices(); ++i) {
      Eigen::Index best = 0;
      (m.positions.colwise() - r->positions.col(i)).colwise().squaredNorm().minCoeff(&best);
      CHECK((r->positions.col(i) - m.positions.col(best)).cwiseAbs().maxCoeff() <= pos_tol);
      CHECK((r->colors.col(i) - m.colors.col(best)).cwiseAbs().maxCoeff() <= col_tol);
    }
    CHECK(rmorph::mesh::triangle_areas(*r).sum() ==
          Approx(rmorph::mesh::triangle_areas(m).sum()).epsilon(1e-3));
  }
}

TEST_CASE("Draco GLB whose attribute accessor has an unknown component type is refused (a fuzzer finding)",
          "[io][gltf][draco]") {
  // libFuzzer (tools/fuzz/run.sh gltf) found this file: tinygltf sized the decoded buffer with a component
  // size of −1 and asked for 4 GB. It must be one clear message, before any allocation.
  const auto bytes = rmorph::io::read_file(rmorph::test::data_path("fuzz/draco_bad_component_type.glb"));
  REQUIRE(bytes.ok());
  const auto r = rmorph::io::read_mesh_bytes(*bytes, "fuzzed.glb");
  REQUIRE_FALSE(r.ok());
  INFO(r.status().message());
  CHECK(r.status().message().rfind("fuzzed.glb: ", 0) == 0);
  CHECK(r.status().message().find("component type") != std::string::npos);
}

#else
TEST_CASE("Draco GLB writing is refused under Emscripten", "[io][gltf][draco]") {
  rmorph::io::GlbWriteOptions options;
  options.draco = true;
  const auto glb = rmorph::io::mesh_to_glb(rmorph::test::grid(3, false), 1.0, options);
  REQUIRE_FALSE(glb.ok());
  CHECK(glb.status().code() == rmorph::StatusCode::kUnsupported);
}
#endif

TEST_CASE("detect_mesh_format: magic bytes first, extension second", "[io][mesh_io]") {
  using rmorph::io::detect_mesh_format;
  const auto ply = rmorph::io::write_ply_bytes(octahedron(false));
  REQUIRE(ply.ok());
  CHECK(detect_mesh_format(*ply, "scan.obj") == MeshFormat::kPly);
  const auto glb = rmorph::io::mesh_to_glb(octahedron(false));
  REQUIRE(glb.ok());
  CHECK(detect_mesh_format(*glb, "scan.stl") == MeshFormat::kGltf);
  CHECK(detect_mesh_format(rmorph::test::binary_stl(octahedron(false)), "x.bin") == MeshFormat::kStl);
  CHECK(detect_mesh_format(bytes_of("solid x\nendsolid x\n"), "x") == MeshFormat::kStl);
  CHECK(detect_mesh_format(bytes_of("v 0 0 0\n"), "noext") == MeshFormat::kObj);
  CHECK(detect_mesh_format(bytes_of("# made by X\nv 0 0 0\n"), "noext") == MeshFormat::kObj);
  CHECK(detect_mesh_format(bytes_of("  {\"asset\":{}}"), "noext") == MeshFormat::kGltf);
  CHECK(detect_mesh_format(bytes_of("whatever"), "a.OBJ") == MeshFormat::kObj);
  CHECK(detect_mesh_format(bytes_of("whatever"), "noext") == MeshFormat::kUnknown);
  const auto r = rmorph::io::read_mesh_bytes(bytes_of("whatever"), "noext");
  REQUIRE_FALSE(r.ok());
  CHECK(r.status().message() == "noext: not a mesh file rmorph can read (PLY, OBJ, STL, glTF/GLB)");
}

TEST_CASE("write_mesh by extension, then read_mesh gives the mesh back", "[io][mesh_io]") {
  const std::string dir = rmorph::test::temp_dir("mesh_io");
  const Mesh m = octahedron(true);
  for (const char* ext : {"ply", "obj", "glb"}) {
    CAPTURE(ext);
    const std::string path = dir + "/m." + ext;
    REQUIRE(rmorph::io::write_mesh(path, m).ok());
    const auto r = rmorph::io::read_mesh(path);
    REQUIRE(r.ok());
    require_same_geometry(*r, m);
    REQUIRE(r->has_colors());
    for (Eigen::Index i = 0; i < m.colors.size(); ++i) {
      // PLY stores 8-bit sRGB; OBJ and GLB floats.
      CHECK(std::abs(srgb_of(r->colors.data()[i]) - srgb_of(m.colors.data()[i])) <= 0.5f / 255.0f + 1e-6f);
    }
  }
  const auto bad = rmorph::io::write_mesh(dir + "/m.xyz", m);
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.message(), Contains("m.xyz: cannot write '.xyz'"));
  CHECK_FALSE(std::filesystem::exists(dir + "/m.xyz"));
}

}  // namespace
