// STL, the stereolithography format (3D Systems, "StereoLithography Interface Specification", 1989):
// ascii and binary readers. STL repeats each corner per triangle; identical corners are welded back into
// shared vertices with a hash map on their bit patterns.
#include "rmorph/io/stl.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "rmorph/io/file.hpp"
#include "text_number.hpp"

namespace rmorph::io {

namespace {

using text_detail::parse_double;
using text_detail::printable;
using text_detail::to_float;

std::uint32_t load_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

float load_f32(const std::uint8_t* p) {
  const std::uint32_t u = load_u32(p);
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

struct Key {
  std::uint32_t x, y, z;
  bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct KeyHash {
  std::size_t operator()(const Key& k) const {
    std::uint64_t h = 0x9E3779B97F4A7C15ull;
    for (std::uint32_t v : {k.x, k.y, k.z}) h = (h ^ v) * 0x100000001B3ull + (h >> 29);
    return static_cast<std::size_t>(h);
  }
};

/// Collects corners, welding bit-identical ones.
class Welder {
 public:
  explicit Welder(std::size_t expected_corners) {
    map_.reserve(expected_corners / 4);
    positions_.reserve(expected_corners / 2);
  }
  std::int32_t add(const float p[3]) {
    Key k{};
    float q[3];
    for (int c = 0; c < 3; ++c) q[c] = p[c] == 0.0f ? 0.0f : p[c];  // −0 welds with +0
    std::memcpy(&k.x, &q[0], 4);
    std::memcpy(&k.y, &q[1], 4);
    std::memcpy(&k.z, &q[2], 4);
    const auto [it, inserted] = map_.try_emplace(k, static_cast<std::int32_t>(positions_.size() / 3));
    if (inserted) positions_.insert(positions_.end(), q, q + 3);
    return it->second;
  }
  /// Adds a triangle; drops it when welding made two corners equal.
  void triangle(const float c[9]) {
    const std::int32_t a = add(c);
    const std::int32_t b = add(c + 3);
    const std::int32_t d = add(c + 6);
    if (a == b || b == d || a == d) {
      ++dropped_;
      return;
    }
    triangles_.insert(triangles_.end(), {a, b, d});
  }
  StatusOr<mesh::Mesh> finish(const std::string& name, std::uint64_t read, const MeshReadOptions& options) {
    if (triangles_.empty()) {
      return invalid_data(name + ": no triangle" +
                          (read == 0 ? std::string(" in the file")
                                     : " left: all " + std::to_string(read) + " are degenerate (two equal corners)"));
    }
    mesh::Mesh m;
    const auto n = static_cast<Eigen::Index>(positions_.size() / 3);
    m.positions = Eigen::Map<const Matrix3Xf>(positions_.data(), 3, n);
    m.triangles = Eigen::Map<const Matrix3Xi>(triangles_.data(), 3, static_cast<Eigen::Index>(triangles_.size() / 3));
    const Status valid = mesh::validate(m, options.validate);
    if (!valid.ok()) return valid.with_context(name);
    return m;
  }

 private:
  std::unordered_map<Key, std::int32_t, KeyHash> map_;
  std::vector<float> positions_;
  std::vector<std::int32_t> triangles_;
  std::size_t dropped_ = 0;
};

Status check_finite(const float c[9], std::uint64_t t) {
  for (int k = 0; k < 9; ++k) {
    if (!std::isfinite(c[k])) {
      return invalid_data("triangle " + std::to_string(t) + " corner " + std::to_string(k / 3) + " has " +
                          (std::isnan(c[k]) ? "a NaN" : "an infinite") + " coordinate");
    }
  }
  return ok_status();
}

StatusOr<mesh::Mesh> read_binary(std::span<const std::uint8_t> bytes, const std::string& name,
                                 const MeshReadOptions& options) {
  if (bytes.size() < 84) {
    return invalid_data(name + ": truncated binary STL (" + std::to_string(bytes.size()) +
                        " bytes, shorter than the 84-byte header)");
  }
  const std::uint64_t count = load_u32(bytes.data() + 80);
  const std::uint64_t need = 84 + 50 * count;
  if (need > bytes.size()) {
    return invalid_data(name + ": truncated binary STL: the header declares " + std::to_string(count) +
                        " triangles (" + std::to_string(need) + " bytes) but the file has " +
                        std::to_string(bytes.size()));
  }
  if (count > static_cast<std::uint64_t>(std::max<std::int64_t>(options.max_elements, 0))) {
    return invalid_data(name + ": " + std::to_string(count) + " triangles exceed the limit of " +
                        std::to_string(options.max_elements) + " (MeshReadOptions::max_elements)");
  }
  Welder welder(static_cast<std::size_t>(3 * count));
  float c[9];
  for (std::uint64_t t = 0; t < count; ++t) {
    const std::uint8_t* p = bytes.data() + 84 + 50 * t + 12;  // skip the facet normal
    for (int k = 0; k < 9; ++k) c[k] = load_f32(p + 4 * k);
    const Status finite = check_finite(c, t);
    if (!finite.ok()) return finite.with_context(name);
    welder.triangle(c);
  }
  return welder.finish(name, count, options);
}

StatusOr<mesh::Mesh> read_ascii(std::string_view text, const std::string& name, const MeshReadOptions& options) {
  if (const std::size_t nul = text.find('\0'); nul != std::string_view::npos) {
    return invalid_data(name + ": binary data in an ascii STL (a NUL byte at offset " + std::to_string(nul) + ")");
  }
  const auto max = static_cast<std::uint64_t>(std::max<std::int64_t>(options.max_elements, 0));
  Welder welder(std::min<std::size_t>(text.size() / 40, 1u << 24));
  std::size_t pos = 0;
  std::size_t line = 1;
  // Words with their line numbers; a word never spans lines.
  const auto next_word = [&](std::string_view* word) {
    while (pos < text.size()) {
      const char ch = text[pos];
      if (ch == '\n') ++line;
      if (ch != ' ' && ch != '\t' && ch != '\r' && ch != '\n' && ch != '\f' && ch != '\v') break;
      ++pos;
    }
    if (pos >= text.size()) return false;
    const std::size_t start = pos;
    while (pos < text.size() && text[pos] != ' ' && text[pos] != '\t' && text[pos] != '\r' && text[pos] != '\n' &&
           text[pos] != '\f' && text[pos] != '\v') {
      ++pos;
    }
    *word = text.substr(start, pos - start);
    return true;
  };
  // At the end of a file that ends with a newline, the last line is the one before the counter's.
  const auto where = [&]() {
    const bool past_last = pos >= text.size() && !text.empty() && text.back() == '\n' && line > 1;
    return name + ": line " + std::to_string(past_last ? line - 1 : line) + ": ";
  };
  std::string_view w;
  if (!next_word(&w) || w != "solid") return invalid_data(name + ": not an STL file (no 'solid' and not binary)");
  // The solid's name: the rest of the first line.
  while (pos < text.size() && text[pos] != '\n') ++pos;
  std::uint64_t triangles = 0;
  bool ended = false;
  float c[9];
  while (next_word(&w)) {
    if (w == "endsolid") {
      ended = true;
      while (pos < text.size() && text[pos] != '\n') ++pos;
      // Several solids may follow one another.
      if (!next_word(&w)) break;
      if (w != "solid") return invalid_data(where() + "expected 'solid' or the end after 'endsolid', found '" + printable(w) + "'");
      ended = false;
      while (pos < text.size() && text[pos] != '\n') ++pos;
      continue;
    }
    if (w != "facet") return invalid_data(where() + "expected 'facet' or 'endsolid', found '" + printable(w) + "'");
    // facet normal nx ny nz (the normal is recomputed by whoever needs it)
    for (int k = 0; k < 4; ++k) {
      if (!next_word(&w)) return invalid_data(where() + "truncated: the file ends inside triangle " + std::to_string(triangles));
    }
    if (!next_word(&w) || w != "outer") return invalid_data(where() + "expected 'outer loop' in triangle " + std::to_string(triangles));
    if (!next_word(&w) || w != "loop") return invalid_data(where() + "expected 'outer loop' in triangle " + std::to_string(triangles));
    for (int k = 0; k < 3; ++k) {
      if (!next_word(&w)) return invalid_data(where() + "truncated: the file ends inside triangle " + std::to_string(triangles));
      if (w != "vertex") {
        return invalid_data(where() + "expected 'vertex x y z' (corner " + std::to_string(k) + " of triangle " +
                            std::to_string(triangles) + "), found '" + printable(w) + "'");
      }
      for (int d = 0; d < 3; ++d) {
        if (!next_word(&w)) return invalid_data(where() + "truncated: the file ends inside triangle " + std::to_string(triangles));
        double v = 0.0;
        if (!parse_double(w, v)) {
          return invalid_data(where() + "triangle " + std::to_string(triangles) + ": '" + printable(w) +
                              "' is not a number");
        }
        c[3 * k + d] = to_float(v);
      }
    }
    if (!next_word(&w) || w != "endloop") return invalid_data(where() + "expected 'endloop' after 3 vertices (triangle " + std::to_string(triangles) + ")");
    if (!next_word(&w) || w != "endfacet") return invalid_data(where() + "expected 'endfacet' (triangle " + std::to_string(triangles) + ")");
    const Status finite = check_finite(c, triangles);
    if (!finite.ok()) return finite.with_context(name + ": line " + std::to_string(line));
    if (triangles >= max) {
      return invalid_data(where() + "more than " + std::to_string(max) + " triangles (MeshReadOptions::max_elements)");
    }
    welder.triangle(c);
    ++triangles;
  }
  if (!ended) return invalid_data(name + ": truncated ascii STL: no 'endsolid' after " + std::to_string(triangles) + " triangles");
  return welder.finish(name, triangles, options);
}

bool starts_with_solid(std::span<const std::uint8_t> bytes) {
  std::size_t i = 0;
  while (i < bytes.size() && (bytes[i] == ' ' || bytes[i] == '\t' || bytes[i] == '\r' || bytes[i] == '\n')) ++i;
  return bytes.size() - i >= 5 && std::memcmp(bytes.data() + i, "solid", 5) == 0 &&
         (bytes.size() - i == 5 || std::isspace(static_cast<unsigned char>(bytes[i + 5])) != 0);
}

}  // namespace

StatusOr<mesh::Mesh> read_stl_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                    const MeshReadOptions& options) {
  if (bytes.empty()) return invalid_data(name + ": empty file");
  // Binary files may start with "solid" too (some exporters write it into the 80-byte header): text is
  // ascii only when the size does not fit the binary layout or no NUL byte says it is binary.
  const std::uint64_t binary_size =
      bytes.size() >= 84 ? 84 + 50 * static_cast<std::uint64_t>(load_u32(bytes.data() + 80)) : 0;
  const bool has_nul = std::memchr(bytes.data(), 0, bytes.size()) != nullptr;
  const bool binary = binary_size == bytes.size() || (has_nul && binary_size != 0 && binary_size <= bytes.size());
  if (!binary && starts_with_solid(bytes)) {
    return read_ascii(std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()), name, options);
  }
  return read_binary(bytes, name, options);
}

StatusOr<mesh::Mesh> read_stl(const std::string& path, const MeshReadOptions& options) {
  RMORPH_ASSIGN_OR_RETURN(const auto bytes, read_file(path));
  return read_stl_bytes(bytes, file_name(path), options);
}

}  // namespace rmorph::io
