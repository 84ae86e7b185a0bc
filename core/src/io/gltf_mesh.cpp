// glTF 2.0 as a scan format (Khronos glTF 2.0 specification: §3.5 scenes and node transforms, §3.7.2
// primitives and their modes, §3.9.2 base colour, §3.11 normalised integers; KHR_draco_mesh_compression
// through tinygltf and Draco natively). The file is checked and loaded by the code the model reader uses
// (gltf_common.hpp); this file walks the default scene and merges its triangle primitives into one mesh.
#include "rmorph/io/gltf.hpp"

#include <array>
#include <cctype>
#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "gltf_common.hpp"
#include "image_decode.hpp"
#include "rmorph/io/file.hpp"

namespace rmorph::io {

namespace {

using namespace gltf_detail;  // NOLINT(google-build-using-namespace)

constexpr int kModeTriangles = 4;
constexpr int kModeStrip = 5;
constexpr int kModeFan = 6;

/// Decoded images by glTF image index; a failure is kept and reported only if a material uses the image.
/// Only images that some material uses as its base colour texture are decoded, and at most
/// 2·kMaxTexturePixels pixels in all (a small file of compressed images must not claim gigabytes).
struct ImageStore {
  std::vector<bool> wanted;  ///< by image index
  std::int64_t pixels_left = 2 * image_detail::kMaxTexturePixels;
  std::map<int, std::shared_ptr<const mesh::TextureImage>> images;
  std::map<int, std::string> errors;
};

/// The images used as base colour textures, from the JSON (before tinygltf decodes anything).
std::vector<bool> base_color_images(const json& doc) {
  const json& images = array_or_empty(doc, "images");
  const json& textures = array_or_empty(doc, "textures");
  std::vector<bool> wanted(images.size(), false);
  for (const json& mat : array_or_empty(doc, "materials")) {
    const json* pbr = member(mat, "pbrMetallicRoughness");
    const json* tex = pbr != nullptr ? member(*pbr, "baseColorTexture") : nullptr;
    const auto t = tex != nullptr ? as_int(member(*tex, "index")) : std::nullopt;
    if (!t || *t < 0 || static_cast<std::uint64_t>(*t) >= textures.size()) continue;
    const auto src = as_int(member(textures[static_cast<std::size_t>(*t)], "source"));
    if (src && *src >= 0 && static_cast<std::uint64_t>(*src) < wanted.size()) wanted[static_cast<std::size_t>(*src)] = true;
  }
  return wanted;
}

/// Decodes image `index` into the store (its pixels, or the reason it has none).
void store_image(ImageStore* store, int index, std::span<const std::uint8_t> bytes, const std::string& what) {
  if (store->pixels_left <= 0) {
    store->errors[index] = what + ": the textures together exceed " +
                           num(std::int64_t{2 * image_detail::kMaxTexturePixels}) + " pixels";
    return;
  }
  auto image = image_detail::decode_image(bytes, what);
  if (image.ok()) {
    store->pixels_left -= static_cast<std::int64_t>(image->width) * image->height;
    store->images[index] = std::make_shared<const mesh::TextureImage>(std::move(image).value());
  } else {
    store->errors[index] = image.status().message();
  }
}

bool decode_into_store(tinygltf::Image*, const int index, std::string*, std::string*, int, int,
                       const unsigned char* bytes, int size, void* user) {
  auto* store = static_cast<ImageStore*>(user);
  if (index < 0 || static_cast<std::size_t>(index) >= store->wanted.size() || !store->wanted[static_cast<std::size_t>(index)]) {
    return true;  // not a base colour texture: left undecoded
  }
  store_image(store, index, std::span<const std::uint8_t>(bytes, static_cast<std::size_t>(std::max(size, 0))),
              "image " + num(index));
  return true;  // tinygltf keeps going; the pixels live in the store
}

// ------------------------------------------------------------------------------------------------
// Files beside the glTF: external buffers and images (glTF 2.0 §3.6.1.1 and §3.8.4.1: a URI is a data
// URI or a relative reference, RFC 3986, percent-encoded)

/// `s` with control characters shown as '?', for a message.
std::string printable_name(std::string s) {
  for (char& c : s) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  }
  return s;
}

/// The file a relative URI names, as a path below the glTF's folder ("textures/a b.jpg"): percent-
/// decoded, a backslash taken as '/' (some exporters write Windows paths), "." and empty segments dropped,
/// ".." resolved. Errors (kUnsupported): an absolute URI (a scheme, "http:", "file:", "C:") or an
/// absolute path; (kInvalidData) bad percent-encoding, a NUL, a ".." leaving the folder, no file name.
StatusOr<std::string> related_path(const std::string& uri, const std::string& what) {
  const std::string shown = describe(json(uri));
  std::size_t k = 0;
  if (!uri.empty() && std::isalpha(static_cast<unsigned char>(uri[0])) != 0) {
    while (k < uri.size() && (std::isalnum(static_cast<unsigned char>(uri[k])) != 0 || uri[k] == '+' ||
                              uri[k] == '-' || uri[k] == '.')) {
      ++k;
    }
    if (k < uri.size() && uri[k] == ':') {
      return unsupported(what + " refers to " + shown +
                         ", an absolute URI; rmorph opens only files beside the glTF (relative URIs)");
    }
  }
  if (!uri.empty() && (uri[0] == '/' || uri[0] == '\\')) {
    return unsupported(what + " refers to " + shown +
                       ", an absolute path; rmorph opens only files beside the glTF (relative URIs)");
  }
  std::string decoded;
  for (std::size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] != '%') {
      decoded += uri[i];
      continue;
    }
    const auto hex = [](char c) { return std::isxdigit(static_cast<unsigned char>(c)) != 0; };
    if (i + 2 >= uri.size() || !hex(uri[i + 1]) || !hex(uri[i + 2])) {
      return invalid_data(what + " refers to " + shown + ", which is not a valid URI (a '%' not followed by two hex digits)");
    }
    decoded += static_cast<char>(std::stoi(uri.substr(i + 1, 2), nullptr, 16));
    i += 2;
  }
  if (decoded.find('\0') != std::string::npos) return invalid_data(what + " refers to " + shown + ", a name with a NUL byte");
  std::vector<std::string> parts;
  std::string part;
  const auto flush = [&]() -> bool {
    if (part == "..") {
      if (parts.empty()) return false;
      parts.pop_back();
    } else if (!part.empty() && part != ".") {
      parts.push_back(part);
    }
    part.clear();
    return true;
  };
  for (const char c : decoded) {
    if (c == '/' || c == '\\') {
      if (!flush()) break;
    } else {
      part += c;
    }
  }
  if (!flush() || parts.empty() || decoded.back() == '/' || decoded.back() == '\\') {
    const bool escapes = decoded.find("..") != std::string::npos;
    return invalid_data(what + " refers to " + shown +
                        (escapes ? ", which is outside the glTF's folder; rmorph opens only files in it or below it"
                                 : ", which names no file"));
  }
  std::string path;
  for (const std::string& p : parts) path += (path.empty() ? "" : "/") + p;
  return path;
}

/// The bytes of the file `uri` names, through MeshReadOptions::open_related. `what`: "buffer 0",
/// "image 1". Errors: kUnsupported when there is no open_related (bytes with nothing beside them);
/// kNotFound "<what> refers to <file>, which was not found beside it"; the open's own error otherwise.
StatusOr<std::vector<std::uint8_t>> open_related_uri(const MeshReadOptions& options, const std::string& uri,
                                                     const std::string& what) {
  if (!options.open_related) {
    return unsupported(what + " refers to the external file " + describe(json(uri)) +
                       ", and no files beside the glTF were given (open the glTF from its folder, or give the "
                       "files it refers to with it)");
  }
  RMORPH_ASSIGN_OR_RETURN(const std::string path, related_path(uri, what));
  auto bytes = options.open_related(path);
  if (bytes.ok()) return bytes;
  if (bytes.status().code() == StatusCode::kNotFound) {
    return not_found(what + " refers to " + printable_name(path) + ", which was not found beside it");
  }
  return Status(bytes.status().code(),
                what + " refers to " + printable_name(path) + ", which could not be read (" + bytes.status().message() + ")");
}

/// The external buffers' bytes by buffer index (empty for the others), each cut to its byteLength.
/// Errors: open_related_uri's, "buffer i: F has N bytes, fewer than its byteLength of L".
StatusOr<std::vector<std::vector<std::uint8_t>>> open_external_buffers(const json& doc,
                                                                       const MeshReadOptions& options) {
  const json& buffers = array_or_empty(doc, "buffers");
  std::vector<std::vector<std::uint8_t>> out(buffers.size());
  for (std::size_t i = 0; i < buffers.size(); ++i) {
    const json* uri = member(buffers[i], "uri");
    const auto len = as_int(member(buffers[i], "byteLength"));
    if (!is_external_uri(uri) || !len || *len < 1) continue;  // a bad byteLength: precheck_structure says so
    const std::string what = "buffer " + num(std::uint64_t{i});
    const std::string& u = uri->get_ref<const std::string&>();
    RMORPH_ASSIGN_OR_RETURN(out[i], open_related_uri(options, u, what));
    if (out[i].size() < static_cast<std::uint64_t>(*len)) {
      const auto path = related_path(u, what);
      return invalid_data(what + ": " + printable_name(path.ok() ? *path : u) + " has " +
                          num(std::uint64_t{out[i].size()}) + " bytes, fewer than the buffer's byteLength of " +
                          num(*len));
    }
    out[i].resize(static_cast<std::size_t>(*len));
  }
  return out;
}

/// Decodes the base colour images that name files beside the glTF into the store (tinygltf, built with
/// TINYGLTF_NO_EXTERNAL_IMAGE, keeps their URI only). A file that cannot be opened or decoded is an
/// error of the primitives that use it.
void open_external_images(const json& doc, const MeshReadOptions& options, ImageStore* store) {
  const json& images = array_or_empty(doc, "images");
  for (std::size_t i = 0; i < images.size() && i < store->wanted.size(); ++i) {
    const json* uri = member(images[i], "uri");
    if (!store->wanted[i] || !is_external_uri(uri) || member(images[i], "bufferView") != nullptr) continue;
    const int index = static_cast<int>(i);
    const std::string what = "image " + num(index);
    auto bytes = open_related_uri(options, uri->get<std::string>(), what);
    if (!bytes.ok()) {
      store->errors[index] = bytes.status().message();
      continue;
    }
    const auto path = related_path(uri->get<std::string>(), what);
    store_image(store, index, *bytes, what + " (" + printable_name(path.ok() ? *path : std::string("?")) + ")");
  }
}

/// The node's local transform (glTF 2.0 §3.5.3: matrix, or T·R·S), column-major.
StatusOr<Eigen::Matrix4d> local_transform(const tinygltf::Node& node, int index) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (node.matrix.size() == 16) {
    for (int i = 0; i < 16; ++i) m(i % 4, i / 4) = node.matrix[static_cast<std::size_t>(i)];
  } else {
    Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
    Eigen::Matrix4d r = Eigen::Matrix4d::Identity();
    Eigen::Matrix4d s = Eigen::Matrix4d::Identity();
    if (node.translation.size() == 3) {
      for (int i = 0; i < 3; ++i) t(i, 3) = node.translation[static_cast<std::size_t>(i)];
    }
    if (node.rotation.size() == 4) {
      Eigen::Quaterniond q(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);  // w x y z
      if (!(q.norm() > 0.0) || !std::isfinite(q.norm())) {
        return invalid_data("node " + num(index) + " has a zero or non-finite rotation quaternion");
      }
      r.topLeftCorner<3, 3>() = q.normalized().toRotationMatrix();
    }
    if (node.scale.size() == 3) {
      for (int i = 0; i < 3; ++i) s(i, i) = node.scale[static_cast<std::size_t>(i)];
    }
    m = t * r * s;
  }
  if (!m.allFinite()) return invalid_data("node " + num(index) + " has a non-finite transform");
  return m;
}

struct Builder {
  std::vector<float> positions;
  std::vector<float> colors;
  std::vector<std::int32_t> triangles;
  bool any_color = false;
  std::uint64_t max_elements = 0;
  // The surface texture: per triangle its image (−1 none) and corners' (u, v); the images by (glTF image,
  // baseColorFactor), each such pair one TextureImage sharing the decoded texels.
  std::vector<std::int32_t> triangle_image;
  std::vector<float> corner_uv;
  std::vector<std::shared_ptr<const mesh::TextureImage>> images;
  std::map<std::pair<const mesh::TextureImage*, std::array<float, 3>>, int> image_index;
};

/// Reads the index list of a primitive, or 0..n−1 when it has none.
Status read_indices(const tinygltf::Model& g, const AccessorReader& reader, const tinygltf::Primitive& prim,
                    std::size_t n, const std::string& where, std::vector<std::uint32_t>* out) {
  out->clear();
  if (prim.indices < 0) {
    out->resize(n);
    for (std::size_t i = 0; i < n; ++i) (*out)[i] = static_cast<std::uint32_t>(i);
    return ok_status();
  }
  const std::string what = where + ": indices";
  RMORPH_RETURN_IF_ERROR(reader.check_fits(prim.indices, what));
  const tinygltf::Accessor& a = g.accessors[static_cast<std::size_t>(prim.indices)];
  const std::string name = what + " (accessor " + num(prim.indices) + ")";
  if (a.type != TINYGLTF_TYPE_SCALAR) return invalid_data(name + " are " + type_name(a.type) + ", expected SCALAR");
  if (a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
      a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
      a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
    return invalid_data(name + " have component type " + num(a.componentType) + ", expected an unsigned integer type");
  }
  if (a.bufferView < 0 || a.sparse.isSparse) return invalid_data(name + " have no data of their own (no bufferView, or sparse)");
  RMORPH_ASSIGN_OR_RETURN(const auto bytes, reader.view_bytes(a.bufferView, name));
  const auto csize = static_cast<std::size_t>(component_size(a.componentType));
  const std::size_t declared = g.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride;
  const std::size_t stride = declared == 0 ? csize : declared;
  if (stride < csize) return invalid_data(name + ": byteStride is smaller than an index");
  const std::size_t count = a.count;
  if (count > 0 && (a.byteOffset > bytes.size() || bytes.size() - a.byteOffset < csize ||
                    (count - 1) > (bytes.size() - a.byteOffset - csize) / stride)) {
    return invalid_data(name + " run past the end of their bufferView");
  }
  out->resize(count);
  const std::uint8_t* base = bytes.data() + a.byteOffset;
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint32_t v = index_value(base + i * stride, a.componentType);
    if (v >= n) {
      return invalid_data(name + ": index " + num(std::uint64_t{i}) + " refers to vertex " + num(std::uint64_t{v}) +
                          " but the primitive has " + num(std::uint64_t{n}) + " vertices");
    }
    (*out)[i] = v;
  }
  return ok_status();
}

/// The base colour texture's decoded image and its TEXCOORD set, or null.
StatusOr<std::shared_ptr<const mesh::TextureImage>> base_color_image(const tinygltf::Model& g, const ImageStore& store,
                                                                     const tinygltf::Material& mat,
                                                                     const std::string& where, int* texcoord) {
  const int tex = mat.pbrMetallicRoughness.baseColorTexture.index;
  if (tex < 0) return std::shared_ptr<const mesh::TextureImage>();
  if (static_cast<std::size_t>(tex) >= g.textures.size()) {
    return invalid_data(where + ": the base colour texture " + num(tex) + " does not exist");
  }
  const int source = g.textures[static_cast<std::size_t>(tex)].source;
  if (source < 0 || static_cast<std::size_t>(source) >= g.images.size()) {
    return invalid_data(where + ": texture " + num(tex) + " has no image");
  }
  if (const auto e = store.errors.find(source); e != store.errors.end()) return invalid_data(where + ": " + e->second);
  const auto it = store.images.find(source);
  if (it == store.images.end()) {
    return invalid_data(where + ": image " + num(source) + " of the base colour texture has no data");
  }
  *texcoord = mat.pbrMetallicRoughness.baseColorTexture.texCoord;
  return it->second;
}

Status add_primitive(const tinygltf::Model& g, const AccessorReader& reader, const ImageStore& store,
                     const tinygltf::Primitive& prim, const Eigen::Matrix4d& transform, const std::string& where,
                     Builder* b) {
  const int mode = prim.mode < 0 ? kModeTriangles : prim.mode;
  if (mode != kModeTriangles && mode != kModeStrip && mode != kModeFan) return ok_status();  // points, lines
  const int pos = attribute(prim.attributes, "POSITION");
  if (pos < 0) return invalid_data(where + " has no POSITION attribute");
  RMORPH_RETURN_IF_ERROR(reader.check_fits(pos, where + ": POSITION"));
  const tinygltf::Accessor& pa = g.accessors[static_cast<std::size_t>(pos)];
  if (pa.bufferView < 0 && !pa.sparse.isSparse) {
    return invalid_data(where + ": POSITION (accessor " + num(pos) + ") has no data (no bufferView)");
  }
  const std::size_t n = pa.count;
  const std::size_t first = b->positions.size() / 3;
  if (n > b->max_elements || first + n > b->max_elements) {
    return invalid_data(where + ": more than " + num(b->max_elements) + " vertices in all (MeshReadOptions::max_elements)");
  }
  if (n == 0) return ok_status();
  const auto count = static_cast<Eigen::Index>(n);
  std::vector<float> local(3 * n);
  RMORPH_RETURN_IF_ERROR(reader.read_vec3(pos, count, false, local.data(), where + ": POSITION"));

  // Colour: COLOR_0 × base colour texture × baseColorFactor.
  Vector3f factor = Vector3f::Ones();
  std::shared_ptr<const mesh::TextureImage> image;
  int texcoord = 0;
  if (prim.material >= 0) {
    if (static_cast<std::size_t>(prim.material) >= g.materials.size()) {
      return invalid_data(where + ": material " + num(prim.material) + " does not exist");
    }
    const tinygltf::Material& mat = g.materials[static_cast<std::size_t>(prim.material)];
    const auto& f = mat.pbrMetallicRoughness.baseColorFactor;
    if (f.size() >= 3) {
      for (int c = 0; c < 3; ++c) factor[c] = static_cast<float>(f[static_cast<std::size_t>(c)]);
      if (!factor.allFinite()) return invalid_data(where + ": material " + num(prim.material) + " has a non-finite baseColorFactor");
    }
    RMORPH_ASSIGN_OR_RETURN(image, base_color_image(g, store, mat, where, &texcoord));
  }
  std::vector<float> color(3 * n, 1.0f);
  bool has_color = factor != Vector3f::Ones();
  const int col = attribute(prim.attributes, "COLOR_0");
  if (col >= 0) {
    RMORPH_RETURN_IF_ERROR(reader.check_fits(col, where + ": COLOR_0"));
    RMORPH_RETURN_IF_ERROR(reader.read_vec3(col, count, true, color.data(), where + ": COLOR_0"));
    has_color = true;
  }
  std::vector<float> uv;  // 2 per vertex when the primitive is textured
  if (image != nullptr) {
    const std::string tc_name = "TEXCOORD_" + std::to_string(texcoord);
    const int tc = attribute(prim.attributes, tc_name.c_str());
    if (tc >= 0) {
      RMORPH_RETURN_IF_ERROR(reader.check_fits(tc, where + ": " + tc_name));
      uv.resize(2 * n);
      RMORPH_RETURN_IF_ERROR(reader.read_vec2(tc, count, uv.data(), where + ": " + tc_name));
      for (std::size_t i = 0; i < n; ++i) {
        const Vector3f s = mesh::sample_bilinear(*image, uv[2 * i], uv[2 * i + 1]);
        for (int c = 0; c < 3; ++c) color[3 * i + static_cast<std::size_t>(c)] *= s[c];
      }
      has_color = true;
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) color[3 * i + static_cast<std::size_t>(c)] *= factor[c];
  }

  std::vector<std::uint32_t> idx;
  RMORPH_RETURN_IF_ERROR(read_indices(g, reader, prim, n, where, &idx));
  const bool flip = transform.topLeftCorner<3, 3>().determinant() < 0.0;
  std::vector<std::int32_t> tris;
  const auto push = [&](std::uint32_t a, std::uint32_t c1, std::uint32_t c2, bool drop_degenerate) {
    if (drop_degenerate && (a == c1 || c1 == c2 || a == c2)) return;
    if (flip) std::swap(c1, c2);
    tris.insert(tris.end(), {static_cast<std::int32_t>(first + a), static_cast<std::int32_t>(first + c1),
                             static_cast<std::int32_t>(first + c2)});
  };
  if (mode == kModeTriangles) {
    if (idx.size() % 3 != 0) {
      return invalid_data(where + ": " + num(std::uint64_t{idx.size()}) + " indices is not a multiple of 3");
    }
    for (std::size_t t = 0; t + 2 < idx.size(); t += 3) push(idx[t], idx[t + 1], idx[t + 2], false);
  } else if (mode == kModeStrip) {
    for (std::size_t t = 0; t + 2 < idx.size(); ++t) {
      if (t % 2 == 0) push(idx[t], idx[t + 1], idx[t + 2], true);
      else push(idx[t + 1], idx[t], idx[t + 2], true);
    }
  } else {
    for (std::size_t t = 1; t + 1 < idx.size(); ++t) push(idx[0], idx[t], idx[t + 1], true);
  }
  if ((b->triangles.size() + tris.size()) / 3 > b->max_elements) {
    return invalid_data(where + ": more than " + num(b->max_elements) + " triangles in all (MeshReadOptions::max_elements)");
  }
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector4d p(local[3 * i], local[3 * i + 1], local[3 * i + 2], 1.0);
    const Eigen::Vector4d q = transform * p;
    for (int c = 0; c < 3; ++c) {
      const double v = q[c];
      if (!std::isfinite(v) || std::abs(v) > static_cast<double>(std::numeric_limits<float>::max())) {
        return invalid_data(where + ": vertex " + num(std::uint64_t{i}) + " is not finite once transformed");
      }
      b->positions.push_back(static_cast<float>(v));
    }
  }
  if (has_color && !b->any_color) {
    b->colors.assign(b->positions.size() - 3 * n, 1.0f);  // earlier primitives: white
    b->any_color = true;
  }
  if (b->any_color) {
    if (!has_color) color.assign(3 * n, 1.0f);
    b->colors.insert(b->colors.end(), color.begin(), color.end());
  }
  b->triangles.insert(b->triangles.end(), tris.begin(), tris.end());
  // The surface texture: the image times baseColorFactor (COLOR_0 under a texture is not carried there).
  int image_id = -1;
  if (!uv.empty()) {
    const auto key = std::make_pair(image.get(), std::array<float, 3>{factor[0], factor[1], factor[2]});
    const auto [it, inserted] = b->image_index.try_emplace(key, static_cast<int>(b->images.size()));
    if (inserted && factor == image->factor) {
      b->images.push_back(image);  // the decoded image itself
    } else if (inserted) {
      auto im = std::make_shared<mesh::TextureImage>(*image);  // (texels copied once per other factor)
      im->factor = factor;
      b->images.push_back(std::move(im));
    }
    image_id = it->second;
  }
  for (std::size_t t = 0; t < tris.size(); t += 3) {
    b->triangle_image.push_back(image_id);
    for (std::size_t k = 0; k < 3; ++k) {
      const std::size_t v = static_cast<std::size_t>(tris[t + k]) - first;
      b->corner_uv.push_back(image_id >= 0 ? uv[2 * v] : 0.0f);
      b->corner_uv.push_back(image_id >= 0 ? uv[2 * v + 1] : 0.0f);
    }
  }
  return ok_status();
}

StatusOr<mesh::Mesh> extract_mesh(const tinygltf::Model& g, const ImageStore& store, const MeshReadOptions& options) {
  AccessorReader reader(g);
  Builder b;
  b.max_elements = static_cast<std::uint64_t>(std::max<std::int64_t>(options.max_elements, 0));
  const auto add_mesh = [&](int mesh_index, const Eigen::Matrix4d& transform) -> Status {
    if (mesh_index < 0) return ok_status();
    if (static_cast<std::size_t>(mesh_index) >= g.meshes.size()) {
      return invalid_data("a node refers to mesh " + num(mesh_index) + ", which does not exist");
    }
    const tinygltf::Mesh& mesh = g.meshes[static_cast<std::size_t>(mesh_index)];
    for (std::size_t p = 0; p < mesh.primitives.size(); ++p) {
      const std::string where = "mesh " + num(mesh_index) + " primitive " + num(std::uint64_t{p});
      RMORPH_RETURN_IF_ERROR(add_primitive(g, reader, store, mesh.primitives[p], transform, where, &b));
    }
    return ok_status();
  };

  if (g.scenes.empty()) {
    // No scene: nothing is meant to be shown, but a scan exported that way still has its meshes.
    for (std::size_t m = 0; m < g.meshes.size(); ++m) {
      RMORPH_RETURN_IF_ERROR(add_mesh(static_cast<int>(m), Eigen::Matrix4d::Identity()));
    }
  } else {
    const int scene = g.defaultScene >= 0 && static_cast<std::size_t>(g.defaultScene) < g.scenes.size() ? g.defaultScene : 0;
    std::vector<bool> visited(g.nodes.size(), false);
    std::vector<std::pair<int, Eigen::Matrix4d>> stack;
    for (auto it = g.scenes[static_cast<std::size_t>(scene)].nodes.rbegin();
         it != g.scenes[static_cast<std::size_t>(scene)].nodes.rend(); ++it) {
      stack.emplace_back(*it, Eigen::Matrix4d::Identity());
    }
    while (!stack.empty()) {
      const auto [node_index, parent] = stack.back();
      stack.pop_back();
      if (node_index < 0 || static_cast<std::size_t>(node_index) >= g.nodes.size()) {
        return invalid_data("scene " + num(scene) + " refers to node " + num(node_index) + ", which does not exist");
      }
      if (visited[static_cast<std::size_t>(node_index)]) {
        return invalid_data("node " + num(node_index) + " appears twice in the scene (a cycle, or two parents)");
      }
      visited[static_cast<std::size_t>(node_index)] = true;
      const tinygltf::Node& node = g.nodes[static_cast<std::size_t>(node_index)];
      RMORPH_ASSIGN_OR_RETURN(const Eigen::Matrix4d local, local_transform(node, node_index));
      const Eigen::Matrix4d world = parent * local;
      RMORPH_RETURN_IF_ERROR(add_mesh(node.mesh, world));
      for (auto it = node.children.rbegin(); it != node.children.rend(); ++it) stack.emplace_back(*it, world);
    }
  }
  if (b.triangles.empty() && !(options.validate.allow_empty_triangles && !b.positions.empty())) {
    return invalid_data("no triangle mesh in the scene");
  }
  mesh::Mesh m;
  const auto n = static_cast<Eigen::Index>(b.positions.size() / 3);
  m.positions = Eigen::Map<const Matrix3Xf>(b.positions.data(), 3, n);
  m.triangles = Eigen::Map<const Matrix3Xi>(b.triangles.data(), 3, static_cast<Eigen::Index>(b.triangles.size() / 3));
  if (b.any_color) m.colors = Eigen::Map<const Matrix3Xf>(b.colors.data(), 3, n);
  if (!b.images.empty()) {
    auto tex = std::make_shared<mesh::SurfaceTexture>();
    tex->images = std::move(b.images);
    tex->uv = Eigen::Map<const Matrix2Xf>(b.corner_uv.data(), 2, static_cast<Eigen::Index>(b.corner_uv.size() / 2));
    tex->image = Eigen::Map<const Eigen::VectorXi>(b.triangle_image.data(), static_cast<Eigen::Index>(b.triangle_image.size()));
    m.texture = std::move(tex);
  }
  RMORPH_RETURN_IF_ERROR(mesh::validate(m, options.validate));
  return m;
}

}  // namespace

StatusOr<mesh::Mesh> read_gltf_mesh_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                          const MeshReadOptions& options) {
  if (bytes.empty()) return invalid_data(name + ": empty file");
  auto parsed = [&]() -> StatusOr<mesh::Mesh> {
    RMORPH_ASSIGN_OR_RETURN(const Source src, split_source(bytes));
    RMORPH_RETURN_IF_ERROR(check_json_depth(src.json_text));
    const json doc = json::parse(src.json_text.begin(), src.json_text.end(), nullptr, /*allow_exceptions=*/false);
    if (doc.is_discarded() || !doc.is_object()) {
      return invalid_data(src.binary ? "the GLB's JSON chunk is not valid JSON" : "not valid glTF JSON");
    }
    RMORPH_ASSIGN_OR_RETURN(auto external, open_external_buffers(doc, options));
    RMORPH_RETURN_IF_ERROR(precheck_structure(doc, src, &external));
    ImageStore store;
    store.wanted = base_color_images(doc);
    open_external_images(doc, options, &store);
    RMORPH_ASSIGN_OR_RETURN(const tinygltf::Model gm,
                            load_with_tinygltf(src, &decode_into_store, &store, &doc, &external));
    return extract_mesh(gm, store, options);
  }();
  if (!parsed.ok()) return parsed.status().with_context(name);
  return parsed;
}

StatusOr<mesh::Mesh> read_gltf_mesh(const std::string& path, const MeshReadOptions& options) {
  RMORPH_ASSIGN_OR_RETURN(const auto bytes, read_file(path));
  if (options.open_related) return read_gltf_mesh_bytes(bytes, file_name(path), options);
  MeshReadOptions with_files = options;
  with_files.open_related = open_beside(path);
  return read_gltf_mesh_bytes(bytes, file_name(path), with_files);
}

}  // namespace rmorph::io
