// The corpus of hand-made broken files (issue 4, "Bad input"): one case per failure class and format,
// each read through the format dispatcher (read_mesh_bytes) and expected to fail with its specific
// message, naming the file, the element and the problem.
#include <catch2/catch.hpp>

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "io/io_test_meshes.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"

namespace {

using rmorph::StatusCode;
using rmorph::io::MeshReadOptions;
using rmorph::test::Bytes;
using rmorph::test::bytes_of;
using rmorph::test::triangle_gltf;

struct Case {
  const char* label;
  std::string name;
  std::vector<std::uint8_t> bytes;
  std::string expected;  ///< a substring of the message
  std::int64_t max_elements = 50'000'000;
  StatusCode code = StatusCode::kInvalidData;
};

Case text_case(const char* label, const std::string& name, const std::string& text, const std::string& expected) {
  return {label, name, bytes_of(text), expected};
}

std::vector<std::uint8_t> stl_with_count(std::uint32_t count, std::size_t triangles_present, float nan_at = 0.0f) {
  Bytes b;
  std::string header(80, ' ');
  b.text(header).put(count);
  for (std::size_t t = 0; t < triangles_present; ++t) {
    for (int k = 0; k < 3; ++k) b.put(0.0f);
    const float corners[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    for (int k = 0; k < 9; ++k) b.put(k == 4 && t == 0 && nan_at != 0.0f ? nan_at : corners[k] + static_cast<float>(t));
    b.put(std::uint16_t{0});
  }
  return b.data;
}

std::vector<Case> corpus() {
  const std::string ply_head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<Case> c;
  // ---- OBJ
  c.push_back(text_case("obj truncated", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1", "a.obj: line 3: expected 'v x y z [w]' or 'v x y z r g b', found 2 numbers"));
  c.push_back(text_case("obj index out of range", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "a.obj: line 4: face refers to vertex 4 but there are 3"));
  c.push_back(text_case("obj index zero", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "a.obj: line 4: face refers to vertex 0 but there are 3 (OBJ indices start at 1)"));
  c.push_back(text_case("obj negative index out of range", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n", "a.obj: line 4: face refers to vertex -4 but there are 3"));
  c.push_back(text_case("obj texture index out of range", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n", "a.obj: line 5: face refers to texture coordinate 2 but there are 1"));
  c.push_back(text_case("obj NaN", "a.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "a.obj: line 2: vertex 1 has a NaN coordinate"));
  c.push_back(text_case("obj Inf", "a.obj", "v 0 0 0\nv 1 1e39 0\nv 0 1 0\nf 1 2 3\n", "a.obj: line 2: vertex 1 has an infinite coordinate"));
  c.push_back(text_case("obj bad number", "a.obj", "v 0 0 0\nv 1 0 zero\n", "a.obj: line 2: vertex 1: 'zero' is not a number"));
  c.push_back(text_case("obj two-vertex face", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 2 1\n", "a.obj: line 4: face has 2 distinct vertices; a face needs at least 3 (not triangulable)"));
  c.push_back(text_case("obj self-crossing face", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1 3\n", "a.obj: line 4: face visits vertex 1 twice (not triangulable)"));
  c.push_back(text_case("obj mixed colours", "a.obj", "v 0 0 0 1 0 0\nv 1 0 0\n", "a.obj: line 2: vertex 1 has no colour but earlier vertices have one"));
  c.push_back(text_case("obj empty", "a.obj", "", "a.obj: empty file"));
  c.push_back(text_case("obj no vertices", "a.obj", "# nothing\ng group\n", "a.obj: no vertices (not an OBJ mesh, or an empty one)"));
  c.push_back(text_case("obj no faces", "a.obj", "v 0 0 0\nv 1 0 0\n", "a.obj: no faces (2 vertices but no 'f' line)"));
  c.push_back({"obj binary garbage", "a.obj", {'v', ' ', '1', 0, 0xff, 0x13, '\n'}, "a.obj: binary data (a NUL byte at offset 3), not an OBJ text file"});
  c.push_back({"obj too many vertices", "a.obj", bytes_of("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "a.obj: line 3: more than 2 vertices", 2});
  c.push_back(text_case("obj degenerate triangle for validate", "a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 3 2 1\n", "a.obj: triangle 1 repeats an earlier triangle"));
  // ---- STL
  c.push_back({"stl truncated binary", "a.stl", stl_with_count(3, 2), "a.stl: truncated binary STL: the header declares 3 triangles (234 bytes) but the file has 184"});
  c.push_back({"stl huge count", "a.stl", stl_with_count(0xFFFFFFFFu, 1), "a.stl: truncated binary STL: the header declares 4294967295 triangles (214748364834 bytes) but the file has 134"});
  c.push_back({"stl count over the limit", "a.stl", stl_with_count(3, 3), "a.stl: 3 triangles exceed the limit of 2", 2});
  c.push_back({"stl NaN binary", "a.stl", stl_with_count(1, 1, nan), "a.stl: triangle 0 corner 1 has a NaN coordinate"});
  c.push_back({"stl short", "a.stl", bytes_of("not an stl"), "a.stl: truncated binary STL (10 bytes, shorter than the 84-byte header)"});
  c.push_back({"stl no triangles", "a.stl", stl_with_count(0, 0), "a.stl: no triangle in the file"});
  c.push_back(text_case("stl ascii truncated", "a.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0", "a.stl: line 5: truncated: the file ends inside triangle 0"));
  c.push_back(text_case("stl ascii no endsolid", "a.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n", "a.stl: truncated ascii STL: no 'endsolid' after 1 triangles"));
  c.push_back(text_case("stl ascii bad keyword", "a.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvortex 1 0 0\n", "a.stl: line 5: expected 'vertex x y z' (corner 1 of triangle 0), found 'vortex'"));
  c.push_back(text_case("stl ascii bad number", "a.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 O\n", "a.stl: line 5: triangle 0: 'O' is not a number"));
  c.push_back(text_case("stl ascii Inf", "a.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex inf 1 0\nendloop\nendfacet\nendsolid\n", "a.stl: line 8: triangle 0 corner 2 has an infinite coordinate"));
  c.push_back(text_case("stl ascii degenerate", "a.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid\n", "a.stl: no triangle left: all 1 are degenerate (two equal corners)"));
  c.push_back({"stl ascii garbage", "a.stl", {'s', 'o', 'l', 'i', 'd', ' ', 0, 1, 2, 3}, "a.stl: binary data in an ascii STL (a NUL byte at offset 6)"});
  // ---- glTF
  c.push_back(text_case("gltf good control", "a.gltf", triangle_gltf(), "<ok>"));
  c.push_back(text_case("gltf accessor count beyond its view", "a.gltf",
                        triangle_gltf(R"([{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3"},{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}])"),
                        "a.gltf: mesh 0 primitive 0: POSITION (accessor 0) declares 4 elements, more than its bufferView of 36 bytes holds"));
  c.push_back(text_case("gltf huge accessor count", "a.gltf",
                        triangle_gltf(R"([{"bufferView":0,"componentType":5126,"count":4000000000,"type":"VEC3"},{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}])"),
                        "a.gltf: mesh 0 primitive 0: POSITION (accessor 0) declares 4000000000 elements"));
  c.push_back(text_case("gltf index count beyond its view", "a.gltf",
                        triangle_gltf(R"([{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"},{"bufferView":1,"componentType":5123,"count":6,"type":"SCALAR"}])"),
                        "a.gltf: mesh 0 primitive 0: indices (accessor 1) declares 6 elements"));
  c.push_back(text_case("gltf NaN", "a.gltf", triangle_gltf("", "", "", nan), "a.gltf: mesh 0 primitive 0: POSITION (accessor 0): vertex 1 has a NaN value"));
  c.push_back(text_case("gltf index out of range", "a.gltf", triangle_gltf("", "", "", 1.0f, {0, 1, 7}), "a.gltf: mesh 0 primitive 0: indices (accessor 1): index 2 refers to vertex 7 but the primitive has 3 vertices"));
  c.push_back(text_case("gltf indices not triangles", "a.gltf", triangle_gltf("", "", "", 1.0f, {0, 1, 2, 0}), "a.gltf: mesh 0 primitive 0: 4 indices is not a multiple of 3"));
  c.push_back(text_case("gltf no triangles", "a.gltf", triangle_gltf("", R"([{"primitives":[{"attributes":{"POSITION":0},"indices":1,"mode":0}]}])"), "a.gltf: no triangle mesh in the scene"));
  c.push_back(text_case("gltf no POSITION", "a.gltf", triangle_gltf("", R"([{"primitives":[{"attributes":{},"indices":1}]}])"), "a.gltf: mesh 0 primitive 0 has no POSITION attribute"));
  c.push_back(text_case("gltf node cycle", "a.gltf", triangle_gltf("", "", R"([{"mesh":0,"children":[1]},{"children":[0]}])"), "a.gltf: node 0 appears twice in the scene (a cycle, or two parents)"));
  c.push_back(text_case("gltf not JSON", "a.gltf", "{ this is not json", "a.gltf: not valid glTF JSON"));
  c.push_back(text_case("gltf wrong magic", "a.glb", "glTX\x02\0\0\0", "a.glb: not a glTF file (neither GLB nor glTF JSON)"));
  c.push_back(text_case("gltf external buffer", "a.gltf", R"({"asset":{"version":"2.0"},"buffers":[{"byteLength":4,"uri":"a.bin"}]})", "a.gltf: buffer 0 refers to the external file \"a.bin\""));
  c.back().code = StatusCode::kUnsupported;
  {
    auto glb = rmorph::io::mesh_to_glb(rmorph::test::octahedron(true));
    std::vector<std::uint8_t> cut(glb->begin(), glb->begin() + static_cast<std::ptrdiff_t>(glb->size() / 2));
    c.push_back({"glb truncated", "a.glb", cut, "a.glb: truncated GLB: the header says"});
    std::vector<std::uint8_t> v3 = *glb;
    v3[4] = 3;
    c.push_back({"glb newer container", "a.glb", v3, "a.glb: GLB container version 3", 50'000'000, StatusCode::kUnsupported});
    std::vector<std::uint8_t> garbage = {'g', 'l', 'T', 'F', 2, 0, 0, 0, 40, 0, 0, 0, 20, 0, 0, 0, 'J', 'S', 'O', 'N'};
    for (int i = 0; i < 20; ++i) garbage.push_back(static_cast<std::uint8_t>(0x80 + i * 7));
    c.push_back({"glb garbage JSON", "a.glb", garbage, "a.glb: the GLB's JSON chunk is not valid JSON"});
  }
  // ---- PLY through the dispatcher (the PLY reader's own corpus is in test_ply.cpp)
  c.push_back(text_case("ply huge count", "a.ply",
                        "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n", "a.ply: "));
  c.push_back(text_case("ply NaN", "a.ply", ply_head + "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", "a.ply: vertex 1 has a NaN coordinate"));
  c.push_back(text_case("unknown format", "a.xyz", "1 2 3\n4 5 6\n", "a.xyz: not a mesh file rmorph can read (PLY, OBJ, STL, glTF/GLB)"));
  return c;
}

TEST_CASE("bad-input corpus: every reader names the file, the element and the problem", "[io][bad_input]") {
  const std::vector<Case> cases = corpus();
  CHECK(cases.size() >= 30);
  for (const Case& c : cases) {
    CAPTURE(c.label);
    MeshReadOptions options;
    options.max_elements = c.max_elements;
    const auto r = rmorph::io::read_mesh_bytes(c.bytes, c.name, options);
    if (c.expected == "<ok>") {
      CHECK(r.ok());
      continue;
    }
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().code() == c.code);
    CHECK_THAT(r.status().message(), Catch::Matchers::Contains(c.expected));
    CHECK(r.status().message().find('\n') == std::string::npos);  // one line
  }
}

}  // namespace
