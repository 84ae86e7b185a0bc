// Tests of files that come in parts (core/src/io/gltf_mesh.cpp, mesh_io.cpp): a glTF whose buffer and
// base colour image are files beside it, written into a temporary folder and read back through
// read_mesh(path) / read_gltf_mesh(path) and through MeshReadOptions::open_related; the messages for a
// missing, short or escaping part; and the real scans of ../shared/data/scans when they are there.
#include <catch2/catch.hpp>

#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "io/io_test_meshes.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/gltf.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "test_util.hpp"

namespace {

using rmorph::StatusCode;
using rmorph::StatusOr;
using rmorph::io::MeshReadOptions;
using rmorph::mesh::Mesh;
using rmorph::test::Bytes;
using rmorph::test::bytes_of;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;

constexpr int kGrid = 4;  // (k+1)² = 25 vertices, 2k² = 32 triangles

/// The binary data of a textured grid: positions (VEC3 float), texture coordinates spread over
/// [−0.1, 1.1]² (VEC2 float, so the 2×2 texture's four texels and the repeat wrap are all sampled), and
/// uint16 indices; `views` gets each part's (offset, length).
std::vector<std::uint8_t> grid_bin(std::vector<std::pair<std::size_t, std::size_t>>* views) {
  const Mesh g = rmorph::test::grid(kGrid, false);
  Bytes b;
  for (Eigen::Index v = 0; v < g.num_vertices(); ++v) {
    for (int c = 0; c < 3; ++c) b.put(g.positions(c, v));
  }
  views->push_back({0, b.data.size()});
  const std::size_t uv_at = b.data.size();
  for (int j = 0; j <= kGrid; ++j) {
    for (int i = 0; i <= kGrid; ++i) {
      b.put(-0.1f + 1.2f * static_cast<float>(i) / kGrid);
      b.put(-0.1f + 1.2f * static_cast<float>(j) / kGrid);
    }
  }
  views->push_back({uv_at, b.data.size() - uv_at});
  const std::size_t index_at = b.data.size();
  for (Eigen::Index t = 0; t < g.num_triangles(); ++t) {
    for (int c = 0; c < 3; ++c) b.put(static_cast<std::uint16_t>(g.triangles(c, t)));
  }
  views->push_back({index_at, b.data.size() - index_at});
  while (b.data.size() % 4 != 0) b.put(std::uint8_t{0});
  return b.data;
}

/// glTF JSON of the grid; `buffer` and `image` are the JSON of the buffer and the image objects,
/// `extra_view` an optional fourth bufferView (the image's, in the GLB).
std::string grid_json(const std::vector<std::pair<std::size_t, std::size_t>>& views, const std::string& buffer,
                      const std::string& image) {
  std::string v;
  for (const auto& [off, len] : views) {
    v += std::string(v.empty() ? "" : ",") + R"({"buffer":0,"byteOffset":)" + std::to_string(off) +
         R"(,"byteLength":)" + std::to_string(len) + "}";
  }
  const int n = (kGrid + 1) * (kGrid + 1);
  return R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
         R"("meshes":[{"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":1},"indices":2,"material":0}]}],)"
         R"("materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}}],)"
         R"("textures":[{"source":0}],"images":[)" + image + "],"
         R"("accessors":[{"bufferView":0,"componentType":5126,"count":)" + std::to_string(n) + R"(,"type":"VEC3"},)"
         R"({"bufferView":1,"componentType":5126,"count":)" + std::to_string(n) + R"(,"type":"VEC2"},)"
         R"({"bufferView":2,"componentType":5123,"count":)" + std::to_string(6 * kGrid * kGrid) + R"(,"type":"SCALAR"}],)"
         R"("bufferViews":[)" + v + "],"
         R"("buffers":[)" + buffer + "]}";
}

/// A GLB container of `json` and `bin` (padded to 4 bytes with spaces and zeros).
std::vector<std::uint8_t> glb_of(std::string json, std::vector<std::uint8_t> bin) {
  while (json.size() % 4 != 0) json += ' ';
  while (bin.size() % 4 != 0) bin.push_back(0);
  Bytes b;
  b.text("glTF").put(std::uint32_t{2}).put(static_cast<std::uint32_t>(12 + 8 + json.size() + 8 + bin.size()));
  b.put(static_cast<std::uint32_t>(json.size())).put(std::uint32_t{0x4E4F534Au}).text(json);
  b.put(static_cast<std::uint32_t>(bin.size())).put(std::uint32_t{0x004E4942u});
  b.data.insert(b.data.end(), bin.begin(), bin.end());
  return b.data;
}

void write(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  REQUIRE(rmorph::io::write_file_atomic(path, bytes).ok());
}

std::vector<std::uint8_t> png_2x2() {
  auto png = rmorph::io::read_file(rmorph::test::data_path("tex_2x2.png"));
  REQUIRE(png.ok());
  return *png;
}

/// The grid written as scan.gltf + scan.bin + "tex dir/tex 2x2.png" in a fresh folder; returns the folder.
struct PartsScan {
  std::string dir;
  std::vector<std::uint8_t> bin;
  std::string json;
};

PartsScan write_parts_scan(const std::string& tag, const std::string& bin_name = "scan.bin",
                           const std::string& bin_uri = "scan.bin") {
  PartsScan s;
  s.dir = rmorph::test::temp_dir(tag);
  std::vector<std::pair<std::size_t, std::size_t>> views;
  s.bin = grid_bin(&views);
  s.json = grid_json(views, R"({"byteLength":)" + std::to_string(s.bin.size()) + R"(,"uri":")" + bin_uri + R"("})",
                     R"({"uri":"tex%20dir/tex%202x2.png"})");
  write(s.dir + "/scan.gltf", bytes_of(s.json));
  write(s.dir + "/" + bin_name, s.bin);
  write(s.dir + "/tex dir/tex 2x2.png", png_2x2());
  return s;
}

/// The same grid as one GLB: the data in the binary chunk, the PNG in a bufferView.
Mesh read_same_as_glb() {
  std::vector<std::pair<std::size_t, std::size_t>> views;
  std::vector<std::uint8_t> bin = grid_bin(&views);
  const std::vector<std::uint8_t> png = png_2x2();
  views.push_back({bin.size(), png.size()});
  bin.insert(bin.end(), png.begin(), png.end());
  const std::string json = grid_json(views, R"({"byteLength":)" + std::to_string(bin.size()) + "}",
                                     R"({"bufferView":3,"mimeType":"image/png"})");
  auto m = rmorph::io::read_gltf_mesh_bytes(glb_of(json, bin), "scan.glb");
  REQUIRE(m.ok());
  return *m;
}

}  // namespace

TEST_CASE("glTF in parts: an external .bin and texture beside the file give the GLB's mesh and colours",
          "[io][gltf][parts]") {
  const PartsScan s = write_parts_scan("parts-gltf");
  const Mesh want = read_same_as_glb();
  REQUIRE(want.has_colors());
  // The texture really colours the grid: every channel runs from dark to bright over it.
  CHECK(want.colors.rowwise().maxCoeff().minCoeff() > 0.7f);
  CHECK(want.colors.rowwise().minCoeff().maxCoeff() < 0.3f);
  // And it is kept as the surface texture: one 2 × 2 image, every triangle on it with its corners'
  // TEXCOORD_0 (v = 0 the top row, as glTF writes it).
  REQUIRE(want.has_texture());
  REQUIRE(want.texture->images.size() == 1);
  CHECK(want.texture->images[0]->width == 2);
  CHECK((want.texture->image.array() == 0).all());
  for (Eigen::Index t = 0; t < want.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = want.triangles(k, t), i = v % (kGrid + 1), j = v / (kGrid + 1);
      const Eigen::Vector2f uv(-0.1f + 1.2f * static_cast<float>(i) / kGrid, -0.1f + 1.2f * static_cast<float>(j) / kGrid);
      CHECK(want.texture->uv.col(3 * t + k) == uv);
    }
  }

  for (const bool through_dispatcher : {true, false}) {
    INFO((through_dispatcher ? "read_mesh" : "read_gltf_mesh"));
    const auto got = through_dispatcher ? rmorph::io::read_mesh(s.dir + "/scan.gltf")
                                        : rmorph::io::read_gltf_mesh(s.dir + "/scan.gltf");
    REQUIRE(got.ok());
    CHECK(got->positions == want.positions);
    CHECK(got->triangles == want.triangles);
    REQUIRE(got->has_colors());
    CHECK(got->colors == want.colors);  // the same core sampling: bit-exact
    REQUIRE(got->has_texture());
    CHECK(got->texture->uv == want.texture->uv);
    CHECK(got->texture->images[0]->rgb == want.texture->images[0]->rgb);
  }

  // Through open_related: it is asked for the percent-decoded names, nothing else.
  std::vector<std::string> asked;
  MeshReadOptions o;
  const auto beside = rmorph::io::open_beside(s.dir + "/scan.gltf");
  o.open_related = [&](const std::string& name) {
    asked.push_back(name);
    return beside(name);
  };
  const auto bytes = rmorph::io::read_file(s.dir + "/scan.gltf");
  REQUIRE(bytes.ok());
  const auto got = rmorph::io::read_mesh_bytes(*bytes, "scan.gltf", o);
  REQUIRE(got.ok());
  CHECK(got->colors == want.colors);
  CHECK(asked == std::vector<std::string>{"scan.bin", "tex dir/tex 2x2.png"});

  // A longer file is cut to byteLength; "./", "a/../" and '+' (a plus, not a space) are read as written.
  std::vector<std::uint8_t> longer = s.bin;
  longer.resize(longer.size() + 13, 0xAB);
  write(s.dir + "/scan.bin", longer);
  const auto cut = rmorph::io::read_mesh(s.dir + "/scan.gltf");
  REQUIRE(cut.ok());
  CHECK(cut->positions == want.positions);
  const PartsScan plus = write_parts_scan("parts-gltf-plus", "sub/a+b.bin", "./x/../sub/a+b.bin");
  const auto p = rmorph::io::read_mesh(plus.dir + "/scan.gltf");
  REQUIRE(p.ok());
  CHECK(p->colors == want.colors);
}

TEST_CASE("glTF in parts: a missing, short or escaping part is a one-line error naming the file and the part",
          "[io][gltf][parts]") {
  const PartsScan s = write_parts_scan("parts-gltf-bad");
  const std::string gltf = s.dir + "/scan.gltf";

  SECTION("no .bin") {
    std::filesystem::remove(s.dir + "/scan.bin");
    const auto r = rmorph::io::read_mesh(gltf);
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().code() == StatusCode::kNotFound);
    CHECK(r.status().message() == "scan.gltf: buffer 0 refers to scan.bin, which was not found beside it");
    const auto g = rmorph::io::read_gltf_mesh(gltf);
    REQUIRE_FALSE(g.ok());
    CHECK(g.status().message() == r.status().message());
  }
  SECTION("a .bin shorter than byteLength") {
    std::vector<std::uint8_t> short_bin(s.bin.begin(), s.bin.end() - 8);
    write(s.dir + "/scan.bin", short_bin);
    const auto r = rmorph::io::read_mesh(gltf);
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().code() == StatusCode::kInvalidData);
    CHECK(r.status().message() == "scan.gltf: buffer 0: scan.bin has " + std::to_string(short_bin.size()) +
                                      " bytes, fewer than the buffer's byteLength of " + std::to_string(s.bin.size()));
  }
  SECTION("no texture") {
    std::filesystem::remove_all(s.dir + "/tex dir");
    const auto r = rmorph::io::read_mesh(gltf);
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().message() ==
          "scan.gltf: mesh 0 primitive 0: image 0 refers to tex dir/tex 2x2.png, which was not found beside it");
  }
  SECTION("a texture that is not an image") {
    write(s.dir + "/tex dir/tex 2x2.png", bytes_of("not a png"));
    const auto r = rmorph::io::read_mesh(gltf);
    REQUIRE_FALSE(r.ok());
    CHECK_THAT(r.status().message(), StartsWith("scan.gltf: mesh 0 primitive 0: image 0 (tex dir/tex 2x2.png): "));
  }
  SECTION("bytes with nothing beside them") {
    const auto r = rmorph::io::read_mesh_bytes(bytes_of(s.json), "scan.gltf");
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().code() == StatusCode::kUnsupported);
    CHECK_THAT(r.status().message(), StartsWith("scan.gltf: buffer 0 refers to the external file \"scan.bin\", and no "
                                                "files beside the glTF were given"));
  }
  SECTION("URIs outside the folder are refused before anything is opened") {
    int opened = 0;
    MeshReadOptions o;
    o.open_related = [&](const std::string& name) -> StatusOr<std::vector<std::uint8_t>> {
      ++opened;
      return rmorph::io::open_beside(gltf)(name);
    };
    const std::map<std::string, std::string> refused = {
        {"../scan.bin", "scan.gltf: buffer 0 refers to \"../scan.bin\", which is outside the glTF's folder"},
        {"a/../../scan.bin", "scan.gltf: buffer 0 refers to \"a/../../scan.bin\", which is outside the glTF's folder"},
        {"%2E%2E/scan.bin", "scan.gltf: buffer 0 refers to \"%2E%2E/scan.bin\", which is outside the glTF's folder"},
        {"..\\\\scan.bin", "scan.gltf: buffer 0 refers to \"..\\scan.bin\", which is outside the glTF's folder"},
        {"/etc/passwd", "scan.gltf: buffer 0 refers to \"/etc/passwd\", an absolute path"},
        {"file:///etc/passwd", "scan.gltf: buffer 0 refers to \"file:///etc/passwd\", an absolute URI"},
        {"https://example.com/scan.bin", "scan.gltf: buffer 0 refers to \"https://example.com/scan.bin\", an absolute URI"},
        {"C:/scan.bin", "scan.gltf: buffer 0 refers to \"C:/scan.bin\", an absolute URI"},
        {"scan%2.bin", "scan.gltf: buffer 0 refers to \"scan%2.bin\", which is not a valid URI"},
        {"scan%00.bin", "scan.gltf: buffer 0 refers to \"scan%00.bin\", a name with a NUL byte"},
    };
    for (const auto& [uri, message] : refused) {
      INFO(uri);
      std::string json = s.json;
      json.replace(json.find("\"scan.bin\""), 10, "\"" + uri + "\"");
      const auto r = rmorph::io::read_mesh_bytes(bytes_of(json), "scan.gltf", o);
      REQUIRE_FALSE(r.ok());
      CHECK_THAT(r.status().message(), StartsWith(message));
    }
    CHECK(opened == 0);
  }
}

#ifndef __EMSCRIPTEN__  // Draco is native only (the page decodes it in JS, tests/wasm/)
TEST_CASE("glTF in parts: Draco data in an external .bin reads as the GLB does", "[io][gltf][parts][draco]") {
  const Mesh m = rmorph::test::grid(6, true);
  rmorph::io::GlbWriteOptions wo;
  wo.draco = true;
  const auto glb = rmorph::io::mesh_to_glb(m, 1.0, wo);
  REQUIRE(glb.ok());
  const auto want = rmorph::io::read_gltf_mesh_bytes(*glb, "d.glb");
  REQUIRE(want.ok());
  // Split the GLB into its JSON (buffer 0 given the URI d.bin) and its binary chunk.
  const auto u32 = [&](std::size_t at) {
    return static_cast<std::uint32_t>((*glb)[at]) | (static_cast<std::uint32_t>((*glb)[at + 1]) << 8) |
           (static_cast<std::uint32_t>((*glb)[at + 2]) << 16) | (static_cast<std::uint32_t>((*glb)[at + 3]) << 24);
  };
  const std::size_t json_length = u32(12);
  std::string json(glb->begin() + 20, glb->begin() + 20 + static_cast<std::ptrdiff_t>(json_length));
  const std::size_t bin_at = 20 + json_length;
  const std::vector<std::uint8_t> bin(glb->begin() + static_cast<std::ptrdiff_t>(bin_at + 8),
                                      glb->begin() + static_cast<std::ptrdiff_t>(bin_at + 8 + u32(bin_at)));
  const std::size_t buffers = json.find("\"buffers\":[{");
  REQUIRE(buffers != std::string::npos);
  json.insert(buffers + 12, R"("uri":"d.bin",)");
  const std::string dir = rmorph::test::temp_dir("parts-draco");
  write(dir + "/d.gltf", bytes_of(json));
  write(dir + "/d.bin", bin);
  const auto got = rmorph::io::read_mesh(dir + "/d.gltf");
  REQUIRE(got.ok());
  CHECK(got->positions == want->positions);
  CHECK(got->triangles == want->triangles);
  CHECK(got->colors == want->colors);
}
#endif

// ------------------------------------------------------------------------------------------------
// Real scans (../shared/data/scans; a user's clone has none): each case says "skipped:" when its files
// are absent, which CTest reports as Skipped (tests/CMakeLists.txt: SKIP_REGULAR_EXPRESSION).

namespace {
std::string shared_scan(const std::string& relative) {
  return std::string(RMORPH_SHARED_SCANS_DIR) + "/" + relative;
}
}  // namespace

TEST_CASE("real scans in parts: marble-bust (.gltf + .bin + JPG textures) reads with its colours",
          "[io][gltf][parts][shared]") {
  const std::string path = shared_scan("marble-bust/marble_bust_01_1k.gltf");
  if (!std::filesystem::exists(path)) {
    WARN("skipped: the marble-bust scan is not at " << path);
    return;
  }
  const auto m = rmorph::io::read_mesh(path);
  REQUIRE(m.ok());
  CHECK(m->num_vertices() == 9746);
  CHECK(m->num_triangles() == 17456);
  REQUIRE(m->has_colors());
  // Marble: light grey-beige, not the white of an untextured mesh.
  const Eigen::Vector3f mean = m->colors.rowwise().mean();
  CHECK(mean.maxCoeff() < 0.6f);
  CHECK(mean.minCoeff() > 0.1f);
}

TEST_CASE("real scans in parts: james and fran (OBJ + MTL + image) read with their colours",
          "[io][obj][parts][shared]") {
  for (const auto& [relative, vertices] :
       std::vector<std::pair<std::string, int>>{{"james/james.obj", 6393}, {"fran/fran_cut.obj", 2205}}) {
    const std::string path = shared_scan(relative);
    if (!std::filesystem::exists(path)) {
      WARN("skipped: the scan " << relative << " is not at " << path);
      return;
    }
    INFO(relative);
    const auto m = rmorph::io::read_mesh(path);
    REQUIRE(m.ok());
    CHECK(m->num_vertices() == vertices);
    REQUIRE(m->has_colors());
    // Skin, not the Kd grey or white of a mesh whose texture was not found: more red than blue.
    const Eigen::Vector3f mean = m->colors.rowwise().mean();
    CHECK(mean.x() > 1.2f * mean.z());
  }
}
