// Small meshes and file builders shared by the I/O tests (tests/io/).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "rmorph/mesh/mesh.hpp"

namespace rmorph::test {

inline std::vector<std::uint8_t> bytes_of(const std::string& s) { return {s.begin(), s.end()}; }

/// Appends text and little-endian binary values.
struct Bytes {
  std::vector<std::uint8_t> data;
  Bytes& text(const std::string& s) {
    data.insert(data.end(), s.begin(), s.end());
    return *this;
  }
  template <typename T>
  Bytes& put(T v) {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    data.insert(data.end(), b, b + sizeof(T));
    return *this;
  }
};

/// A closed octahedron with awkward coordinates (not representable in few digits) and, optionally,
/// colours spread over [0, 1].
inline mesh::Mesh octahedron(bool colors) {
  mesh::Mesh m;
  m.positions.resize(3, 6);
  m.positions << 0.1234567f, -0.9876543f, 0.0f, 0.0f, 0.0f, 0.0f,  //
      0.0f, 0.0f, 1.0e-3f, -0.7654321f, 0.0f, 0.0f,                 //
      0.0f, 0.0f, 0.0f, 0.0f, 12.345678f, -3.3333333f;
  m.triangles.resize(3, 8);
  m.triangles << 0, 2, 1, 3, 2, 0, 3, 1,  //
      2, 1, 3, 0, 0, 3, 1, 2,             //
      4, 4, 4, 4, 5, 5, 5, 5;
  if (colors) {
    m.colors.resize(3, 6);
    m.colors << 0.0f, 1.0f, 0.5f, 0.001f, 0.2f, 0.75f,  //
        0.3f, 0.0f, 1.0f, 0.9f, 0.0123f, 0.5f,           //
        1.0f, 0.25f, 0.0f, 0.6f, 0.333f, 0.05f;
  }
  return m;
}

/// A regular grid of (k+1)² vertices and 2k² triangles in z = sin(x)·cos(y), coloured by position.
inline mesh::Mesh grid(int k, bool colors) {
  mesh::Mesh m;
  const int n = (k + 1) * (k + 1);
  m.positions.resize(3, n);
  if (colors) m.colors.resize(3, n);
  for (int j = 0; j <= k; ++j) {
    for (int i = 0; i <= k; ++i) {
      const int v = j * (k + 1) + i;
      const float x = static_cast<float>(i) / static_cast<float>(k);
      const float y = static_cast<float>(j) / static_cast<float>(k);
      m.positions.col(v) << x * 0.2f, y * 0.2f, 0.01f * std::sin(6.0f * x) * std::cos(5.0f * y);
      if (colors) m.colors.col(v) << x, y, 0.5f * (x + y);
    }
  }
  m.triangles.resize(3, 2 * k * k);
  int t = 0;
  for (int j = 0; j < k; ++j) {
    for (int i = 0; i < k; ++i) {
      const int a = j * (k + 1) + i;
      m.triangles.col(t++) << a, a + 1, a + k + 2;
      m.triangles.col(t++) << a, a + k + 2, a + k + 1;
    }
  }
  return m;
}

/// Binary STL of a mesh's triangles (zero normals, zero attribute words).
inline std::vector<std::uint8_t> binary_stl(const mesh::Mesh& m, const std::string& header = "rmorph test") {
  Bytes b;
  std::string h = header;
  h.resize(80, ' ');
  b.text(h).put(static_cast<std::uint32_t>(m.num_triangles()));
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) b.put(0.0f);
    for (int c = 0; c < 3; ++c) {
      for (int k = 0; k < 3; ++k) b.put(m.positions(k, m.triangles(c, t)));
    }
    b.put(std::uint16_t{0});
  }
  return b.data;
}

/// Ascii STL of a mesh's triangles, coordinates printed with 9 significant digits.
inline std::string ascii_stl(const mesh::Mesh& m) {
  std::string s = "solid test\n";
  char buf[128];
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    s += "  facet normal 0 0 1\n    outer loop\n";
    for (int c = 0; c < 3; ++c) {
      const auto v = m.triangles(c, t);
      std::snprintf(buf, sizeof(buf), "      vertex %.9g %.9g %.9g\n", static_cast<double>(m.positions(0, v)),
                    static_cast<double>(m.positions(1, v)), static_cast<double>(m.positions(2, v)));
      s += buf;
    }
    s += "    endloop\n  endfacet\n";
  }
  s += "endsolid test\n";
  return s;
}

}  // namespace rmorph::test

namespace rmorph::test {

inline std::string base64(const std::vector<std::uint8_t>& data) {
  static const char kB64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < data.size(); i += 3) {
    const std::uint32_t a = data[i];
    const std::uint32_t b = i + 1 < data.size() ? data[i + 1] : 0;
    const std::uint32_t c = i + 2 < data.size() ? data[i + 2] : 0;
    const std::uint32_t t = (a << 16) | (b << 8) | c;
    out += kB64[(t >> 18) & 63];
    out += kB64[(t >> 12) & 63];
    out += i + 1 < data.size() ? kB64[(t >> 6) & 63] : '=';
    out += i + 2 < data.size() ? kB64[t & 63] : '=';
  }
  return out;
}

/// A glTF JSON with one triangle: 3 float positions (bytes 0..35, vertex 1 given by `p1`) and 3 uint16
/// indices (36..41); `accessors`, `meshes`, `nodes` replace the defaults when not empty.
inline std::string triangle_gltf(const std::string& accessors = "", const std::string& meshes = "",
                                 const std::string& nodes = "", float p1x = 1.0f,
                                 const std::vector<std::uint16_t>& indices = {0, 1, 2}) {
  Bytes bin;
  for (float v : {0.f, 0.f, 0.f, p1x, 0.f, 0.f, 0.f, 1.f, 0.f}) bin.put(v);
  for (std::uint16_t i : indices) bin.put(i);
  while (bin.data.size() % 4 != 0) bin.put(std::uint8_t{0});
  const std::string acc = accessors.empty()
      ? R"([{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"},)"
        R"({"bufferView":1,"componentType":5123,"count":)" + std::to_string(indices.size()) + R"(,"type":"SCALAR"}])"
      : accessors;
  const std::string msh = meshes.empty() ? R"([{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}])" : meshes;
  const std::string nds = nodes.empty() ? R"([{"mesh":0}])" : nodes;
  return R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":)" + nds +
         R"(,"meshes":)" + msh + R"(,"accessors":)" + acc +
         R"(,"bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":)" +
         std::to_string(2 * indices.size()) + R"(}],"buffers":[{"byteLength":)" + std::to_string(bin.data.size()) +
         R"(,"uri":"data:application/octet-stream;base64,)" + base64(bin.data) + R"("}]})";
}

}  // namespace rmorph::test
