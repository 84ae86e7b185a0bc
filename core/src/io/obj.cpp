// Wavefront OBJ and MTL (Wavefront Technologies, "Advanced Visualizer" file formats, appendix B1/B2):
// reader and writer. Polygons are triangulated by ear clipping (Meisters, "Polygons have ears", 1975) in
// the plane of their Newell normal (Sutherland, Sproull, Schumacker 1974), with a fan for degenerate or
// large polygons. Hand-written rather than tinyobjloader so that every error names its line and every
// input, however broken, ends in a Status (the reader is fuzzed, tests/io/test_fuzz.cpp).
#include "rmorph/io/obj.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <map>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "image_decode.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/ply.hpp"  // srgb_to_linear, linear_to_srgb
#include "text_number.hpp"

namespace rmorph::io {

namespace {

using text_detail::parse_double;
using text_detail::parse_int;
using text_detail::printable;
using text_detail::to_float;

constexpr std::size_t kMaxEarClipCorners = 16;  // O(n³) ear clipping; larger polygons are fanned

constexpr bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

/// Splits a line into words; a '#' starts a comment.
void split_words(std::string_view line, std::vector<std::string_view>* words) {
  words->clear();
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_blank(line[i])) ++i;
    if (i < line.size() && line[i] == '#') break;
    const std::size_t start = i;
    while (i < line.size() && !is_blank(line[i]) && line[i] != '#') ++i;
    if (i > start) words->push_back(line.substr(start, i - start));
  }
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_blank(s.back())) s.remove_suffix(1);
  return s;
}

/// Iterates over the lines of a text, counting them from 1.
class Lines {
 public:
  explicit Lines(std::string_view text) : text_(text) {}
  bool next(std::string_view* line) {
    if (pos_ >= text_.size()) return false;
    const std::size_t nl = text_.find('\n', pos_);
    const std::size_t end = nl == std::string_view::npos ? text_.size() : nl;
    *line = text_.substr(pos_, end - pos_);
    pos_ = end + 1;
    ++number_;
    return true;
  }
  [[nodiscard]] std::size_t number() const { return number_; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  std::size_t number_ = 0;
};

struct Material {
  Vector3f kd = Vector3f::Ones();  ///< linear
  std::string texture;             ///< map_Kd file name, empty for none
};

struct Corner {
  std::int32_t v;
  std::int32_t vt;   ///< -1 when the corner has none
  std::int32_t mat;  ///< -1 when no material applies
};

/// Resolves a 1-based or negative OBJ index against `count` elements; -1 when it is 0 or out of range.
std::int64_t resolve_index(std::int64_t i, std::int64_t count) {
  if (i > 0) return i <= count ? i - 1 : -1;
  if (i < 0) return -i <= count ? count + i : -1;
  return -1;
}

/// Ear clipping of a simple polygon given by 3D points; appends triangles as indices into `poly`.
/// Falls back to a fan when the polygon is degenerate, too large, or has no ear (self-intersecting).
void triangulate(const std::vector<Vector3d>& pts, std::vector<std::array<std::size_t, 3>>* out) {
  const std::size_t n = pts.size();
  const auto fan = [&](const std::vector<std::size_t>& idx) {
    for (std::size_t k = 1; k + 1 < idx.size(); ++k) out->push_back({idx[0], idx[k], idx[k + 1]});
  };
  std::vector<std::size_t> idx(n);
  for (std::size_t i = 0; i < n; ++i) idx[i] = i;
  if (n == 3 || n > kMaxEarClipCorners) return fan(idx);
  Vector3d normal = Vector3d::Zero();  // Newell's method
  for (std::size_t i = 0; i < n; ++i) {
    const Vector3d& a = pts[i];
    const Vector3d& b = pts[(i + 1) % n];
    normal += Vector3d((a.y() - b.y()) * (a.z() + b.z()), (a.z() - b.z()) * (a.x() + b.x()),
                       (a.x() - b.x()) * (a.y() + b.y()));
  }
  if (!normal.allFinite() || normal.squaredNorm() == 0.0) return fan(idx);
  int axis = 0;
  normal.cwiseAbs().maxCoeff(&axis);
  const int ax = (axis + 1) % 3;
  const int ay = (axis + 2) % 3;
  const double sign = normal[axis] > 0 ? 1.0 : -1.0;
  const auto p2 = [&](std::size_t i) { return std::array<double, 2>{pts[i][ax], pts[i][ay]}; };
  const auto cross = [](const std::array<double, 2>& o, const std::array<double, 2>& a, const std::array<double, 2>& b) {
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  };
  while (idx.size() > 3) {
    bool clipped = false;
    const std::size_t m = idx.size();
    for (std::size_t k = 0; k < m && !clipped; ++k) {
      const std::size_t ip = idx[(k + m - 1) % m];
      const std::size_t ic = idx[k];
      const std::size_t in = idx[(k + 1) % m];
      const auto a = p2(ip);
      const auto b = p2(ic);
      const auto c = p2(in);
      if (sign * cross(a, b, c) <= 0.0) continue;  // reflex or flat
      bool inside = false;
      for (std::size_t j = 0; j < m && !inside; ++j) {
        const std::size_t q = idx[j];
        if (q == ip || q == ic || q == in) continue;
        const auto p = p2(q);
        inside = sign * cross(a, b, p) >= 0.0 && sign * cross(b, c, p) >= 0.0 && sign * cross(c, a, p) >= 0.0;
      }
      if (inside) continue;
      out->push_back({ip, ic, in});
      idx.erase(idx.begin() + static_cast<std::ptrdiff_t>(k));
      clipped = true;
    }
    if (!clipped) return fan(idx);
  }
  out->push_back({idx[0], idx[1], idx[2]});
}

/// Parses an .mtl file into `materials` (name → material). Lenient: unknown statements are skipped, a
/// malformed Kd is an error naming the line.
Status parse_mtl(std::string_view text, const std::string& mtl_name, std::map<std::string, Material>* materials) {
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> w;
  Material* current = nullptr;
  while (lines.next(&line)) {
    split_words(line, &w);
    if (w.empty()) continue;
    const std::string where = mtl_name + ": line " + std::to_string(lines.number()) + ": ";
    if (w[0] == "newmtl") {
      if (w.size() < 2) return invalid_data(where + "newmtl without a name");
      current = &(*materials)[std::string(trim(line.substr(line.find("newmtl") + 6)))];
    } else if (w[0] == "Kd" && current != nullptr) {
      if (w.size() < 4) return invalid_data(where + "expected 'Kd r g b'");
      for (int c = 0; c < 3; ++c) {
        double v = 0.0;
        if (!parse_double(w[static_cast<std::size_t>(c) + 1], v) || !std::isfinite(v)) {
          return invalid_data(where + "Kd has a bad number '" + printable(w[static_cast<std::size_t>(c) + 1]) + "'");
        }
        current->kd[c] = srgb_to_linear(static_cast<float>(std::clamp(v, 0.0, 1.0)));
      }
    } else if (w[0] == "map_Kd" && current != nullptr) {
      if (w.size() < 2) return invalid_data(where + "map_Kd without a file name");
      current->texture = std::string(w.back());  // options (-s, -o, -bm …) come before the file name
    }
  }
  return ok_status();
}

struct Parsed {
  std::vector<float> positions;  // 3 per vertex
  std::vector<float> colors;     // 3 per vertex (sRGB as written) when every vertex has one
  std::vector<float> uvs;        // 2 per vt
  std::vector<std::int32_t> triangles;
  std::vector<Corner> corners;   // every face corner, for texture colours
  std::vector<Corner> triangle_corners;  // 3 per triangle, for the surface texture
  std::vector<std::string> mtllibs;
  std::vector<std::string> material_names;  // usemtl names, index = Corner::mat
  bool any_color = false;
  bool any_plain = false;
};

Status parse_obj(std::string_view text, const MeshReadOptions& options, Parsed* p) {
  const auto max = static_cast<std::uint64_t>(std::max<std::int64_t>(options.max_elements, 0));
  if (const std::size_t nul = text.find('\0'); nul != std::string_view::npos) {
    return invalid_data("binary data (a NUL byte at offset " + std::to_string(nul) + "), not an OBJ text file");
  }
  Lines lines(text);
  std::string_view line;
  std::vector<std::string_view> w;
  std::vector<Corner> face;
  std::vector<std::int32_t> sorted;
  std::vector<Vector3d> pts;
  std::vector<std::array<std::size_t, 3>> tris;
  std::map<std::string, std::int32_t> material_index;
  std::int32_t current_mat = -1;
  while (lines.next(&line)) {
    split_words(line, &w);
    if (w.empty()) continue;
    const std::string where = "line " + std::to_string(lines.number()) + ": ";
    const std::string_view key = w[0];
    if (key == "v") {
      const std::size_t nv = w.size() - 1;
      if (nv != 3 && nv != 4 && nv != 6) {
        return invalid_data(where + "expected 'v x y z [w]' or 'v x y z r g b', found " + std::to_string(nv) +
                            " numbers");
      }
      const std::size_t vertex = p->positions.size() / 3;
      if (vertex >= max) {
        return invalid_data(where + "more than " + std::to_string(max) + " vertices (MeshReadOptions::max_elements)");
      }
      double v[6] = {0, 0, 0, 0, 0, 0};
      for (std::size_t k = 0; k < nv; ++k) {
        if (!parse_double(w[k + 1], v[k])) {
          return invalid_data(where + "vertex " + std::to_string(vertex) + ": '" + printable(w[k + 1]) +
                              "' is not a number");
        }
      }
      for (int k = 0; k < 3; ++k) {
        const float f = to_float(v[k]);
        if (!std::isfinite(f)) {
          return invalid_data(where + "vertex " + std::to_string(vertex) + " has " +
                              (std::isnan(f) ? "a NaN" : "an infinite") + " coordinate");
        }
        p->positions.push_back(f);
      }
      if (nv == 6) {
        for (int k = 3; k < 6; ++k) {
          if (!std::isfinite(v[k])) {
            return invalid_data(where + "vertex " + std::to_string(vertex) + " has a non-finite colour");
          }
          p->colors.push_back(static_cast<float>(std::clamp(v[k], 0.0, 1.0)));
        }
        p->any_color = true;
      } else {
        p->any_plain = true;
      }
      if (p->any_color && p->any_plain) {
        return invalid_data(where + "vertex " + std::to_string(vertex) +
                            (nv == 6 ? " has a colour but earlier vertices have none"
                                     : " has no colour but earlier vertices have one"));
      }
    } else if (key == "vt") {
      if (w.size() < 2 || w.size() > 4) return invalid_data(where + "expected 'vt u [v [w]]'");
      if (p->uvs.size() / 2 >= max) return invalid_data(where + "more than " + std::to_string(max) + " texture coordinates");
      double uv[2] = {0, 0};
      for (std::size_t k = 1; k < w.size() && k <= 2; ++k) {
        if (!parse_double(w[k], uv[k - 1])) {
          return invalid_data(where + "texture coordinate '" + printable(w[k]) + "' is not a number");
        }
      }
      p->uvs.push_back(to_float(uv[0]));
      p->uvs.push_back(to_float(uv[1]));
    } else if (key == "f" || key == "fo") {
      const auto nverts = static_cast<std::int64_t>(p->positions.size() / 3);
      const auto nuv = static_cast<std::int64_t>(p->uvs.size() / 2);
      face.clear();
      for (std::size_t k = 1; k < w.size(); ++k) {
        const std::string_view tok = w[k];
        const std::size_t s1 = tok.find('/');
        const std::string_view vs = tok.substr(0, s1);
        std::string_view ts;
        if (s1 != std::string_view::npos) {
          const std::size_t s2 = tok.find('/', s1 + 1);
          ts = tok.substr(s1 + 1, s2 == std::string_view::npos ? std::string_view::npos : s2 - s1 - 1);
        }
        std::int64_t vi = 0;
        if (!parse_int(vs, vi)) return invalid_data(where + "face corner '" + printable(tok) + "' is not an index");
        const std::int64_t v = resolve_index(vi, nverts);
        if (v < 0) {
          return invalid_data(where + "face refers to vertex " + std::to_string(vi) + " but there are " +
                              std::to_string(nverts) + (vi == 0 ? " (OBJ indices start at 1)" : ""));
        }
        std::int64_t t = -1;
        if (!ts.empty()) {
          std::int64_t ti = 0;
          if (!parse_int(ts, ti)) {
            return invalid_data(where + "face corner '" + printable(tok) + "' has a bad texture index");
          }
          t = resolve_index(ti, nuv);
          if (t < 0) {
            return invalid_data(where + "face refers to texture coordinate " + std::to_string(ti) + " but there are " +
                                std::to_string(nuv));
          }
        }
        const Corner c{static_cast<std::int32_t>(v), static_cast<std::int32_t>(t), current_mat};
        if (!face.empty() && face.back().v == c.v) continue;  // consecutive repeats: a degenerate edge
        face.push_back(c);
      }
      while (face.size() > 1 && face.front().v == face.back().v) face.pop_back();
      if (face.size() < 3) {
        return invalid_data(where + "face has " + std::to_string(face.size()) +
                            " distinct vertices; a face needs at least 3 (not triangulable)");
      }
      sorted.resize(face.size());
      for (std::size_t a = 0; a < face.size(); ++a) sorted[a] = face[a].v;
      std::sort(sorted.begin(), sorted.end());  // O(k log k): a face may have any number of corners
      if (const auto rep = std::adjacent_find(sorted.begin(), sorted.end()); rep != sorted.end()) {
        return invalid_data(where + "face visits vertex " + std::to_string(*rep + 1) + " twice (not triangulable)");
      }
      pts.clear();
      for (const Corner& c : face) {
        const float* q = p->positions.data() + 3 * static_cast<std::size_t>(c.v);
        pts.emplace_back(q[0], q[1], q[2]);
      }
      tris.clear();
      triangulate(pts, &tris);
      if (p->triangles.size() / 3 + tris.size() > max) {
        return invalid_data(where + "more than " + std::to_string(max) + " triangles (MeshReadOptions::max_elements)");
      }
      for (const auto& t : tris) {
        for (std::size_t k = 0; k < 3; ++k) {
          p->triangles.push_back(face[t[k]].v);
          p->triangle_corners.push_back(face[t[k]]);
        }
      }
      p->corners.insert(p->corners.end(), face.begin(), face.end());
    } else if (key == "usemtl") {
      const std::string mname(trim(line.substr(line.find("usemtl") + 6)));
      const auto [it, inserted] = material_index.try_emplace(mname, static_cast<std::int32_t>(material_index.size()));
      if (inserted) p->material_names.push_back(mname);
      current_mat = it->second;
    } else if (key == "mtllib") {
      std::string_view rest = line.substr(line.find("mtllib") + 6);
      if (const std::size_t hash = rest.find('#'); hash != std::string_view::npos) rest = rest.substr(0, hash);
      if (!trim(rest).empty()) p->mtllibs.emplace_back(trim(rest));
    }
    // vn, vp, l, p, o, g, s, curves and anything else: not part of a triangle mesh's geometry.
  }
  return ok_status();
}

/// Colours from the materials' textures, or their Kd where a vertex has no texture sample (both linear),
/// and the surface texture: every triangle whose material has a texture that could be read and whose
/// three corners have texture coordinates gets that image and their (u, 1 − v). Leaves `colors` empty
/// when no .mtl could be opened or no face uses a material it defines, and `texture` null when no
/// triangle is textured.
Status texture_colors(const Parsed& p, const std::string& name, const OpenRelatedFile& open, Eigen::Index n,
                      Matrix3Xf* colors, std::shared_ptr<const mesh::SurfaceTexture>* texture) {
  std::map<std::string, Material> materials;
  bool loaded = false;
  for (const std::string& lib : p.mtllibs) {
    std::vector<std::string> candidates = {lib};
    if (lib.find(' ') != std::string::npos) {  // several files on one mtllib line, or a name with spaces
      std::vector<std::string_view> words;
      split_words(lib, &words);
      for (const auto& wd : words) candidates.emplace_back(wd);
    }
    for (const std::string& c : candidates) {
      auto bytes = open(c);
      if (!bytes.ok()) continue;  // a missing .mtl only loses the colours (documented)
      const std::string_view text(reinterpret_cast<const char*>(bytes->data()), bytes->size());
      RMORPH_RETURN_IF_ERROR(parse_mtl(text, printable(c), &materials));
      loaded = true;
      if (c == lib) break;
    }
  }
  if (!loaded) return ok_status();
  std::vector<const Material*> by_index(p.material_names.size(), nullptr);
  std::map<std::string, std::shared_ptr<const mesh::TextureImage>> textures;  // null: could not be opened
  for (std::size_t i = 0; i < p.material_names.size(); ++i) {
    const auto it = materials.find(p.material_names[i]);
    if (it == materials.end()) continue;
    by_index[i] = &it->second;
    const std::string& tex = it->second.texture;
    if (tex.empty() || textures.count(tex) != 0) continue;
    auto bytes = open(tex);
    if (!bytes.ok()) {
      textures[tex] = nullptr;  // missing texture: Kd colours the faces
      continue;
    }
    RMORPH_ASSIGN_OR_RETURN(auto image, image_detail::decode_image(*bytes, name + ": texture " + printable(tex)));
    textures[tex] = std::make_shared<const mesh::TextureImage>(std::move(image));
  }
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(3, n);
  Eigen::VectorXd count = Eigen::VectorXd::Zero(n);
  Matrix3Xf flat = Matrix3Xf::Ones(3, n);  // Kd of some face, for vertices with no texture sample
  bool any = false;
  for (const Corner& c : p.corners) {
    if (c.mat < 0) continue;
    const Material* m = by_index[static_cast<std::size_t>(c.mat)];
    if (m == nullptr) continue;
    any = true;
    flat.col(c.v) = m->kd;
    if (m->texture.empty() || c.vt < 0) continue;
    const auto& img = textures[m->texture];
    if (!img) continue;
    const float u = p.uvs[2 * static_cast<std::size_t>(c.vt)];
    const float v = p.uvs[2 * static_cast<std::size_t>(c.vt) + 1];
    const Vector3f s = mesh::sample_bilinear(*img, u, 1.0f - v);  // OBJ's v grows upwards
    sum.col(c.v) += s.cast<double>();
    count[c.v] += 1.0;
  }
  if (!any) return ok_status();
  *colors = flat;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (count[i] > 0) colors->col(i) = (sum.col(i) / count[i]).cast<float>();
  }

  // The surface texture, images numbered in the order the triangles first use them.
  const auto nt = static_cast<Eigen::Index>(p.triangle_corners.size() / 3);
  auto tex = std::make_shared<mesh::SurfaceTexture>();
  tex->uv = Matrix2Xf::Zero(2, 3 * nt);
  tex->image = Eigen::VectorXi::Constant(nt, -1);
  std::map<const mesh::TextureImage*, int> image_index;
  bool textured = false;
  for (Eigen::Index t = 0; t < nt; ++t) {
    const Corner* c = p.triangle_corners.data() + 3 * t;
    if (c[0].mat < 0) continue;  // a face's corners share its material
    const Material* m = by_index[static_cast<std::size_t>(c[0].mat)];
    if (m == nullptr || m->texture.empty() || c[0].vt < 0 || c[1].vt < 0 || c[2].vt < 0) continue;
    const auto& img = textures[m->texture];
    if (!img) continue;
    const auto [it, inserted] = image_index.try_emplace(img.get(), static_cast<int>(tex->images.size()));
    if (inserted) tex->images.push_back(img);
    tex->image[t] = it->second;
    for (int k = 0; k < 3; ++k) {
      const auto vt = static_cast<std::size_t>(c[k].vt);
      tex->uv.col(3 * t + k) = Eigen::Vector2f(p.uvs[2 * vt], 1.0f - p.uvs[2 * vt + 1]);
    }
    textured = true;
  }
  if (textured) *texture = std::move(tex);
  return ok_status();
}

}  // namespace

StatusOr<mesh::Mesh> read_obj_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                    const MeshReadOptions& options) {
  if (bytes.empty()) return invalid_data(name + ": empty file");
  const std::string_view text(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  Parsed p;
  const Status parsed = parse_obj(text, options, &p);
  if (!parsed.ok()) return parsed.with_context(name);
  const auto n = static_cast<Eigen::Index>(p.positions.size() / 3);
  if (n == 0) return invalid_data(name + ": no vertices (not an OBJ mesh, or an empty one)");
  if (p.triangles.empty() && !options.validate.allow_empty_triangles) {
    return invalid_data(name + ": no faces (" + std::to_string(n) + " vertices but no 'f' line)");
  }
  mesh::Mesh m;
  m.positions = Eigen::Map<const Matrix3Xf>(p.positions.data(), 3, n);
  m.triangles = Eigen::Map<const Matrix3Xi>(p.triangles.data(), 3, static_cast<Eigen::Index>(p.triangles.size() / 3));
  if (p.any_color) {
    m.colors.resize(3, n);
    for (Eigen::Index i = 0; i < 3 * n; ++i) m.colors.data()[i] = srgb_to_linear(p.colors[static_cast<std::size_t>(i)]);
  } else if (options.open_related && !p.mtllibs.empty()) {
    const Status s = texture_colors(p, name, options.open_related, n, &m.colors, &m.texture);
    if (!s.ok()) return s;
  }
  const Status valid = mesh::validate(m, options.validate);
  if (!valid.ok()) return valid.with_context(name);
  return m;
}

StatusOr<mesh::Mesh> read_obj(const std::string& path, const MeshReadOptions& options) {
  RMORPH_ASSIGN_OR_RETURN(const auto bytes, read_file(path));
  if (options.open_related) return read_obj_bytes(bytes, file_name(path), options);
  MeshReadOptions with_files = options;
  const std::size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? std::string() : path.substr(0, slash + 1);
  with_files.open_related = [dir](const std::string& related) { return read_file(dir + related, 1ULL << 30); };
  return read_obj_bytes(bytes, file_name(path), with_files);
}

namespace {

/// The `v` lines of every vertex (a non-finite position written as the first observed vertex's, so the
/// file stays readable), with the vertex colours as sRGB when `colors`.
void append_vertex_lines(std::string& out, const mesh::Mesh& mesh, bool colors) {
  const Eigen::Index n = mesh.num_vertices();
  Vector3f fill = Vector3f::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    if (mesh.is_valid(i) && mesh.positions.col(i).allFinite()) {
      fill = mesh.positions.col(i);
      break;
    }
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    const bool finite = mesh.positions.col(i).allFinite();
    out += "v";
    for (int c = 0; c < 3; ++c) {
      out += ' ';
      text_detail::append_float(out, finite ? mesh.positions(c, i) : fill[c]);
    }
    if (colors) {
      for (int c = 0; c < 3; ++c) {
        const float lin = mesh.colors(c, i);
        out += ' ';
        text_detail::append_float(out, std::isfinite(lin) ? std::clamp(linear_to_srgb(lin), 0.0f, 1.0f) : 0.0f);
      }
    }
    out += '\n';
  }
}

}  // namespace

StatusOr<std::string> write_obj_text(const mesh::Mesh& mesh) {
  RMORPH_RETURN_IF_ERROR(mesh::validate(mesh));
  const Eigen::Index n = mesh.num_vertices();
  std::string out;
  out.reserve(static_cast<std::size_t>(n) * (mesh.has_colors() ? 72 : 40) +
              static_cast<std::size_t>(mesh.num_triangles()) * 24 + 64);
  out += "# rmorph OBJ: ";
  out += std::to_string(n) + " vertices, " + std::to_string(mesh.num_triangles()) + " triangles";
  out += mesh.has_colors() ? "; vertex colours are sRGB 0..1\n" : "\n";
  append_vertex_lines(out, mesh, mesh.has_colors());
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    const auto a = mesh.triangles(0, t);
    const auto b = mesh.triangles(1, t);
    const auto c = mesh.triangles(2, t);
    if (!mesh.is_valid(a) || !mesh.is_valid(b) || !mesh.is_valid(c)) continue;
    out += "f " + std::to_string(a + 1) + ' ' + std::to_string(b + 1) + ' ' + std::to_string(c + 1) + '\n';
  }
  return out;
}

Status write_obj(const std::string& path, const mesh::Mesh& mesh) {
  if (mesh.has_texture()) {
    const std::size_t slash = path.find_last_of('/');
    const std::string dir = slash == std::string::npos ? std::string() : path.substr(0, slash + 1);
    std::string stem = file_name(path);
    if (const std::size_t dot = stem.find_last_of('.'); dot != std::string::npos && dot > 0) stem.resize(dot);
    auto files = textured_obj_files(mesh, stem);
    if (!files.ok()) return files.status().with_context(file_name(path));
    for (const NamedFile& f : *files) {
      const std::string target = f.name == stem + ".obj" ? path : dir + f.name;
      RMORPH_RETURN_IF_ERROR(write_file_atomic(target, std::span<const std::uint8_t>(f.bytes.data(), f.bytes.size())));
    }
    return ok_status();
  }
  auto text = write_obj_text(mesh);
  if (!text.ok()) return text.status().with_context(file_name(path));
  return write_file_atomic(path, *text);
}

StatusOr<std::vector<NamedFile>> textured_obj_files(const mesh::Mesh& mesh, const std::string& stem) {
  RMORPH_RETURN_IF_ERROR(mesh::validate(mesh));
  if (!mesh.has_texture()) return invalid_argument("textured OBJ: the mesh has no texture");
  const mesh::SurfaceTexture& tex = *mesh.texture;
  std::vector<NamedFile> files;
  std::string mtl = "# rmorph MTL: " + std::to_string(tex.images.size()) + " texture images\n";
  for (std::size_t k = 0; k < tex.images.size(); ++k) {
    const std::string png = stem + "_" + std::to_string(k) + ".png";
    RMORPH_ASSIGN_OR_RETURN(std::vector<std::uint8_t> bytes, image_detail::encode_png(*tex.images[k]));
    files.push_back({png, std::move(bytes)});
    mtl += "newmtl texture_" + std::to_string(k) + "\nKd 1 1 1\nmap_Kd " + png + "\n";
  }
  mtl += "newmtl untextured\nKd 1 1 1\n";
  files.push_back({stem + ".mtl", std::vector<std::uint8_t>(mtl.begin(), mtl.end())});

  std::string out = "# rmorph OBJ: " + std::to_string(mesh.num_vertices()) + " vertices, " +
                    std::to_string(mesh.num_triangles()) + " triangles, textured (" + stem + ".mtl)\nmtllib " + stem +
                    ".mtl\n";
  append_vertex_lines(out, mesh, false);  // no vertex colours: a reader would take them over the texture
  // One vt per distinct (vertex, texture coordinate): a vertex on a seam of the texture gets several.
  std::map<std::tuple<std::int32_t, float, float>, std::int64_t> vt_of;
  std::vector<std::int64_t> corner_vt(static_cast<std::size_t>(3 * mesh.num_triangles()), 0);
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    if (tex.image[t] < 0) continue;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector2f uv = tex.uv.col(3 * t + k);
      if (!uv.allFinite()) uv.setZero();  // (a NaN key would break the map's ordering)
      const auto key = std::make_tuple(mesh.triangles(k, t), uv.x(), uv.y());
      auto [it, inserted] = vt_of.try_emplace(key, static_cast<std::int64_t>(vt_of.size()) + 1);
      if (inserted) {
        out += "vt ";
        text_detail::append_float(out, uv.x());
        out += ' ';
        text_detail::append_float(out, 1.0f - uv.y());
        out += '\n';
      }
      corner_vt[static_cast<std::size_t>(3 * t + k)] = it->second;
    }
  }
  for (int image = -1; image < static_cast<int>(tex.images.size()); ++image) {
    bool any = false;
    for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
      if (tex.image[t] != image) continue;
      const auto c = mesh.triangles.col(t);
      if (!mesh.is_valid(c[0]) || !mesh.is_valid(c[1]) || !mesh.is_valid(c[2])) continue;
      if (!any) out += image < 0 ? std::string("usemtl untextured\n") : "usemtl texture_" + std::to_string(image) + "\n";
      any = true;
      out += "f";
      for (int k = 0; k < 3; ++k) {
        out += ' ' + std::to_string(c[k] + 1);
        if (image >= 0) out += '/' + std::to_string(corner_vt[static_cast<std::size_t>(3 * t + k)]);
      }
      out += '\n';
    }
  }
  files.push_back({stem + ".obj", std::vector<std::uint8_t>(out.begin(), out.end())});
  return files;
}

}  // namespace rmorph::io
