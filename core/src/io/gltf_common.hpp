// Reading glTF safely, shared by the model file reader (model_file.cpp) and the mesh reader
// (gltf_mesh.cpp): the GLB container split, a structural pre-check of the inputs on which tinygltf 2.7
// indexes without bounds checks, the non-throwing tinygltf load, and bounds-checked accessor reads.
// Private to rmorph_io (it includes tinygltf_config.hpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include "tinygltf_config.hpp"

#ifdef RMORPH_HAVE_DRACO
#include <draco/compression/decode.h>
#endif

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"

namespace rmorph::io::gltf_detail {

using json = nlohmann::json;

constexpr std::uint32_t kChunkJson = 0x4E4F534Au;  // "JSON"
constexpr std::uint32_t kChunkBin = 0x004E4942u;   // "BIN\0"
constexpr int kMaxJsonDepth = 64;
inline constexpr const char* kFormatName = "rmorph-model";
inline constexpr const char* kDraco = "KHR_draco_mesh_compression";
/// Normalized 8/16-bit attributes and morph targets; AccessorReader reads them (no other work needed).
inline constexpr const char* kQuantization = "KHR_mesh_quantization";
[[maybe_unused]] inline constexpr const char* kNoDraco =
    "the mesh is Draco-compressed (KHR_draco_mesh_compression) and this build cannot decode Draco";

// ------------------------------------------------------------------------------------------------
// Small helpers

inline std::uint32_t load_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

inline std::string num(std::uint64_t v) { return std::to_string(v); }
inline std::string num(std::int64_t v) { return std::to_string(v); }
inline std::string num(int v) { return std::to_string(v); }
inline std::string num(double v) { return json(v).dump(); }  // shortest round-trip form, "null" for NaN/Inf

/// A JSON value for a message: numbers and short strings verbatim, other kinds by name.
inline std::string describe(const json& j) {
  if (j.is_string()) {
    std::string s = j.get<std::string>();
    if (s.size() > 40) {
      std::size_t cut = 40;
      while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0u) == 0x80u) --cut;  // UTF-8 boundary
      s = s.substr(0, cut) + "...";
    }
    return "\"" + s + "\"";
  }
  if (j.is_number() || j.is_boolean() || j.is_null()) return j.dump();
  return j.is_array() ? "an array" : "an object";
}

inline const json* member(const json& o, const char* key) {
  if (!o.is_object()) return nullptr;
  const auto it = o.find(key);
  return it == o.end() ? nullptr : &*it;
}

/// The value of an integer JSON number; nullopt for anything else (floats included) or beyond int64.
inline std::optional<std::int64_t> as_int(const json* j) {
  if (j == nullptr || !j->is_number_integer()) return std::nullopt;
  if (j->is_number_unsigned()) {
    const auto u = j->get<std::uint64_t>();
    if (u > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) return std::nullopt;
    return static_cast<std::int64_t>(u);
  }
  return j->get<std::int64_t>();
}

/// Length of the array member `key` of `o`, 0 when absent or not an array.
inline std::size_t array_size(const json& o, const char* key) {
  const json* a = member(o, key);
  return a != nullptr && a->is_array() ? a->size() : 0;
}

/// Elements of the array member `key`, or an empty list.
inline const json& array_or_empty(const json& o, const char* key) {
  static const json kEmpty = json::array();
  const json* a = member(o, key);
  return a != nullptr && a->is_array() ? *a : kEmpty;
}

inline bool is_whitespace(std::uint8_t c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

/// One line from tinygltf's multi-line error text.
inline std::string one_line(std::string s) {
  for (char& c : s) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

// ------------------------------------------------------------------------------------------------
// GLB container

struct Source {
  bool binary = false;
  std::span<const std::uint8_t> whole;      ///< the GLB (its declared length) or the JSON text
  std::span<const std::uint8_t> json_text;  ///< the JSON chunk or the whole text
  std::span<const std::uint8_t> bin;        ///< BIN chunk payload (empty when absent)
  bool has_bin = false;
};

inline StatusOr<Source> split_glb(std::span<const std::uint8_t> bytes) {
  Source s;
  s.binary = true;
  const std::uint64_t size = bytes.size();
  if (size < 12) return invalid_data("truncated GLB (" + num(size) + " bytes, shorter than the 12-byte header)");
  const std::uint32_t version = load_u32(bytes.data() + 4);
  if (version != 2) {
    return unsupported("GLB container version " + num(std::uint64_t{version}) +
                       "; only glTF 2.0 (container version 2) is supported");
  }
  const std::uint64_t length = load_u32(bytes.data() + 8);
  if (length > size) {
    return invalid_data("truncated GLB: the header says " + num(length) + " bytes but there are only " +
                        num(size));
  }
  if (length < 20 || size < 20) {
    return invalid_data("malformed GLB: a length of " + num(length) + " bytes leaves no room for the JSON chunk");
  }
  const std::uint64_t json_length = load_u32(bytes.data() + 12);
  if (load_u32(bytes.data() + 16) != kChunkJson) return invalid_data("malformed GLB: the first chunk is not JSON");
  if (20 + json_length > length) {
    return invalid_data("truncated GLB: the JSON chunk of " + num(json_length) + " bytes runs past the end (" +
                        num(length) + " bytes)");
  }
  s.json_text = bytes.subspan(20, static_cast<std::size_t>(json_length));
  const std::uint64_t pos = 20 + json_length;
  if (pos < length) {
    if (pos + 8 > length) {
      return invalid_data("malformed GLB: " + num(length - pos) + " stray bytes after the JSON chunk");
    }
    const std::uint64_t bin_length = load_u32(bytes.data() + pos);
    if (pos + 8 + bin_length > length) {
      return invalid_data("truncated GLB: the binary chunk of " + num(bin_length) + " bytes runs past the end (" +
                          num(length) + " bytes)");
    }
    if (load_u32(bytes.data() + pos + 4) == kChunkBin) {
      s.has_bin = true;
      s.bin = bytes.subspan(static_cast<std::size_t>(pos + 8), static_cast<std::size_t>(bin_length));
    }
  }
  s.whole = bytes.first(static_cast<std::size_t>(length));
  return s;
}

inline StatusOr<Source> split_source(std::span<const std::uint8_t> bytes) {
  static constexpr std::uint8_t kMagic[4] = {'g', 'l', 'T', 'F'};
  const std::size_t head = std::min<std::size_t>(4, bytes.size());
  if (std::memcmp(bytes.data(), kMagic, head) == 0) {
    if (bytes.size() < 4) return invalid_data("truncated GLB (" + num(std::uint64_t{bytes.size()}) + " bytes)");
    return split_glb(bytes);
  }
  std::size_t i = 0;
  while (i < bytes.size() && is_whitespace(bytes[i])) ++i;
  if (i < bytes.size() && bytes[i] == '{') {
    Source s;
    s.whole = bytes;
    s.json_text = bytes;
    return s;
  }
  return invalid_data("not a glTF file (neither GLB nor glTF JSON)");
}

/// Rejects JSON nested deeper than kMaxJsonDepth (tinygltf parses extras recursively). Linear scan.
inline Status check_json_depth(std::span<const std::uint8_t> text) {
  int depth = 0;
  bool in_string = false;
  bool escaped = false;
  for (const std::uint8_t c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) {
        return invalid_data("the glTF JSON nests deeper than " + num(kMaxJsonDepth) + " levels");
      }
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return ok_status();
}

// ------------------------------------------------------------------------------------------------
// Reading: structural pre-check of what tinygltf 2.7 trusts

inline bool is_base64_char(std::uint8_t c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '+' || c == '/';
}

#ifdef RMORPH_HAVE_DRACO
/// Decodes the Draco payload once before tinygltf does, to refuse what tinygltf 2.7 would dereference
/// blindly: attribute ids the payload lacks (null attribute), more than 4 components, no faces.
inline Status precheck_draco_payload(std::span<const std::uint8_t> payload, const json& attributes, bool has_indices,
                              const std::string& where) {
  draco::DecoderBuffer buffer;
  buffer.Init(reinterpret_cast<const char*>(payload.data()), payload.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok()) {
    return invalid_data(where + ": Draco decoding failed (" + decoded.status().error_msg_string() + ")");
  }
  const std::unique_ptr<draco::Mesh>& mesh = decoded.value();
  if (mesh == nullptr) return invalid_data(where + ": Draco decoding produced no mesh");
  if (has_indices && mesh->num_faces() == 0) return invalid_data(where + ": the Draco mesh has no faces");
  for (auto it = attributes.begin(); it != attributes.end(); ++it) {
    const auto id = as_int(&it.value());
    if (!id || *id < 0 || *id > std::numeric_limits<std::int32_t>::max()) {
      return invalid_data(where + ": Draco attribute id of " + it.key() + " is " + describe(it.value()));
    }
    const draco::PointAttribute* a = mesh->GetAttributeByUniqueId(static_cast<std::uint32_t>(*id));
    if (a == nullptr) return invalid_data(where + ": the Draco data has no attribute " + num(*id) + " for " + it.key());
    if (a->num_components() < 1 || a->num_components() > 4) {
      return invalid_data(where + ": Draco attribute " + it.key() + " has " + num(int{a->num_components()}) +
                          " components");
    }
  }
  return ok_status();
}
#endif

/// Whether a buffer or image URI names another file (it is not a data: URI).
inline bool is_external_uri(const json* uri) {
  return uri != nullptr && uri->is_string() && uri->get_ref<const std::string&>().rfind("data:", 0) != 0;
}

/// `external`: the bytes of every buffer whose URI names another file, by buffer index (gltf_mesh.cpp
/// opens them; each at least its byteLength, cut to it), or nullptr to refuse such buffers (the model
/// file is self-contained).
inline Status precheck_structure(const json& doc, const Source& src,
                                 const std::vector<std::vector<std::uint8_t>>* external = nullptr) {
  for (const json& e : array_or_empty(doc, "extensionsRequired")) {
    if (!e.is_string()) continue;
    const std::string name = e.get<std::string>();
    if (name == kDraco) {
#ifndef RMORPH_HAVE_DRACO
      return unsupported(kNoDraco);
#endif
      continue;
    }
    if (name == kQuantization) continue;
    return unsupported("the file requires the glTF extension " + name + ", which rmorph does not support");
  }

  // Buffers: byteLength >= 1 (schema minimum; tinygltf calls data.at(0) on an empty one).
  const json& buffers = array_or_empty(doc, "buffers");
  std::vector<std::uint64_t> buffer_lengths;
  std::vector<std::span<const std::uint8_t>> buffer_data;  // empty for data URIs (decoded by tinygltf)
  for (std::size_t i = 0; i < buffers.size(); ++i) {
    const std::string where = "buffer " + num(std::uint64_t{i});
    const auto len = as_int(member(buffers[i], "byteLength"));
    if (!len || *len < 1) return invalid_data(where + ": byteLength must be a positive integer");
    const json* uri = member(buffers[i], "uri");
    std::span<const std::uint8_t> data;  // the buffer's bytes where known before tinygltf loads it
    if (is_external_uri(uri)) {
      if (external == nullptr) {
        return unsupported(where + " refers to the external file " + describe(*uri) +
                           "; rmorph reads self-contained files only (GLB, or glTF with data URIs)");
      }
      if (i >= external->size() || (*external)[i].size() != static_cast<std::uint64_t>(*len)) {
        return invalid_data(where + ": the external file was not given at its byteLength");  // internal misuse
      }
      data = (*external)[i];
    }
    const bool in_bin = src.binary && i == 0 && uri == nullptr;
    if (in_bin && (!src.has_bin || static_cast<std::uint64_t>(*len) > src.bin.size())) {
      return invalid_data(where + ": byteLength " + num(*len) + " exceeds the GLB binary chunk (" +
                          num(std::uint64_t{src.bin.size()}) + " bytes)");
    }
    if (in_bin) data = src.bin;
    buffer_lengths.push_back(static_cast<std::uint64_t>(*len));
    buffer_data.push_back(data);
  }

  // Buffer views inside their buffer.
  const json& views = array_or_empty(doc, "bufferViews");
  for (std::size_t i = 0; i < views.size(); ++i) {
    const std::string where = "bufferView " + num(std::uint64_t{i});
    const auto b = as_int(member(views[i], "buffer"));
    if (!b || *b < 0 || static_cast<std::uint64_t>(*b) >= buffer_lengths.size()) {
      return invalid_data(where + " refers to a buffer that does not exist");
    }
    const json* off_json = member(views[i], "byteOffset");
    const auto off = off_json == nullptr ? std::optional<std::int64_t>(0) : as_int(off_json);
    const auto len = as_int(member(views[i], "byteLength"));
    if (!off || *off < 0 || !len || *len < 1) return invalid_data(where + ": byteOffset or byteLength is not valid");
    const std::uint64_t buffer_length = buffer_lengths[static_cast<std::size_t>(*b)];
    if (static_cast<std::uint64_t>(*off) > buffer_length ||
        static_cast<std::uint64_t>(*len) > buffer_length - static_cast<std::uint64_t>(*off)) {
      return invalid_data(where + " (offset " + num(*off) + ", length " + num(*len) + ") runs past the end of buffer " +
                          num(*b) + " (" + num(buffer_length) + " bytes)");
    }
  }

  // Images given as data URIs must carry data (tinygltf calls at(0) on the decoded bytes).
  const json& images = array_or_empty(doc, "images");
  for (std::size_t i = 0; i < images.size(); ++i) {
    const json* uri = member(images[i], "uri");
    if (uri == nullptr || !uri->is_string()) continue;
    const std::string& u = uri->get_ref<const std::string&>();
    if (u.rfind("data:", 0) != 0) continue;
    const std::size_t comma = u.find(',');
    bool ok = comma != std::string::npos && u.size() >= comma + 5;
    for (std::size_t k = 1; ok && k <= 4; ++k) ok = is_base64_char(static_cast<std::uint8_t>(u[comma + k]));
    if (!ok) return invalid_data("image " + num(std::uint64_t{i}) + " has an empty or malformed data URI");
  }

  // Mesh primitives: accessor references in range (tinygltf's Draco path indexes them unchecked).
  const std::size_t num_accessors = array_size(doc, "accessors");
  const json& meshes = array_or_empty(doc, "meshes");
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const json& prims = array_or_empty(meshes[m], "primitives");
    for (std::size_t p = 0; p < prims.size(); ++p) {
      const std::string where = "mesh " + num(std::uint64_t{m}) + " primitive " + num(std::uint64_t{p});
      const json* attributes = member(prims[p], "attributes");
      if (attributes != nullptr && attributes->is_object()) {
        for (auto it = attributes->begin(); it != attributes->end(); ++it) {
          const auto a = as_int(&it.value());
          if (!a || *a < 0 || static_cast<std::uint64_t>(*a) >= num_accessors) {
            return invalid_data(where + ": attribute " + it.key() + " refers to accessor " + describe(it.value()) +
                                " but there are " + num(std::uint64_t{num_accessors}));
          }
        }
      }
      const json* indices = member(prims[p], "indices");
      std::optional<std::int64_t> index_accessor;
      if (indices != nullptr) {
        index_accessor = as_int(indices);
        if (!index_accessor || *index_accessor < 0 || static_cast<std::uint64_t>(*index_accessor) >= num_accessors) {
          return invalid_data(where + ": indices refer to accessor " + describe(*indices) + " but there are " +
                              num(std::uint64_t{num_accessors}));
        }
      }
      const json* ext = member(prims[p], "extensions");
      const json* draco = ext != nullptr ? member(*ext, kDraco) : nullptr;
      if (draco == nullptr) continue;
#ifndef RMORPH_HAVE_DRACO
      return unsupported(kNoDraco);
#else
      const auto view = as_int(member(*draco, "bufferView"));
      const json* draco_attributes = member(*draco, "attributes");
      if (!view || *view < 0 || static_cast<std::uint64_t>(*view) >= views.size() || draco_attributes == nullptr ||
          !draco_attributes->is_object()) {
        return invalid_data(where + ": malformed KHR_draco_mesh_compression (bufferView or attributes)");
      }
      if (index_accessor) {
        const json& accessors = array_or_empty(doc, "accessors");
        const auto ct = as_int(member(accessors[static_cast<std::size_t>(*index_accessor)], "componentType"));
        if (!ct || (*ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && *ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
                    *ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)) {
          return invalid_data(where + ": the index accessor of a Draco primitive must be unsigned byte, short or int");
        }
      }
      for (auto it = draco_attributes->begin(); it != draco_attributes->end(); ++it) {
        if (attributes == nullptr || member(*attributes, it.key().c_str()) == nullptr) {
          return invalid_data(where + ": Draco attribute " + it.key() + " is not an attribute of the primitive");
        }
        // tinygltf sizes the decoded buffer by the accessor's component size, which it takes as −1 for an
        // unknown component type: a 4 GB allocation (found by the fuzzer).
        const json& accessors = array_or_empty(doc, "accessors");
        const auto acc = *as_int(member(*attributes, it.key().c_str()));  // in range: checked above
        const auto ct = as_int(member(accessors[static_cast<std::size_t>(acc)], "componentType"));
        if (!ct || (*ct != TINYGLTF_COMPONENT_TYPE_BYTE && *ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
                    *ct != TINYGLTF_COMPONENT_TYPE_SHORT && *ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
                    *ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT && *ct != TINYGLTF_COMPONENT_TYPE_FLOAT)) {
          return invalid_data(where + ": the accessor of Draco attribute " + it.key() + " has component type " +
                              (ct ? num(*ct) : std::string("(missing)")) + ", expected one of glTF's six");
        }
      }
      const json& v = views[static_cast<std::size_t>(*view)];
      const auto b = static_cast<std::size_t>(*as_int(member(v, "buffer")));
      if (buffer_data[b].empty()) {
        return unsupported(where + ": Draco-compressed data must be in the GLB binary chunk or an external file");
      }
      const json* off_json = member(v, "byteOffset");
      const auto off = static_cast<std::size_t>(off_json == nullptr ? 0 : *as_int(off_json));
      const auto len = static_cast<std::size_t>(*as_int(member(v, "byteLength")));
      RMORPH_RETURN_IF_ERROR(
          precheck_draco_payload(buffer_data[b].subspan(off, len), *draco_attributes, index_accessor.has_value(), where));
#endif
    }
  }
  return ok_status();
}

inline bool ignore_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                  void*) {
  return true;  // rmorph never needs image pixels; the bytes stay undecoded
}

/// tinygltf 2.7's reading of a URI into a file name (dlib::urldecode, private to its implementation):
/// '+' becomes a space and "%XY" a byte. Only used to recognise the name it asks its file callbacks for.
inline std::string tinygltf_decoded_uri(const std::string& uri) {
  const auto hex = [](unsigned char c) -> unsigned char {
    if (c >= '0' && c <= '9') return static_cast<unsigned char>(c - '0');
    if (c >= 'a' && c <= 'f') return static_cast<unsigned char>(c - 'a' + 10);
    if (c >= 'A' && c <= 'F') return static_cast<unsigned char>(c - 'A' + 10);
    return 0;
  };
  std::string out;
  for (std::size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] == '+') {
      out += ' ';
    } else if (uri[i] == '%' && uri.size() > i + 2) {
      out += static_cast<char>((hex(static_cast<unsigned char>(uri[i + 1])) << 4) |
                               hex(static_cast<unsigned char>(uri[i + 2])));
      i += 2;
    } else {
      out += uri[i];
    }
  }
  return out;
}

/// The external buffers' bytes handed to tinygltf through its file callbacks, in buffer order (tinygltf
/// asks for each external buffer once, in order, by its decoded URI). Nothing is read from disk here:
/// a name other than the next one expected is "not found", so tinygltf fails on it.
struct ServedFiles {
  std::vector<std::string> names;                 ///< tinygltf's name of each, in buffer order
  std::vector<std::vector<std::uint8_t>*> bytes;  ///< moved into tinygltf's buffer when read
  std::size_t next = 0;

  static bool exists(const std::string& path, void* user) {
    const auto* s = static_cast<const ServedFiles*>(user);
    return s->next < s->names.size() && path == s->names[s->next];
  }
  static std::string expand(const std::string& path, void*) { return path; }
  static bool read(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user) {
    auto* s = static_cast<ServedFiles*>(user);
    if (!exists(path, user)) {
      if (err != nullptr) *err += "unexpected file " + path;
      return false;
    }
    out->swap(*s->bytes[s->next]);
    ++s->next;
    return true;
  }
};

/// Loads the pre-checked source with tinygltf. `image_loader` receives each image's encoded bytes
/// (default: ignored, the pixels stay undecoded). `external` (optional): the external buffers' bytes by
/// buffer index, as given to precheck_structure; they are moved into the model (left empty).
inline StatusOr<tinygltf::Model> load_with_tinygltf(const Source& src,
                                                    tinygltf::LoadImageDataFunction image_loader = &ignore_image,
                                                    void* image_user_data = nullptr, const json* doc = nullptr,
                                                    std::vector<std::vector<std::uint8_t>>* external = nullptr) {
  if (src.whole.size() > std::numeric_limits<unsigned int>::max()) return invalid_data("the file is larger than 4 GiB");
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(image_loader, image_user_data);
  ServedFiles served;
  if (external != nullptr && doc != nullptr) {
    const json& buffers = array_or_empty(*doc, "buffers");
    for (std::size_t i = 0; i < buffers.size() && i < external->size(); ++i) {
      const json* uri = member(buffers[i], "uri");
      if (!is_external_uri(uri)) continue;
      served.names.push_back(tinygltf_decoded_uri(uri->get<std::string>()));
      served.bytes.push_back(&(*external)[i]);
    }
    loader.SetFsCallbacks({&ServedFiles::exists, &ServedFiles::expand, &ServedFiles::read, nullptr, &served});
  }
  tinygltf::Model gm;
  std::string err;
  std::string warn;
  bool ok = false;
#if defined(__cpp_exceptions)
  try {
#endif
    if (src.binary) {
      ok = loader.LoadBinaryFromMemory(&gm, &err, &warn, src.whole.data(), static_cast<unsigned int>(src.whole.size()),
                                       "");
    } else {
      ok = loader.LoadASCIIFromString(&gm, &err, &warn, reinterpret_cast<const char*>(src.whole.data()),
                                      static_cast<unsigned int>(src.whole.size()), "");
    }
#if defined(__cpp_exceptions)
  } catch (const std::exception& e) {
    return invalid_data(std::string("invalid glTF (") + e.what() + ")");
  } catch (...) {
    return invalid_data("invalid glTF");
  }
#endif
  if (!ok) return invalid_data("invalid glTF (" + one_line(err.empty() ? std::string("tinygltf failed") : err) + ")");
  return gm;
}

// ------------------------------------------------------------------------------------------------
// Reading: accessors

inline int component_size(int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
  }
}

inline const char* type_name(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return "SCALAR";
    case TINYGLTF_TYPE_VEC2: return "VEC2";
    case TINYGLTF_TYPE_VEC3: return "VEC3";
    case TINYGLTF_TYPE_VEC4: return "VEC4";
    case TINYGLTF_TYPE_MAT2: return "MAT2";
    case TINYGLTF_TYPE_MAT3: return "MAT3";
    case TINYGLTF_TYPE_MAT4: return "MAT4";
    default: return "of unknown type";
  }
}

/// One component as float: FLOAT as is, normalised integers by glTF 2.0 §3.11 (signed: max(c/M, −1)).
inline float component_value(const std::uint8_t* p, int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return static_cast<float>(p[0]) / 255.0f;
    case TINYGLTF_COMPONENT_TYPE_BYTE:
      return std::max(static_cast<float>(static_cast<std::int8_t>(p[0])) / 127.0f, -1.0f);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      const auto v = static_cast<std::uint16_t>(p[0] | (p[1] << 8));
      return static_cast<float>(v) / 65535.0f;
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      const auto v = static_cast<std::int16_t>(static_cast<std::uint16_t>(p[0] | (p[1] << 8)));
      return std::max(static_cast<float>(v) / 32767.0f, -1.0f);
    }
    default: return 0.0f;
  }
}

inline std::uint32_t index_value(const std::uint8_t* p, int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return p[0];
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return static_cast<std::uint32_t>(p[0] | (p[1] << 8));
    default: return load_u32(p);
  }
}

/// GLB container of `doc` and `bin` (glTF 2.0 §4.4: 12-byte header, JSON chunk padded with spaces, BIN
/// chunk padded with zeros; no BIN chunk when `bin` is empty).
inline StatusOr<std::vector<std::uint8_t>> assemble_glb(const json& doc, std::vector<std::uint8_t> bin) {
  std::string text = doc.dump(-1, ' ', false, json::error_handler_t::replace);
  text.resize((text.size() + 3) / 4 * 4, ' ');
  bin.resize((bin.size() + 3) / 4 * 4, 0);
  const std::uint64_t total = 12 + 8 + text.size() + (bin.empty() ? 0 : 8 + bin.size());
  if (total > std::numeric_limits<std::uint32_t>::max()) return invalid_argument("the data is too large for a GLB (4 GiB at most)");
  std::vector<std::uint8_t> out;
  out.reserve(static_cast<std::size_t>(total));
  const auto put_u32 = [&out](std::uint32_t x) {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(x >> (8 * i)));
  };
  put_u32(0x46546C67u);  // "glTF"
  put_u32(2);
  put_u32(static_cast<std::uint32_t>(total));
  put_u32(static_cast<std::uint32_t>(text.size()));
  put_u32(kChunkJson);
  out.insert(out.end(), text.begin(), text.end());
  if (!bin.empty()) {
    put_u32(static_cast<std::uint32_t>(bin.size()));
    put_u32(kChunkBin);
    out.insert(out.end(), bin.begin(), bin.end());
  }
  return out;
}

/// `src` (a pre-checked GLB whose buffer 0 is its BIN chunk) with the BIN chunk cut to 4 zero bytes and
/// buffer 0's byteLength set to 4, for tinygltf to parse the JSON without copying the binary chunk into
/// its model (tinygltf copies every buffer: 242 MB for a 50,176-vertex × 199 + 199 model, zero-filled
/// first). The accessors are then read from `src.bin` through AccessorReader's `bin0`. nullopt when
/// buffer 0 is not the BIN chunk (no BIN chunk, or a uri), where nothing is to be saved, and for Draco
/// (tinygltf decodes its payload from its own copy of the buffer).
inline std::optional<std::vector<std::uint8_t>> glb_without_bin(const json& doc, const Source& src) {
  const json* buffers = member(doc, "buffers");
  if (!src.binary || !src.has_bin || buffers == nullptr || !buffers->is_array() || buffers->empty() ||
      !(*buffers)[0].is_object() || member((*buffers)[0], "uri") != nullptr) {
    return std::nullopt;
  }
  // Listed or not (a hostile file need not list it), a Draco primitive keeps the full copy: tinygltf
  // would decode its bufferView out of the cut buffer.
  for (const json& e : array_or_empty(doc, "extensionsUsed")) {
    if (e.is_string() && e.get<std::string>() == kDraco) return std::nullopt;
  }
  for (const json& mesh : array_or_empty(doc, "meshes")) {
    if (!mesh.is_object()) continue;
    for (const json& prim : array_or_empty(mesh, "primitives")) {
      const json* ext = prim.is_object() ? member(prim, "extensions") : nullptr;
      if (ext != nullptr && ext->is_object() && ext->contains(kDraco)) return std::nullopt;
    }
  }
  json light = doc;
  light["buffers"][0]["byteLength"] = 4;
  auto glb = assemble_glb(light, std::vector<std::uint8_t>(4, 0));
  if (!glb.ok()) return std::nullopt;  // a JSON past 4 GiB: the copying path refuses it with its own message
  return std::move(glb).value();
}

/// Bounds-checked access to the loaded glTF's accessor data.
class AccessorReader {
 public:
  explicit AccessorReader(const tinygltf::Model& g) : g_(g) {}
  /// Reads buffer 0 from `bin0` instead of the model's copy (see glb_without_bin): `bin0` is the BIN
  /// chunk, of which the first `bin0_length` bytes (the JSON's byteLength, pre-checked) are the buffer.
  AccessorReader(const tinygltf::Model& g, std::span<const std::uint8_t> bin0, std::size_t bin0_length)
      : g_(g), bin0_(bin0.first(std::min(bin0.size(), bin0_length))), use_bin0_(true) {}

  /// The bytes of bufferView `view` (checked against its buffer), or an error.
  StatusOr<std::span<const std::uint8_t>> view_bytes(int view, const std::string& what) const {
    if (view < 0 || static_cast<std::size_t>(view) >= g_.bufferViews.size()) {
      return invalid_data(what + " refers to bufferView " + num(view) + ", which does not exist");
    }
    const tinygltf::BufferView& v = g_.bufferViews[static_cast<std::size_t>(view)];
    if (v.buffer < 0 || static_cast<std::size_t>(v.buffer) >= g_.buffers.size()) {
      return invalid_data(what + ": bufferView " + num(view) + " refers to a buffer that does not exist");
    }
    const std::span<const std::uint8_t> data =
        use_bin0_ && v.buffer == 0 ? bin0_ : std::span<const std::uint8_t>(g_.buffers[static_cast<std::size_t>(v.buffer)].data);
    if (v.byteOffset > data.size() || v.byteLength > data.size() - v.byteOffset) {
      return invalid_data(what + ": bufferView " + num(view) + " runs past the end of its buffer");
    }
    return data.subspan(v.byteOffset, v.byteLength);
  }

  /// Accessor `index` as `count` 3-vectors into `out` (3·count floats). FLOAT or normalised 8/16-bit
  /// integer components; VEC3, or VEC4 (the 4th component dropped) when `allow_vec4`. An accessor
  /// without bufferView is zeros (plus its sparse values). Every value must be finite.
  /// `has_data` (optional) tells whether the accessor had a bufferView or sparse values.
  Status read_vec3(int index, Eigen::Index count, bool allow_vec4, float* out, const std::string& what,
                   bool* has_data = nullptr) const {
    return read_vec(3, index, count, allow_vec4, out, what, has_data);
  }
  /// The same for VEC2 accessors (texture coordinates) into 2·count floats.
  Status read_vec2(int index, Eigen::Index count, float* out, const std::string& what) const {
    return read_vec(2, index, count, false, out, what, nullptr);
  }

  /// `count` elements of `k` components (VEC2 or VEC3; VEC4 with the 4th dropped when `k` is 3 and
  /// `allow_vec4`) into `out` (k·count floats).
  Status read_vec(int k, int index, Eigen::Index count, bool allow_vec4, float* out, const std::string& what,
                  bool* has_data) const {
    if (index < 0 || static_cast<std::size_t>(index) >= g_.accessors.size()) {
      return invalid_data(what + " refers to accessor " + num(index) + ", which does not exist");
    }
    const tinygltf::Accessor& a = g_.accessors[static_cast<std::size_t>(index)];
    const std::string name = what + " (accessor " + num(index) + ")";
    const int want_type = k == 2 ? TINYGLTF_TYPE_VEC2 : TINYGLTF_TYPE_VEC3;
    int comps = 0;
    if (a.type == want_type) comps = k;
    if (k == 3 && a.type == TINYGLTF_TYPE_VEC4 && allow_vec4) comps = 4;
    if (comps == 0) {
      return invalid_data(name + " is " + type_name(a.type) + ", expected " + (k == 2 ? "VEC2" : "VEC3") +
                          (allow_vec4 ? " or VEC4" : ""));
    }
    const int csize = component_size(a.componentType);
    const bool is_float = a.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT;
    if (csize == 0 || (!is_float && (!a.normalized || csize == 4))) {
      return invalid_data(name + " has component type " + num(a.componentType) +
                          ", expected float (5126) or a normalised 8/16-bit integer");
    }
    if (a.count != static_cast<std::size_t>(count)) {
      return invalid_data(name + " has " + num(std::uint64_t{a.count}) + " elements, expected " +
                          num(std::int64_t{count}) + " (one per vertex)");
    }
    const std::size_t elem = static_cast<std::size_t>(csize) * static_cast<std::size_t>(comps);
    const auto n = static_cast<std::size_t>(count);
    const auto uk = static_cast<std::size_t>(k);
    if (has_data != nullptr) *has_data = a.bufferView >= 0 || a.sparse.isSparse;
    if (a.bufferView < 0) {
      std::fill(out, out + uk * n, 0.0f);
    } else {
      RMORPH_ASSIGN_OR_RETURN(const auto bytes, view_bytes(a.bufferView, name));
      const std::size_t declared = g_.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride;
      const std::size_t stride = declared == 0 ? elem : declared;
      if (stride < elem) {
        return invalid_data(name + ": byteStride " + num(std::uint64_t{stride}) + " is smaller than an element");
      }
      if (n > 0 && (a.byteOffset > bytes.size() || bytes.size() - a.byteOffset < elem ||
                    (n - 1) > (bytes.size() - a.byteOffset - elem) / stride)) {
        return invalid_data(name + " runs past the end of its bufferView");
      }
      const std::uint8_t* base = bytes.data() + a.byteOffset;
      if (is_float && stride == elem && comps == k) {
        std::memcpy(out, base, n * elem);  // tightly packed floats: the layout of `out`
      } else {
        switch (a.componentType) {  // the component type as a template argument: no switch per value
          case TINYGLTF_COMPONENT_TYPE_FLOAT: convert<TINYGLTF_COMPONENT_TYPE_FLOAT>(base, n, stride, uk, out); break;
          case TINYGLTF_COMPONENT_TYPE_SHORT: convert<TINYGLTF_COMPONENT_TYPE_SHORT>(base, n, stride, uk, out); break;
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
            convert<TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT>(base, n, stride, uk, out);
            break;
          case TINYGLTF_COMPONENT_TYPE_BYTE: convert<TINYGLTF_COMPONENT_TYPE_BYTE>(base, n, stride, uk, out); break;
          default: convert<TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE>(base, n, stride, uk, out); break;
        }
      }
    }
    if (a.sparse.isSparse) RMORPH_RETURN_IF_ERROR(apply_sparse(a, n, k, comps, csize, out, name));
    for (std::size_t i = 0; is_float && i < uk * n; ++i) {  // normalised integers are always finite
      if (!std::isfinite(out[i])) {
        return invalid_data(name + ": vertex " + num(std::uint64_t{i / uk}) + " has " +
                            (std::isnan(out[i]) ? "a NaN" : "an infinite") + " value");
      }
    }
    return ok_status();
  }

  /// Whether accessor `index` can hold `count` elements within its bufferView (checked before anything is
  /// allocated for it); an accessor without bufferView holds any count.
  Status check_fits(int index, const std::string& what) const {
    if (index < 0 || static_cast<std::size_t>(index) >= g_.accessors.size()) {
      return invalid_data(what + " refers to accessor " + num(index) + ", which does not exist");
    }
    const tinygltf::Accessor& a = g_.accessors[static_cast<std::size_t>(index)];
    if (a.bufferView < 0 || a.count == 0) return ok_status();
    const int csize = component_size(a.componentType);
    const int ncomp = tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(a.type));
    if (csize <= 0 || ncomp <= 0) return ok_status();  // refused with a better message by the reader
    RMORPH_ASSIGN_OR_RETURN(const auto bytes, view_bytes(a.bufferView, what));
    const std::size_t elem = static_cast<std::size_t>(csize) * static_cast<std::size_t>(ncomp);
    const std::size_t declared = g_.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride;
    const std::size_t stride = std::max(declared == 0 ? elem : declared, std::size_t{1});
    if (a.byteOffset > bytes.size() || bytes.size() - a.byteOffset < elem ||
        (a.count - 1) > (bytes.size() - a.byteOffset - elem) / stride) {
      return invalid_data(what + " (accessor " + num(index) + ") declares " + num(std::uint64_t{a.count}) +
                          " elements, more than its bufferView of " + num(std::uint64_t{bytes.size()}) +
                          " bytes holds");
    }
    return ok_status();
  }

  /// Triangle indices (SCALAR, unsigned byte/short/int, count a multiple of 3), each < `num_vertices`.
  Status read_triangles(int index, Eigen::Index num_vertices, Matrix3Xi* out) const {
    const std::string name = "indices (accessor " + num(index) + ")";
    if (index < 0 || static_cast<std::size_t>(index) >= g_.accessors.size()) {
      return invalid_data("the indices refer to accessor " + num(index) + ", which does not exist");
    }
    const tinygltf::Accessor& a = g_.accessors[static_cast<std::size_t>(index)];
    if (a.type != TINYGLTF_TYPE_SCALAR) return invalid_data(name + " are " + type_name(a.type) + ", expected SCALAR");
    const bool ok_type = a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
                         a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ||
                         a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    if (!ok_type) {
      return invalid_data(name + " have component type " + num(a.componentType) + ", expected an unsigned integer type");
    }
    if (a.count % 3 != 0) {
      return invalid_data(name + ": " + num(std::uint64_t{a.count}) + " indices is not a multiple of 3");
    }
    if (a.bufferView < 0 || a.sparse.isSparse) {
      return invalid_data(name + " have no data of their own (no bufferView, or sparse)");
    }
    const auto csize = static_cast<std::size_t>(component_size(a.componentType));
    RMORPH_ASSIGN_OR_RETURN(const auto bytes, view_bytes(a.bufferView, name));
    const std::size_t declared = g_.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride;
    const std::size_t stride = declared == 0 ? csize : declared;
    const std::size_t n = a.count;
    if (stride < csize) return invalid_data(name + ": byteStride is smaller than an index");
    if (n > 0 && (a.byteOffset > bytes.size() || bytes.size() - a.byteOffset < csize ||
                  (n - 1) > (bytes.size() - a.byteOffset - csize) / stride)) {
      return invalid_data(name + " run past the end of their bufferView");
    }
    out->resize(3, static_cast<Eigen::Index>(n / 3));
    const std::uint8_t* base = bytes.data() + a.byteOffset;
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t v = index_value(base + i * stride, a.componentType);
      if (static_cast<std::uint64_t>(v) >= static_cast<std::uint64_t>(num_vertices)) {
        return invalid_data("triangle " + num(std::uint64_t{i / 3}) + " refers to vertex " + num(std::uint64_t{v}) +
                            " but the mesh has " + num(std::int64_t{num_vertices}) + " vertices");
      }
      (*out)(static_cast<Eigen::Index>(i % 3), static_cast<Eigen::Index>(i / 3)) = static_cast<std::int32_t>(v);
    }
    return ok_status();
  }

 private:
  /// `n` elements of `uk` components of type `kType` (component_value's rules), `stride` bytes apart.
  template <int kType>
  static void convert(const std::uint8_t* base, std::size_t n, std::size_t stride, std::size_t uk, float* out) {
    constexpr std::size_t kSize = kType == TINYGLTF_COMPONENT_TYPE_FLOAT ? 4
                                  : (kType == TINYGLTF_COMPONENT_TYPE_SHORT ||
                                     kType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT)
                                      ? 2
                                      : 1;
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint8_t* p = base + i * stride;
      for (std::size_t c = 0; c < uk; ++c) out[uk * i + c] = component_value(p + c * kSize, kType);
    }
  }

  Status apply_sparse(const tinygltf::Accessor& a, std::size_t n, int k, int comps, int csize, float* out,
                      const std::string& name) const {
    const auto& sp = a.sparse;
    if (sp.count < 1 || static_cast<std::size_t>(sp.count) > n) {
      return invalid_data(name + ": sparse count is out of range");
    }
    const auto count = static_cast<std::size_t>(sp.count);
    const int isize = component_size(sp.indices.componentType);
    if (sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
        sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
      return invalid_data(name + ": sparse indices have an invalid component type");
    }
    RMORPH_ASSIGN_OR_RETURN(const auto ib, view_bytes(sp.indices.bufferView, name + " sparse indices"));
    RMORPH_ASSIGN_OR_RETURN(const auto vb, view_bytes(sp.values.bufferView, name + " sparse values"));
    const std::size_t elem = static_cast<std::size_t>(csize) * static_cast<std::size_t>(comps);
    if (sp.indices.byteOffset < 0 || sp.values.byteOffset < 0 ||
        static_cast<std::size_t>(sp.indices.byteOffset) > ib.size() ||
        (ib.size() - static_cast<std::size_t>(sp.indices.byteOffset)) / static_cast<std::size_t>(isize) < count ||
        static_cast<std::size_t>(sp.values.byteOffset) > vb.size() ||
        (vb.size() - static_cast<std::size_t>(sp.values.byteOffset)) / elem < count) {
      return invalid_data(name + ": sparse data runs past the end of its bufferView");
    }
    const std::uint8_t* ip = ib.data() + sp.indices.byteOffset;
    const std::uint8_t* vp = vb.data() + sp.values.byteOffset;
    for (std::size_t s = 0; s < count; ++s) {
      const std::uint32_t i = index_value(ip + s * static_cast<std::size_t>(isize), sp.indices.componentType);
      if (i >= n) return invalid_data(name + ": sparse index " + num(std::uint64_t{i}) + " is out of range");
      for (std::size_t c = 0; c < static_cast<std::size_t>(k); ++c) {
        out[static_cast<std::size_t>(k) * i + c] =
            component_value(vp + s * elem + c * static_cast<std::size_t>(csize), a.componentType);
      }
    }
    return ok_status();
  }

  const tinygltf::Model& g_;
  std::span<const std::uint8_t> bin0_;
  bool use_bin0_ = false;
};

inline int attribute(const std::map<std::string, int>& attributes, const char* name) {
  const auto it = attributes.find(name);
  return it == attributes.end() ? -1 : it->second;
}

}  // namespace rmorph::io::gltf_detail
