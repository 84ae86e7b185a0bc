// Tests of the PLY reader and writer (core/src/io/ply.cpp): round trips, hand-written ascii and binary
// files of the variants scanners write, every kind of bad input, and a small deterministic fuzz run.
#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rmorph/io/file.hpp"
#include "rmorph/io/ply.hpp"
#include "test_util.hpp"

namespace {

using rmorph::StatusCode;
using rmorph::StatusOr;
using rmorph::io::PlyFormat;
using rmorph::io::PlyReadOptions;
using rmorph::io::PlyWriteOptions;
using rmorph::io::read_ply_bytes;
using rmorph::io::write_ply_bytes;
using rmorph::mesh::Mesh;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
const std::string kName = "scan.ply";

std::vector<std::uint8_t> bytes_of(const std::string& s) { return {s.begin(), s.end()}; }

StatusOr<Mesh> read_text(const std::string& s, const PlyReadOptions& options = {}) {
  return read_ply_bytes(bytes_of(s), kName, options);
}

/// Appends text and binary values (in the chosen byte order) to build PLY files by hand.
struct ByteBuilder {
  std::vector<std::uint8_t> bytes;
  bool big_endian = false;

  ByteBuilder& text(const std::string& s) {
    bytes.insert(bytes.end(), s.begin(), s.end());
    return *this;
  }
  template <typename T>
  ByteBuilder& put(T v) {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (big_endian) std::reverse(b, b + sizeof(T));  // the tests run on little-endian hosts
    bytes.insert(bytes.end(), b, b + sizeof(T));
    return *this;
  }
  template <typename T>
  ByteBuilder& put3(T a, T b, T c) {
    return put(a).put(b).put(c);
  }
};

/// A square pyramid with awkward coordinates; vertex 4 (the apex) is the one marked missing.
Mesh pyramid(bool colors, bool mask) {
  Mesh m;
  m.positions.resize(3, 5);
  m.positions << 0.1f, 1.0f, 1.0f, -1e-7f, 0.5f,     //
      0.0f, 3.4e38f, 1.0f, 12345.678f, 0.25f,          //
      1.17549435e-38f, 0.0f, -2.5f, 1.0f / 3.0f, 7.0f;  //
  m.triangles.resize(3, 6);
  m.triangles << 0, 1, 2, 3, 0, 0,  //
      1, 2, 3, 0, 2, 3,             //
      4, 4, 4, 4, 1, 2;             //
  if (colors) {
    m.colors.resize(3, 5);
    m.colors << 0.0f, 1.0f, 0.5f, 0.001f, 0.2f,  //
        0.25f, 0.0f, 0.75f, 0.9f, 0.3f,          //
        1.0f, 0.0031308f, 0.04f, 0.6f, 0.7f;     //
  }
  if (mask) {
    m.valid.resize(5);
    m.valid << 1, 1, 1, 1, 0;
    m.positions.col(4).setConstant(kNaN);  // a missing vertex may carry NaN
  }
  return m;
}

bool same_bits(float a, float b) { return std::memcmp(&a, &b, sizeof(float)) == 0; }

void require_error(const StatusOr<Mesh>& r, StatusCode code, const std::vector<std::string>& needles,
                   const std::string& name = kName) {
  REQUIRE_FALSE(r.ok());
  INFO(r.status().message());
  CHECK(r.status().code() == code);
  CHECK_THAT(r.status().message(), StartsWith(name + ": "));
  for (const std::string& n : needles) CHECK_THAT(r.status().message(), Contains(n));
}

void require_invalid(const StatusOr<Mesh>& r, const std::vector<std::string>& needles) {
  require_error(r, StatusCode::kInvalidData, needles);
}

std::size_t header_size(const std::vector<std::uint8_t>& bytes) {
  const std::string s(bytes.begin(), bytes.end());
  const auto at = s.find("end_header\n");
  REQUIRE(at != std::string::npos);
  return at + std::strlen("end_header\n");
}

float srgb_of(float linear) { return rmorph::io::linear_to_srgb(linear); }

void check_colors_close(const Mesh& got, const Mesh& want) {
  REQUIRE(got.colors.cols() == want.colors.cols());
  for (Eigen::Index i = 0; i < want.colors.cols(); ++i) {
    for (int c = 0; c < 3; ++c) {
      // Written as round(255·srgb): at most half a step away in sRGB.
      CHECK(std::abs(srgb_of(got.colors(c, i)) - srgb_of(want.colors(c, i))) <= 0.5f / 255.0f + 1e-6f);
    }
  }
}

const char* const kQuadAscii =
    "ply\n"
    "format ascii 1.0\n"
    "element vertex 5\n"
    "property float x\n"
    "property float y\n"
    "property float z\n"
    "element face 2\n"
    "property list uchar int vertex_indices\n"
    "end_header\n"
    "0 0 0\n"
    "1 0 0\n"
    "1 1 0\n"
    "0 1 0\n"
    "0.5 0.5 1\n"
    "4 0 1 2 3\n"
    "5 4 0 1 2 3\n";

}  // namespace

TEST_CASE("srgb transfer functions follow IEC 61966-2-1", "[io][ply]") {
  using rmorph::io::linear_to_srgb;
  using rmorph::io::srgb_to_linear;
  CHECK(srgb_to_linear(0.0f) == 0.0f);
  CHECK(srgb_to_linear(1.0f) == Approx(1.0f).epsilon(1e-6));
  CHECK(srgb_to_linear(0.5f) == Approx(0.214041140f).epsilon(1e-6));
  CHECK(srgb_to_linear(0.04045f) == Approx(0.04045f / 12.92f).epsilon(1e-6));  // linear segment
  CHECK(srgb_to_linear(0.02f) == Approx(0.02f / 12.92f).epsilon(1e-6));
  CHECK(linear_to_srgb(0.0031308f) == Approx(0.04045f).epsilon(1e-4));
  CHECK(linear_to_srgb(0.214041140f) == Approx(0.5f).epsilon(1e-6));
  CHECK(linear_to_srgb(0.001f) == Approx(0.01292f).epsilon(1e-6));
  // Inputs are clamped to [0, 1].
  CHECK(srgb_to_linear(-0.5f) == 0.0f);
  CHECK(srgb_to_linear(2.0f) == Approx(1.0f).epsilon(1e-6));
  CHECK(linear_to_srgb(-1.0f) == 0.0f);
  CHECK(linear_to_srgb(7.0f) == Approx(1.0f).epsilon(1e-6));
  for (int i = 0; i <= 255; ++i) {
    const float s = static_cast<float>(i) / 255.0f;
    CHECK(std::lround(linear_to_srgb(srgb_to_linear(s)) * 255.0f) == i);
  }
}

TEST_CASE("binary round trip is bit-exact for positions and exact for the mask", "[io][ply]") {
  const bool colors = GENERATE(false, true);
  const bool mask = GENERATE(false, true);
  CAPTURE(colors, mask);
  const Mesh m = pyramid(colors, mask);
  const auto bytes = write_ply_bytes(m);
  REQUIRE(bytes.ok());
  const std::string head(bytes->begin(), bytes->begin() + static_cast<std::ptrdiff_t>(header_size(*bytes)));
  CHECK_THAT(head, Contains("format binary_little_endian 1.0\n"));

  const auto r = read_ply_bytes(*bytes, "pyramid.ply");
  REQUIRE(r.ok());
  REQUIRE(r->num_vertices() == 5);
  for (Eigen::Index i = 0; i < 5; ++i) {
    for (int c = 0; c < 3; ++c) CHECK(same_bits(r->positions(c, i), m.positions(c, i)));
  }
  CHECK(r->triangles == m.triangles);
  CHECK(r->has_colors() == colors);
  if (colors) check_colors_close(*r, m);
  CHECK(r->has_mask() == mask);
  if (mask) CHECK(r->valid == m.valid);
  // Header + 5 vertices + 6 faces of 1 + 3·4 bytes: nothing more, nothing less.
  CHECK(bytes->size() == header_size(*bytes) + 5 * (12 + (colors ? 3 : 0) + (mask ? 1 : 0)) + 6 * 13);
}

TEST_CASE("ascii round trip is exact for positions and the mask", "[io][ply]") {
  const bool colors = GENERATE(false, true);
  const bool mask = GENERATE(false, true);
  CAPTURE(colors, mask);
  Mesh m = pyramid(colors, mask);
  m.positions(0, 1) = 1.40129846e-45f;  // the smallest denormal
  m.positions(1, 2) = 0.3f;             // 0.300000012: needs all nine digits
  m.positions(2, 0) = -0.0f;
  const auto bytes = write_ply_bytes(m, PlyWriteOptions{PlyFormat::kAscii});
  REQUIRE(bytes.ok());
  const std::string text(bytes->begin(), bytes->end());
  CHECK_THAT(text, StartsWith("ply\nformat ascii 1.0\ncomment generated by rmorph\n"));

  const auto r = read_ply_bytes(*bytes, "pyramid.ply");
  REQUIRE(r.ok());
  REQUIRE(r->num_vertices() == 5);
  for (Eigen::Index i = 0; i < 5; ++i) {
    for (int c = 0; c < 3; ++c) {
      if (std::isnan(m.positions(c, i))) {
        CHECK(std::isnan(r->positions(c, i)));
      } else {
        CHECK(same_bits(r->positions(c, i), m.positions(c, i)));
      }
    }
  }
  CHECK(r->triangles == m.triangles);
  CHECK(r->has_colors() == colors);
  if (colors) check_colors_close(*r, m);
  CHECK(r->has_mask() == mask);
  if (mask) CHECK(r->valid == m.valid);
}

TEST_CASE("the writer's header declares the documented layout", "[io][ply]") {
  const auto with_all = write_ply_bytes(pyramid(true, true));
  REQUIRE(with_all.ok());
  const std::string head(with_all->begin(), with_all->begin() + static_cast<std::ptrdiff_t>(header_size(*with_all)));
  CHECK(head ==
        "ply\n"
        "format binary_little_endian 1.0\n"
        "comment generated by rmorph\n"
        "element vertex 5\n"
        "property float x\n"
        "property float y\n"
        "property float z\n"
        "property uchar red\n"
        "property uchar green\n"
        "property uchar blue\n"
        "property uchar valid\n"
        "element face 6\n"
        "property list uchar int vertex_indices\n"
        "end_header\n");
  const auto plain = write_ply_bytes(pyramid(false, false), PlyWriteOptions{PlyFormat::kAscii});
  REQUIRE(plain.ok());
  const std::string text(plain->begin(), plain->end());
  CHECK_THAT(text, !Contains("red"));
  CHECK_THAT(text, !Contains("valid"));
  CHECK_THAT(text, Contains("\n3 0 1 4\n"));
  CHECK_THAT(text, Contains("\n0.100000001 0 1.17549435e-38\n"));  // %.9g, the max_digits10 of float
  // Colours: linear 0.5 is sRGB 0.7354 -> 188; linear 1 -> 255; linear 0 -> 0.
  Mesh m = pyramid(true, false);
  const auto colored = write_ply_bytes(m, PlyWriteOptions{PlyFormat::kAscii});
  REQUIRE(colored.ok());
  const std::string ctext(colored->begin(), colored->end());
  CHECK_THAT(ctext, Contains("\n1 3.39999995e+38 0 255 0 10\n"));
  CHECK_THAT(ctext, Contains("\n1 1 -2.5 188 225 56\n"));
}

TEST_CASE("ascii polygons are fan-triangulated", "[io][ply]") {
  const auto r = read_text(kQuadAscii);
  REQUIRE(r.ok());
  CHECK(r->num_vertices() == 5);
  REQUIRE(r->num_triangles() == 5);
  Eigen::Matrix<std::int32_t, 3, 5> want;
  want << 0, 0, 4, 4, 4,  //
      1, 2, 0, 1, 2,      //
      2, 3, 1, 2, 3;      //
  CHECK(r->triangles == want);
  CHECK_FALSE(r->has_colors());
  CHECK_FALSE(r->has_mask());
  CHECK(r->positions(2, 4) == 1.0f);
}

TEST_CASE("ascii: vertex_index naming, uint8/int32 list types and diffuse colours", "[io][ply]") {
  const std::string text =
      "ply\n"
      "format ascii 1.0\n"
      "element vertex 3\n"
      "property float32 x\n"
      "property float32 y\n"
      "property float32 z\n"
      "property uint8 diffuse_red\n"
      "property uint8 diffuse_green\n"
      "property uint8 diffuse_blue\n"
      "element face 1\n"
      "property list uint8 int32 vertex_index\n"
      "end_header\n"
      "0 0 0 255 0 128\n"
      "1 0 0 0 255 10\n"
      "0 1 0 20 30 40\n"
      "3 2 1 0\n";
  const auto r = read_text(text);
  REQUIRE(r.ok());
  REQUIRE(r->num_triangles() == 1);
  CHECK(r->triangles(0, 0) == 2);
  CHECK(r->triangles(1, 0) == 1);
  CHECK(r->triangles(2, 0) == 0);
  REQUIRE(r->has_colors());
  using rmorph::io::srgb_to_linear;
  CHECK(r->colors(0, 0) == Approx(1.0f));
  CHECK(r->colors(1, 0) == 0.0f);
  CHECK(r->colors(2, 0) == Approx(srgb_to_linear(128.0f / 255.0f)).epsilon(1e-6));
  CHECK(r->colors(2, 1) == Approx(srgb_to_linear(10.0f / 255.0f)).epsilon(1e-6));
  CHECK(r->colors(1, 2) == Approx(srgb_to_linear(30.0f / 255.0f)).epsilon(1e-6));
}

TEST_CASE("ascii: float colours are sRGB values in [0, 1]", "[io][ply]") {
  const std::string text =
      "ply\n"
      "format ascii 1.0\n"
      "element vertex 3\n"
      "property float x\n"
      "property float y\n"
      "property float z\n"
      "property float red\n"
      "property float green\n"
      "property float blue\n"
      "property float alpha\n"
      "element face 1\n"
      "property list uchar uint vertex_indices\n"
      "end_header\n"
      "0 0 0 0.5 1 0 0.25\n"
      "1 0 0 0.04 0.2 1.5 1\n"
      "0 1 0 -0.1 0.9 0.01 1\n"
      "3 0 1 2\n";
  const auto r = read_text(text);
  REQUIRE(r.ok());
  REQUIRE(r->has_colors());
  CHECK(r->colors(0, 0) == Approx(0.214041140f).epsilon(1e-6));
  CHECK(r->colors(1, 0) == Approx(1.0f));
  CHECK(r->colors(0, 1) == Approx(0.04f / 12.92f).epsilon(1e-6));
  CHECK(r->colors(2, 1) == Approx(1.0f));  // clamped
  CHECK(r->colors(0, 2) == 0.0f);          // clamped
  CHECK(r->colors(1, 2) == Approx(rmorph::io::srgb_to_linear(0.9f)).epsilon(1e-6));
}

TEST_CASE("ascii: unknown properties and elements are skipped", "[io][ply]") {
  const std::string text =
      "ply\n"
      "format ascii 1.0\n"
      "comment an element before the vertices, lists everywhere\n"
      "element camera 1\n"
      "property float view_px\n"
      "property list uchar float params\n"
      "element vertex 3\n"
      "property float x\n"
      "property float confidence\n"
      "property float y\n"
      "property list uchar int neighbours\n"
      "property float z\n"
      "property uchar alpha\n"
      "element material 2\n"
      "property list int uchar name\n"
      "property double shininess\n"
      "element face 1\n"
      "property uchar flags\n"
      "property list uchar int vertex_indices\n"
      "property list uchar float texcoord\n"
      "element edge 1\n"
      "property int vertex1\n"
      "property int vertex2\n"
      "end_header\n"
      "1.5 2 0.5 0.25\n"
      "0 0.9 0 2 1 2 0 255\n"
      "1 0.8 0 0 0 128\n"
      "0 0.7 1 3 0 1 1 7 0\n"
      "3 65 66 67 0.5\n"
      "0 1e3\n"
      "7 3 0 1 2 6 0 0 1 0 1 1\n"
      "0 1\n";
  const auto r = read_text(text);
  REQUIRE(r.ok());
  REQUIRE(r->num_vertices() == 3);
  Eigen::Matrix3f want;
  want << 0, 1, 0,  //
      0, 0, 1,      //
      0, 0, 7;      //
  CHECK(r->positions == want);
  REQUIRE(r->num_triangles() == 1);
  CHECK(r->triangles(0, 0) == 0);
  CHECK(r->triangles(1, 0) == 1);
  CHECK(r->triangles(2, 0) == 2);
  CHECK_FALSE(r->has_colors());
}

TEST_CASE("ascii: a valid property becomes the mask, and missing vertices may be NaN", "[io][ply]") {
  const std::string text =
      "ply\n"
      "format ascii 1.0\n"
      "element vertex 4\n"
      "property float x\n"
      "property float y\n"
      "property float z\n"
      "property uchar valid\n"
      "element face 2\n"
      "property list uchar int vertex_indices\n"
      "end_header\n"
      "0 0 0 1\n"
      "1 0 0 7\n"
      "nan nan nan 0\n"
      "0 1 0 1\n"
      "3 0 1 2\n"
      "3 0 2 3\n";
  const auto r = read_text(text);
  REQUIRE(r.ok());
  REQUIRE(r->has_mask());
  CHECK(r->valid[0] == 1);
  CHECK(r->valid[1] == 1);  // nonzero means observed
  CHECK(r->valid[2] == 0);
  CHECK(r->valid[3] == 1);
  CHECK(std::isnan(r->positions(0, 2)));
  CHECK(r->num_valid() == 3);
}

TEST_CASE("ascii: CRLF line ends, comments, obj_info, blank lines and trailing data", "[io][ply]") {
  std::string text =
      "ply\r\n"
      "format ascii 1.0\r\n"
      "comment made by hand\r\n"
      "obj_info scanner 3000\r\n"
      "\r\n"
      "element vertex 3\r\n"
      "property float x\r\n"
      "property float y\r\n"
      "property float z\r\n"
      "element face 1\r\n"
      "property list uchar int vertex_indices\r\n"
      "end_header\r\n"
      "0 0 0\r\n"
      "\t1   0 0 \r\n"
      "\r\n"
      "0 +1 -0.0\r\n"
      "3 0 1 2\r\n"
      "this is not PLY data and is ignored\r\n";
  const auto r = read_text(text);
  REQUIRE(r.ok());
  CHECK(r->positions(1, 2) == 1.0f);
  CHECK(r->positions(0, 1) == 1.0f);
  CHECK(r->num_triangles() == 1);
  // The last line may lack its newline.
  const std::string bare =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2";
  CHECK(read_text(bare).ok());
}

TEST_CASE("binary: double coordinates, ushort colours and uint32 list counts", "[io][ply]") {
  ByteBuilder b;
  b.text(
      "ply\n"
      "format binary_little_endian 1.0\n"
      "element vertex 4\n"
      "property double x\n"
      "property double y\n"
      "property double z\n"
      "property ushort red\n"
      "property ushort green\n"
      "property ushort blue\n"
      "property short quality\n"
      "element face 2\n"
      "property list uint32 int32 vertex_indices\n"
      "property list uint8 double extra\n"
      "end_header\n");
  b.put3(0.0, 0.0, 0.0).put3<std::uint16_t>(0, 65535, 32768).put<std::int16_t>(-5);
  b.put3(0.1, 0.0, 0.0).put3<std::uint16_t>(1, 2, 3).put<std::int16_t>(5);
  b.put3(1.0, 1.0, -2.5).put3<std::uint16_t>(65535, 65535, 65535).put<std::int16_t>(0);
  b.put3(0.0, 1e-3, 1e30).put3<std::uint16_t>(0, 0, 0).put<std::int16_t>(0);
  b.put<std::uint32_t>(4).put3<std::int32_t>(0, 1, 2).put<std::int32_t>(3).put<std::uint8_t>(1).put(9.0);
  b.put<std::uint32_t>(3).put3<std::int32_t>(3, 2, 1).put<std::uint8_t>(0);
  b.text("trailing");
  const auto r = read_ply_bytes(b.bytes, kName);
  REQUIRE(r.ok());
  REQUIRE(r->num_vertices() == 4);
  CHECK(r->positions(0, 1) == 0.1f);
  CHECK(r->positions(1, 3) == 1e-3f);
  CHECK(r->positions(2, 3) == 1e30f);
  CHECK(r->positions(2, 2) == -2.5f);
  REQUIRE(r->has_colors());
  CHECK(r->colors(0, 0) == 0.0f);
  CHECK(r->colors(1, 0) == Approx(1.0f));
  CHECK(r->colors(2, 0) == Approx(rmorph::io::srgb_to_linear(32768.0f / 65535.0f)).epsilon(1e-6));
  CHECK(r->colors(0, 2) == Approx(1.0f));
  REQUIRE(r->num_triangles() == 3);
  Eigen::Matrix<std::int32_t, 3, 3> want;
  want << 0, 0, 3,  //
      1, 2, 2,      //
      2, 3, 1;      //
  CHECK(r->triangles == want);
}

TEST_CASE("binary big-endian files with integer coordinates", "[io][ply]") {
  ByteBuilder b;
  b.text(
      "ply\n"
      "format binary_big_endian 1.0\n"
      "element vertex 3\n"
      "property float x\n"
      "property short y\n"
      "property int z\n"
      "property uchar red\n"
      "property uchar green\n"
      "property uchar blue\n"
      "property uint8 valid\n"
      "element face 1\n"
      "property list uchar uint vertex_indices\n"
      "end_header\n");
  b.big_endian = true;
  b.put(1.5f).put<std::int16_t>(-300).put<std::int32_t>(70000).put3<std::uint8_t>(255, 0, 0).put<std::uint8_t>(1);
  b.put(-2.0f).put<std::int16_t>(2).put<std::int32_t>(-1).put3<std::uint8_t>(0, 255, 0).put<std::uint8_t>(0);
  b.put(0.0f).put<std::int16_t>(0).put<std::int32_t>(0).put3<std::uint8_t>(0, 0, 255).put<std::uint8_t>(1);
  b.put<std::uint8_t>(3).put3<std::uint32_t>(0, 1, 2);
  const auto r = read_ply_bytes(b.bytes, kName);
  REQUIRE(r.ok());
  CHECK(r->positions(0, 0) == 1.5f);
  CHECK(r->positions(1, 0) == -300.0f);
  CHECK(r->positions(2, 0) == 70000.0f);
  CHECK(r->positions(0, 1) == -2.0f);
  CHECK(r->positions(2, 1) == -1.0f);
  CHECK(r->colors(0, 0) == Approx(1.0f));
  CHECK(r->colors(1, 1) == Approx(1.0f));
  CHECK(r->colors(0, 1) == 0.0f);
  CHECK(r->valid[1] == 0);
  CHECK(r->triangles(2, 0) == 2);
}

TEST_CASE("binary: list properties of unknown elements and vertices are skipped", "[io][ply]") {
  ByteBuilder b;
  b.text(
      "ply\n"
      "format binary_little_endian 1.0\n"
      "element meta 2\n"
      "property list ushort char text\n"
      "element vertex 3\n"
      "property list uchar float normals\n"
      "property float x\n"
      "property float y\n"
      "property float z\n"
      "element face 1\n"
      "property list int int vertex_indices\n"
      "end_header\n");
  b.put<std::uint16_t>(3).put3<std::int8_t>('a', 'b', 'c').put<std::uint16_t>(0);
  b.put<std::uint8_t>(0).put3(0.0f, 0.0f, 0.0f);
  b.put<std::uint8_t>(3).put3(9.0f, 9.0f, 9.0f).put3(1.0f, 0.0f, 0.0f);
  b.put<std::uint8_t>(1).put(9.0f).put3(0.0f, 1.0f, 0.0f);
  b.put<std::int32_t>(3).put3<std::int32_t>(0, 1, 2);
  const auto r = read_ply_bytes(b.bytes, kName);
  REQUIRE(r.ok());
  CHECK(r->positions(0, 1) == 1.0f);
  CHECK(r->positions(1, 2) == 1.0f);
  CHECK(r->positions(2, 2) == 0.0f);
  CHECK(r->num_triangles() == 1);
}

TEST_CASE("empty and non-PLY bytes are refused", "[io][ply]") {
  require_invalid(read_ply_bytes({}, kName), {"empty file"});
  require_invalid(read_text("hello world\n"), {"not a PLY file", "'ply' magic"});
  require_invalid(read_text("pl"), {"not a PLY file"});
  require_invalid(read_text("plyfoo\nformat ascii 1.0\nend_header\n"), {"not a PLY file"});
  require_invalid(read_text(std::string("\0\0\0\0", 4)), {"not a PLY file"});
}

TEST_CASE("bad headers are refused with the line and what was expected", "[io][ply]") {
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n";
  require_invalid(read_text(head), {"no end_header"});
  require_invalid(read_text(head + "end_hea"), {"no end_header"});
  require_invalid(read_text("ply\nformat binary_middle_endian 1.0\nend_header\n"),
                  {"header line 2", "unknown format 'binary_middle_endian'"});
  require_invalid(read_text("ply\nformat ascii 2.0\nend_header\n"), {"version '2.0'"});
  require_invalid(read_text("ply\nelement vertex 1\nend_header\n"), {"no format line"});
  require_invalid(read_text("ply\nformat ascii 1.0\nproperty float x\nend_header\n"),
                  {"header line 3", "before any element"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement vertex -3\nend_header\n"), {"vertex", "bad count '-3'"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n"),
                  {"header line 4", "unknown type 'float128'"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int x\nend_header\n"),
                  {"list count must be an integer"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement vertex 1\nfrobnicate 3\nend_header\n"),
                  {"header line 4", "unknown keyword 'frobnicate'"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement face 1\nend_header\n"), {"no vertex element"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement vertex 1\nelement vertex 2\nend_header\n"),
                  {"vertex", "declared twice"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float z\n"
                            "end_header\n"),
                  {"no 'x' property"});
  require_invalid(read_text(head + "element face 1\nproperty list uchar float vertex_indices\nend_header\n"),
                  {"vertex_indices", "indices must be integers"});
  require_invalid(read_text(head + "element face 1\nproperty int vertex_indices\nend_header\n"),
                  {"vertex_indices", "not a list"});
  require_invalid(read_text(head + "element face 1\nproperty list uchar int corners\nend_header\n"),
                  {"face element has no vertex_indices"});
  require_invalid(read_text(head + "property int red\nproperty int green\nproperty int blue\nend_header\n"),
                  {"'red' has type int", "colours must be"});
}

TEST_CASE("every truncation of a binary file is an error naming the element", "[io][ply]") {
  const auto full = write_ply_bytes(pyramid(true, true));
  REQUIRE(full.ok());
  const std::size_t body = header_size(*full);
  for (std::size_t len = 0; len < full->size(); ++len) {
    const std::span<const std::uint8_t> prefix(full->data(), len);
    const auto r = read_ply_bytes(prefix, kName);
    CAPTURE(len);
    REQUIRE_FALSE(r.ok());
    INFO(r.status().message());
    CHECK(r.status().code() == StatusCode::kInvalidData);
    CHECK_THAT(r.status().message(), StartsWith(kName + ": "));
    if (len >= body) {
      CHECK_THAT(r.status().message(), Contains("truncated: "));
      CHECK_THAT(r.status().message(), Contains("ends past the end of the file"));
      const bool in_vertices = len < body + 5 * 16;
      CHECK_THAT(r.status().message(), Contains(in_vertices ? "vertex" : "face"));
    } else if (len >= 3 && len + 1 < body) {
      CHECK_THAT(r.status().message(), Contains("end_header"));
    }
  }
  // The exact message for a cut inside vertex 2 (16 bytes per vertex).
  const auto r = read_ply_bytes(std::span<const std::uint8_t>(full->data(), body + 2 * 16 + 5), kName);
  require_invalid(r, {"truncated: vertex 2 of 5 ends past the end of the file"});
  const auto f = read_ply_bytes(std::span<const std::uint8_t>(full->data(), body + 5 * 16 + 13 * 4 + 1), kName);
  require_invalid(f, {"truncated: face 4 of 6 ends past the end of the file"});
  CHECK(read_ply_bytes(*full, kName).ok());
}

TEST_CASE("truncated or ragged ascii is an error naming the element", "[io][ply]") {
  const auto full = write_ply_bytes(pyramid(true, true), PlyWriteOptions{PlyFormat::kAscii});
  REQUIRE(full.ok());
  // Every index is one digit, so every cut before the final newline breaks an element.
  const std::size_t body = header_size(*full);
  for (std::size_t len = body; len + 1 < full->size(); ++len) {
    const auto r = read_ply_bytes(std::span<const std::uint8_t>(full->data(), len), kName);
    CAPTURE(len);
    REQUIRE_FALSE(r.ok());
    INFO(r.status().message());
    CHECK(r.status().code() == StatusCode::kInvalidData);
    CHECK_THAT(r.status().message(), StartsWith(kName + ": truncated: "));
  }
  const std::string quad(kQuadAscii);
  require_invalid(read_text(quad.substr(0, quad.find("1 1 0\n") + 3)), {"truncated: vertex 2 of 5 ends past"});
  require_invalid(read_text(quad.substr(0, quad.find("5 4 0 1") + 7)), {"truncated: face 1 of 2 ends past"});
  std::string short_line = quad;
  short_line.replace(short_line.find("1 0 0\n"), 6, "1 0\n");
  require_invalid(read_text(short_line), {"vertex 1: the line ends before property 'z'"});
  std::string long_line = quad;
  long_line.replace(long_line.find("1 0 0\n"), 6, "1 0 0 0\n");
  require_invalid(read_text(long_line), {"vertex 1: the line has more values than the header declares"});
  std::string short_face = quad;
  short_face.replace(short_face.find("4 0 1 2 3\n"), 10, "4 0 1 2\n");
  require_invalid(read_text(short_face), {"face 0: the line ends before property 'vertex_indices'"});
}

TEST_CASE("malformed ascii numbers are refused", "[io][ply]") {
  const std::string quad(kQuadAscii);
  auto with = [&](const std::string& from, const std::string& to) {
    std::string s = quad;
    s.replace(s.find(from), from.size(), to);
    return read_text(s);
  };
  require_invalid(with("1 1 0\n", "1 abc 0\n"), {"vertex 2: property 'y': 'abc' is not a valid float"});
  require_invalid(with("1 1 0\n", "1 1,5 0\n"), {"vertex 2", "'1,5' is not a valid float"});
  require_invalid(with("1 1 0\n", "1 1.0.0 0\n"), {"vertex 2", "'1.0.0'"});
  require_invalid(with("1 1 0\n", "1 ++1 0\n"), {"vertex 2", "'++1'"});
  require_invalid(with("1 1 0\n", "1 0x1p3 0\n"), {"vertex 2", "'0x1p3' is not a valid float"});  // no hex
  require_invalid(with("4 0 1 2 3\n", "4 0 1 2.5 3\n"), {"face 0", "'2.5' is not a valid int"});
  require_invalid(with("4 0 1 2 3\n", "300 0 1 2 3\n"), {"face 0", "'300' is out of range for uchar"});
  require_invalid(with("4 0 1 2 3\n", "4 0 1 99999999999 3\n"), {"face 0", "out of range for int"});
}

TEST_CASE("NaN and infinite coordinates are reported with the vertex", "[io][ply]") {
  const std::string quad(kQuadAscii);
  auto with = [&](const std::string& from, const std::string& to) {
    std::string s = quad;
    s.replace(s.find(from), from.size(), to);
    return read_text(s);
  };
  require_invalid(with("1 1 0\n", "1 nan 0\n"), {"vertex 2 has a NaN coordinate"});
  require_invalid(with("1 1 0\n", "1 1 NaN\n"), {"vertex 2 has a NaN coordinate"});
  require_invalid(with("1 1 0\n", "-inf 1 0\n"), {"vertex 2 has an infinite coordinate"});
  require_invalid(with("1 1 0\n", "1 1e39 0\n"), {"vertex 2 has an infinite coordinate"});  // overflows float

  auto binary = [](float bad) {
    ByteBuilder b;
    b.text("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
           "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n");
    b.put3(0.0f, 0.0f, 0.0f).put3(1.0f, 0.0f, 0.0f).put3(0.0f, 1.0f, bad);
    b.put<std::uint8_t>(3).put3<std::int32_t>(0, 1, 2);
    return read_ply_bytes(b.bytes, kName);
  };
  require_invalid(binary(kNaN), {"vertex 2 has a NaN coordinate"});
  require_invalid(binary(std::numeric_limits<float>::infinity()), {"vertex 2 has an infinite coordinate"});
  CHECK(binary(1.0f).ok());

  // A double beyond float's range becomes infinite, not undefined behaviour.
  ByteBuilder d;
  d.text("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
         "property double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n");
  d.put3(0.0, 0.0, 0.0).put3(-1e300, 0.0, 0.0).put3(0.0, 1.0, 0.0);
  d.put<std::uint8_t>(3).put3<std::int32_t>(0, 1, 2);
  require_invalid(read_ply_bytes(d.bytes, kName), {"vertex 1 has an infinite coordinate"});
}

TEST_CASE("face indices out of range, negative, and faces with fewer than 3 vertices", "[io][ply]") {
  const std::string quad(kQuadAscii);
  auto with = [&](const std::string& from, const std::string& to) {
    std::string s = quad;
    s.replace(s.find(from), from.size(), to);
    return read_text(s);
  };
  require_invalid(with("5 4 0 1 2 3\n", "5 4 0 900 2 3\n"), {"face 1 refers to vertex 900 but there are 5 vertices"});
  require_invalid(with("5 4 0 1 2 3\n", "5 4 0 5 2 3\n"), {"face 1 refers to vertex 5 but there are 5 vertices"});
  require_invalid(with("4 0 1 2 3\n", "4 0 -1 2 3\n"), {"face 0 refers to vertex -1 but there are 5 vertices"});
  require_invalid(with("5 4 0 1 2 3\n", "2 0 1\n"), {"face 1 has 2 vertices (a face needs at least 3)"});
  require_invalid(with("4 0 1 2 3\n", "0\n"), {"face 0 has 0 vertices"});

  ByteBuilder b;
  b.text("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
         "property float z\nelement face 2\nproperty list char uint vertex_indices\nend_header\n");
  b.put3(0.0f, 0.0f, 0.0f).put3(1.0f, 0.0f, 0.0f).put3(0.0f, 1.0f, 0.0f).put3(1.0f, 1.0f, 0.0f);
  auto faces = [&](std::int8_t count, std::uint32_t last) {
    ByteBuilder c = b;
    c.put<std::int8_t>(3).put3<std::uint32_t>(0, 1, 2);
    c.put<std::int8_t>(count).put3<std::uint32_t>(2, 1, last);
    return read_ply_bytes(c.bytes, kName);
  };
  CHECK(faces(3, 3).ok());
  require_invalid(faces(3, 4000000000U), {"face 1 refers to vertex 4000000000 but there are 4 vertices"});
  require_invalid(faces(2, 3), {"face 1 has 2 vertices"});
  require_invalid(faces(-1, 3), {"face 1", "negative length (-1)"});
}

TEST_CASE("mesh::validate's verdict is prefixed with the name", "[io][ply]") {
  const std::string quad(kQuadAscii);
  std::string s = quad;
  s.replace(s.find("4 0 1 2 3\n"), 10, "3 0 1 1\n");
  require_invalid(read_text(s), {"triangle 0 is degenerate"});
  require_invalid(read_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                            "property float z\nend_header\n"),
                  {"empty"});
  const std::string cloud =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
      "end_header\n0 0 0\n1 1 1\n";
  require_invalid(read_text(cloud), {"no triangles"});
  PlyReadOptions options;
  options.validate.allow_empty_triangles = true;
  CHECK(read_text(cloud, options).ok());
  // An empty face element needs no vertex_indices list.
  std::string cloud_with_faces = cloud;
  cloud_with_faces.replace(cloud.find("end_header"), 10, "element face 0\nend_header");
  CHECK(read_text(cloud_with_faces, options).ok());
}

TEST_CASE("huge declared counts are refused before allocating", "[io][ply]") {
  auto file_of = [](const std::string& format, const std::string& vertices, const std::string& faces) {
    std::string s = "ply\nformat " + format + " 1.0\nelement vertex " + vertices +
                    "\nproperty float x\nproperty float y\nproperty float z\nelement face " + faces +
                    "\nproperty list uchar int vertex_indices\nend_header\n";
    s.resize(200, '\x01');
    return bytes_of(s);
  };
  const auto start = std::chrono::steady_clock::now();
  // Past max_elements (default 50 million).
  require_invalid(read_ply_bytes(file_of("binary_little_endian", "4000000000", "1"), kName),
                  {"4000000000 vertex elements", "more than the limit of 50000000"});
  require_invalid(read_ply_bytes(file_of("ascii", "4000000000", "1"), kName), {"4000000000 vertex elements"});
  require_invalid(read_ply_bytes(file_of("ascii", "3", "18446744073709551615"), kName),
                  {"18446744073709551615 face elements"});
  require_invalid(read_ply_bytes(file_of("ascii", "3", "18446744073709551616"), kName), {"face", "bad count"});
  // Within the limit but more than the bytes could hold: refused by the data size, not by allocating.
  PlyReadOptions lax;
  lax.max_elements = 10'000'000'000LL;
  require_invalid(read_ply_bytes(file_of("binary_little_endian", "4000000000", "1"), kName, lax),
                  {"truncated: vertex ", " of 4000000000 ends past the end of the file"});
  require_invalid(read_ply_bytes(file_of("binary_big_endian", "4000000000", "1"), kName, lax),
                  {"truncated: vertex ", " of 4000000000"});
  require_invalid(read_ply_bytes(file_of("ascii", "4000000000", "1"), kName, lax),
                  {"truncated: vertex 0 of 4000000000 ends past the end of the file"});
  ByteBuilder faces;
  faces.text("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
             "property float z\nelement face 4000000000\nproperty list uchar int vertex_indices\nend_header\n");
  faces.put3(0.0f, 0.0f, 0.0f).put3(1.0f, 0.0f, 0.0f).put3(0.0f, 1.0f, 0.0f);
  while (faces.bytes.size() + 13 <= 250) faces.put<std::uint8_t>(3).put3<std::int32_t>(0, 1, 2);
  faces.put<std::uint8_t>(3);
  require_invalid(read_ply_bytes(faces.bytes, kName, lax), {"truncated: face ", " of 4000000000 ends past"});
  // A list length far past the end.
  ByteBuilder b;
  b.text("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
         "property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n");
  b.put3(0.0f, 0.0f, 0.0f).put3(1.0f, 0.0f, 0.0f).put3(0.0f, 1.0f, 0.0f);
  b.put<std::uint32_t>(4000000000U).put3<std::int32_t>(0, 1, 2);
  require_invalid(read_ply_bytes(b.bytes, kName, lax), {"truncated: face 0 of 1 ends past the end of the file"});
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  CHECK(seconds < 0.5);
}

TEST_CASE("max_elements applies to every element", "[io][ply]") {
  PlyReadOptions options;
  options.max_elements = 4;
  require_invalid(read_text(kQuadAscii, options), {"5 vertex elements", "more than the limit of 4"});
  options.max_elements = 5;
  CHECK(read_text(kQuadAscii, options).ok());
  const std::string extra = std::string(kQuadAscii).replace(std::string(kQuadAscii).find("end_header"), 10,
                                                            "element junk 6\nproperty uchar a\nend_header");
  require_invalid(read_text(extra, options), {"6 junk elements"});
}

TEST_CASE("write_ply then read_ply through a file", "[io][ply]") {
  const std::string dir = rmorph::test::temp_dir("ply_files");
  const std::string path = dir + "/pyramid.ply";
  const Mesh m = pyramid(true, true);
  for (const PlyFormat format : {PlyFormat::kBinaryLittleEndian, PlyFormat::kAscii}) {
    REQUIRE(rmorph::io::write_ply(path, m, PlyWriteOptions{format}).ok());
    const auto r = rmorph::io::read_ply(path);
    REQUIRE(r.ok());
    CHECK(r->positions.leftCols(4) == m.positions.leftCols(4));
    CHECK(r->triangles == m.triangles);
    CHECK(r->valid == m.valid);
  }
  // Messages name the file, not the whole path.
  std::string bad_bytes = "ply\nformat ascii 1.0\nend_header\n";
  REQUIRE(rmorph::io::write_file_atomic(dir + "/bad.ply", bad_bytes).ok());
  require_error(rmorph::io::read_ply(dir + "/bad.ply"), StatusCode::kInvalidData,
                {"bad.ply: the header declares no vertex element"}, "bad.ply");
}

TEST_CASE("read_ply on a missing file is kNotFound naming the path", "[io][ply]") {
  const std::string path = rmorph::test::temp_dir("ply_missing") + "/nothing-here.ply";
  const auto r = rmorph::io::read_ply(path);
  REQUIRE_FALSE(r.ok());
  CHECK(r.status().code() == StatusCode::kNotFound);
  CHECK_THAT(r.status().message(), Contains(path));
}

TEST_CASE("writing an invalid mesh fails and leaves the old file intact", "[io][ply]") {
  const std::string dir = rmorph::test::temp_dir("ply_keep");
  const std::string path = dir + "/keep.ply";
  REQUIRE(rmorph::io::write_ply(path, pyramid(false, false)).ok());
  const auto before = rmorph::io::read_file(path);
  REQUIRE(before.ok());

  Mesh bad = pyramid(false, false);
  bad.positions(1, 2) = kNaN;
  const auto bytes = write_ply_bytes(bad);
  REQUIRE_FALSE(bytes.ok());
  CHECK(bytes.status().code() == StatusCode::kInvalidData);
  CHECK_THAT(bytes.status().message(), Contains("vertex 2 has a NaN coordinate"));

  const rmorph::Status s = rmorph::io::write_ply(path, bad, PlyWriteOptions{PlyFormat::kAscii});
  REQUIRE_FALSE(s.ok());
  CHECK(s.code() == StatusCode::kInvalidData);
  CHECK_THAT(s.message(), StartsWith("keep.ply: "));
  CHECK_THAT(s.message(), Contains("vertex 2 has a NaN coordinate"));
  const auto after = rmorph::io::read_file(path);
  REQUIRE(after.ok());
  CHECK(*after == *before);
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir)) ++files;
  CHECK(files == 1);  // no temporary left behind

  Mesh no_triangles = pyramid(false, false);
  no_triangles.triangles.resize(3, 0);
  CHECK_FALSE(write_ply_bytes(no_triangles).ok());
}

TEST_CASE("fuzz: random byte mutations and truncations never crash", "[io][ply]") {
  const auto binary = write_ply_bytes(pyramid(true, true));
  const auto ascii = write_ply_bytes(pyramid(true, true), PlyWriteOptions{PlyFormat::kAscii});
  REQUIRE(binary.ok());
  REQUIRE(ascii.ok());
  std::mt19937 rng(20240611);
  const char interesting[] = {'0', '9', '-', '.', ' ', '\n', '\r', 'e', 'n', '\0', '\xff', '\x80'};
  int errors = 0;
  for (int iteration = 0; iteration < 2000; ++iteration) {
    std::vector<std::uint8_t> bytes = (iteration % 2 == 0) ? *binary : *ascii;
    const std::size_t pos = std::uniform_int_distribution<std::size_t>(0, bytes.size() - 1)(rng);
    switch (std::uniform_int_distribution<int>(0, 3)(rng)) {
      case 0: bytes[pos] = static_cast<std::uint8_t>(rng() & 0xff); break;
      case 1: bytes[pos] = static_cast<std::uint8_t>(interesting[rng() % sizeof(interesting)]); break;
      case 2: bytes[pos] ^= static_cast<std::uint8_t>(1u << (rng() % 8)); break;
      default: bytes.resize(pos); break;
    }
    const auto r = read_ply_bytes(bytes, kName);
    if (!r.ok()) {
      ++errors;
      CAPTURE(iteration, pos);
      INFO(r.status().message());
      CHECK(r.status().code() == StatusCode::kInvalidData);
      CHECK_THAT(r.status().message(), StartsWith(kName + ": "));
    } else {
      CHECK(rmorph::mesh::validate(*r).ok());
    }
  }
  // Most mutations of a small file break it; some (a coordinate's bits) do not.
  CHECK(errors > 500);
  CHECK(errors < 2000);
}
