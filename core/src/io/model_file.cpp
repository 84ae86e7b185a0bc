// The rmorph model file (DESIGN.md §5) and GLB export of a mesh. The model is eq. 10 of Basso, Vetter,
// Blanz, "Regularized 3D Morphable Models": mean shape and texture as the base attributes, the columns of
// C_s and C_t as morph targets. The container follows the glTF 2.0 specification (Khronos, 2021:
// §3.6 accessors and buffers, §3.7.2.2 morph targets, §4.4 GLB) and, for reading,
// KHR_draco_mesh_compression (decoded by tinygltf natively; refused under Emscripten).
//
// Writing: tinygltf builds the glTF and the GLB container; rmorph then adds its two extras objects
// (asset.extras.rmorph, mesh.extras.targetNames) to the JSON chunk with nlohmann, in place, because
// tinygltf 2.7 serialises an empty `Value` array as `null` (texture "w": [] of an untextured model) and
// its integers as 32-bit.
//
// Reading: the JSON chunk is parsed here first (non-throwing) for the rmorph header and for a structural
// pre-check of the inputs on which tinygltf 2.7 indexes without bounds checks or calls std::vector::at
// on an empty vector (buffer byteLength 0, bufferViews outside their buffer, empty image data URIs,
// out-of-range accessor indices and bad Draco attribute ids on its Draco path, deep JSON nesting that
// its recursive extras parser would overflow the stack with). Nothing here throws: under Emscripten
// 3.1.6 a throw aborts the module. All accessor reads are bounds-checked against the loaded buffers.
//
#include "rmorph/io/model_file.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <optional>
#include <span>
#include <ostream>
#include <streambuf>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include "tinygltf_config.hpp"

#ifdef RMORPH_HAVE_DRACO
#include <draco/compression/decode.h>
#endif

#include "rmorph/io/file.hpp"

namespace rmorph::io {

namespace {

using json = nlohmann::json;

constexpr std::uint32_t kChunkJson = 0x4E4F534Au;  // "JSON"
constexpr std::uint32_t kChunkBin = 0x004E4942u;   // "BIN\0"
constexpr int kMaxJsonDepth = 64;
constexpr const char* kFormatName = "rmorph-model";
constexpr const char* kDraco = "KHR_draco_mesh_compression";
[[maybe_unused]] constexpr const char* kNoDraco =
    "the mesh is Draco-compressed (KHR_draco_mesh_compression) and this build cannot decode Draco";

// ------------------------------------------------------------------------------------------------
// Small helpers

std::uint32_t load_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

std::string num(std::uint64_t v) { return std::to_string(v); }
std::string num(std::int64_t v) { return std::to_string(v); }
std::string num(int v) { return std::to_string(v); }
std::string num(double v) { return json(v).dump(); }  // shortest round-trip form, "null" for NaN/Inf

/// A JSON value for a message: numbers and short strings verbatim, other kinds by name.
std::string describe(const json& j) {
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

const json* member(const json& o, const char* key) {
  if (!o.is_object()) return nullptr;
  const auto it = o.find(key);
  return it == o.end() ? nullptr : &*it;
}

/// The value of an integer JSON number; nullopt for anything else (floats included) or beyond int64.
std::optional<std::int64_t> as_int(const json* j) {
  if (j == nullptr || !j->is_number_integer()) return std::nullopt;
  if (j->is_number_unsigned()) {
    const auto u = j->get<std::uint64_t>();
    if (u > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) return std::nullopt;
    return static_cast<std::int64_t>(u);
  }
  return j->get<std::int64_t>();
}

/// Length of the array member `key` of `o`, 0 when absent or not an array.
std::size_t array_size(const json& o, const char* key) {
  const json* a = member(o, key);
  return a != nullptr && a->is_array() ? a->size() : 0;
}

/// Elements of the array member `key`, or an empty list.
const json& array_or_empty(const json& o, const char* key) {
  static const json kEmpty = json::array();
  const json* a = member(o, key);
  return a != nullptr && a->is_array() ? *a : kEmpty;
}

bool is_whitespace(std::uint8_t c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

/// One line from tinygltf's multi-line error text.
std::string one_line(std::string s) {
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

StatusOr<Source> split_glb(std::span<const std::uint8_t> bytes) {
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

StatusOr<Source> split_source(std::span<const std::uint8_t> bytes) {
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
Status check_json_depth(std::span<const std::uint8_t> text) {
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
// Writing

/// A streambuf appending to a byte vector, so tinygltf writes the GLB without an extra string copy.
class VectorStreamBuf : public std::streambuf {
 public:
  std::vector<std::uint8_t> bytes;

 protected:
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    bytes.insert(bytes.end(), reinterpret_cast<const std::uint8_t*>(s), reinterpret_cast<const std::uint8_t*>(s) + n);
    return n;
  }
  int_type overflow(int_type c) override {
    if (!traits_type::eq_int_type(c, traits_type::eof())) bytes.push_back(static_cast<std::uint8_t>(c));
    return traits_type::not_eof(c);
  }
};

/// Builds a one-buffer glTF: every accessor has its own 4-byte-aligned bufferView (byteOffset 0), so no
/// view is shared and no byteStride is needed.
class GltfWriter {
 public:
  explicit GltfWriter(std::size_t reserve_bytes) {
    model_.asset.version = "2.0";
    model_.asset.generator = "rmorph";
    model_.buffers.emplace_back();
    model_.buffers[0].data.reserve(reserve_bytes);
  }

  tinygltf::Model& model() { return model_; }

  /// `count` 3-vectors (x y z consecutive floats from `src`) times `scale`, as a FLOAT VEC3 accessor;
  /// with min/max when `bounds`. The scaled values must be finite.
  int add_vec3(const float* src, Eigen::Index count, double scale, bool bounds) {
    auto& data = model_.buffers[0].data;
    const std::size_t bytes = static_cast<std::size_t>(count) * 3 * sizeof(float);
    const int view = add_view(bytes, TINYGLTF_TARGET_ARRAY_BUFFER);
    const std::size_t start = data.size();
    data.resize(start + bytes);
    float lo[3] = {std::numeric_limits<float>::infinity(), std::numeric_limits<float>::infinity(),
                   std::numeric_limits<float>::infinity()};
    float hi[3] = {-lo[0], -lo[1], -lo[2]};
    std::uint8_t* dst = data.data() + start;
    for (Eigen::Index i = 0; i < 3 * count; ++i) {
      const float v = scale == 1.0 ? src[i] : static_cast<float>(static_cast<double>(src[i]) * scale);
      std::memcpy(dst + 4 * i, &v, 4);
      const auto c = static_cast<std::size_t>(i % 3);
      lo[c] = std::min(lo[c], v);
      hi[c] = std::max(hi[c], v);
    }
    tinygltf::Accessor a;
    a.bufferView = view;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.count = static_cast<std::size_t>(count);
    a.type = TINYGLTF_TYPE_VEC3;
    if (bounds) {
      a.minValues = {lo[0], lo[1], lo[2]};
      a.maxValues = {hi[0], hi[1], hi[2]};
    }
    model_.accessors.push_back(std::move(a));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  /// A FLOAT VEC3 accessor of zeros with no bufferView (glTF 2.0 §3.6.2, accessors: "When accessor.bufferView
  /// is undefined, the accessor MUST be initialized with zeros"): it costs no bytes in the buffer.
  int add_zero_vec3(Eigen::Index count, bool bounds) {
    tinygltf::Accessor a;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.count = static_cast<std::size_t>(count);
    a.type = TINYGLTF_TYPE_VEC3;
    if (bounds) {
      a.minValues = {0.0, 0.0, 0.0};
      a.maxValues = {0.0, 0.0, 0.0};
    }
    model_.accessors.push_back(std::move(a));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  /// UNSIGNED_INT SCALAR indices (ELEMENT_ARRAY_BUFFER).
  int add_indices(const std::vector<std::uint32_t>& indices) {
    auto& data = model_.buffers[0].data;
    const std::size_t bytes = indices.size() * sizeof(std::uint32_t);
    const int view = add_view(bytes, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    const std::size_t start = data.size();
    data.resize(start + bytes);
    for (std::size_t i = 0; i < indices.size(); ++i) {
      const std::uint32_t v = indices[i];
      for (std::size_t b = 0; b < 4; ++b) data[start + 4 * i + b] = static_cast<std::uint8_t>(v >> (8 * b));
    }
    tinygltf::Accessor a;
    a.bufferView = view;
    a.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    a.count = indices.size();
    a.type = TINYGLTF_TYPE_SCALAR;
    model_.accessors.push_back(std::move(a));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  /// One mesh with `primitive`, one node and one scene referencing it.
  void set_mesh(tinygltf::Primitive primitive, std::vector<double> weights, const std::string& name) {
    tinygltf::Mesh mesh;
    mesh.name = name;
    mesh.primitives.push_back(std::move(primitive));
    mesh.weights = std::move(weights);
    model_.meshes.push_back(std::move(mesh));
    tinygltf::Node node;
    node.name = name;
    node.mesh = 0;
    model_.nodes.push_back(std::move(node));
    tinygltf::Scene scene;
    scene.nodes = {0};
    model_.scenes.push_back(std::move(scene));
    model_.defaultScene = 0;
  }

  /// The GLB bytes (binary, the buffer embedded as the BIN chunk). Releases the buffer.
  /// `json_headroom`: bytes to reserve beyond tinygltf's output for JSON added afterwards.
  StatusOr<std::vector<std::uint8_t>> write(std::size_t json_headroom = 0) {
    VectorStreamBuf sink;
    // tinygltf's own JSON takes about 200 bytes per accessor.
    sink.bytes.reserve(model_.buffers[0].data.size() + 65536 + 256 * model_.accessors.size() + json_headroom);
    bool ok = false;
#if defined(__cpp_exceptions)
    try {
#endif
      std::ostream os(&sink);
      tinygltf::TinyGLTF gltf;
      ok = gltf.WriteGltfSceneToStream(&model_, os, /*prettyPrint=*/false, /*writeBinary=*/true);
#if defined(__cpp_exceptions)
    } catch (const std::exception& e) {
      return internal_error(std::string("writing the GLB failed: ") + e.what());
    }
#endif
    std::vector<std::uint8_t>().swap(model_.buffers[0].data);
    if (!ok) return internal_error("tinygltf could not write the GLB");
    return std::move(sink.bytes);
  }

 private:
  int add_view(std::size_t bytes, int target) {
    auto& data = model_.buffers[0].data;
    data.resize((data.size() + 3) / 4 * 4, 0);  // 4-byte alignment (always already true: floats, uint32)
    tinygltf::BufferView v;
    v.buffer = 0;
    v.byteOffset = data.size();
    v.byteLength = bytes;
    v.target = target;
    model_.bufferViews.push_back(std::move(v));
    return static_cast<int>(model_.bufferViews.size() - 1);
  }

  tinygltf::Model model_;
};

/// Re-serialises the JSON chunk of a GLB after `edit`, in place: the BIN chunk moves within the
/// vector's capacity (GltfWriter reserves room), so no second copy of the binary data is allocated.
template <typename Edit>
StatusOr<std::vector<std::uint8_t>> edit_glb_json(std::vector<std::uint8_t> glb, Edit edit) {
  std::size_t old_length = 0;
  std::string text;
  {
    RMORPH_ASSIGN_OR_RETURN(const Source src, split_glb(glb));
    if (src.whole.size() != glb.size()) return internal_error("tinygltf wrote an inconsistent GLB");
    old_length = src.json_text.size();
    json doc = json::parse(src.json_text.begin(), src.json_text.end(), nullptr, /*allow_exceptions=*/false);
    if (doc.is_discarded() || !doc.is_object()) return internal_error("tinygltf wrote a JSON chunk that won't parse");
    edit(doc);
    text = doc.dump(-1, ' ', false, json::error_handler_t::replace);
  }
  text.resize((text.size() + 3) / 4 * 4, ' ');
  const std::uint64_t total = glb.size() - old_length + text.size();
  if (total > std::numeric_limits<std::uint32_t>::max()) {
    return invalid_argument("the model is too large for a GLB file (4 GiB at most)");
  }
  const auto json_begin = glb.begin() + 20;
  if (text.size() > old_length) {
    glb.insert(json_begin + static_cast<std::ptrdiff_t>(old_length), text.size() - old_length, std::uint8_t{' '});
  } else {
    glb.erase(json_begin + static_cast<std::ptrdiff_t>(text.size()),
              json_begin + static_cast<std::ptrdiff_t>(old_length));
  }
  std::memcpy(glb.data() + 20, text.data(), text.size());
  for (int i = 0; i < 4; ++i) {
    glb[8 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>((total >> (8 * i)) & 0xFFu);
    glb[12 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>((text.size() >> (8 * i)) & 0xFFu);
  }
  return glb;
}

json rmorph_part(const model::LinearModel& m) {
  json part = json::object();
  part["components"] = static_cast<std::int64_t>(m.components());
  part["sigma2"] = m.sigma2;
  json w = json::array();
  for (Eigen::Index i = 0; i < m.w.size(); ++i) w.push_back(m.w[i]);
  part["w"] = std::move(w);
  return part;
}

// ------------------------------------------------------------------------------------------------
// Reading: the rmorph header (asset.extras.rmorph)

struct PartHeader {
  std::int64_t components = 0;
  double sigma2 = 0.0;
  std::vector<double> w;
};

struct Header {
  std::string unit;
  double meters_per_unit = 0.0;
  std::int64_t vertices = 0;
  std::int64_t triangles = 0;
  std::int64_t examples = 0;
  std::string generator;
  PartHeader shape;
  PartHeader texture;
};

Status non_negative_int(const json& o, const char* key, const std::string& path, std::int64_t* out) {
  const json* j = member(o, key);
  if (j == nullptr) return invalid_data(path + "." + key + " is missing");
  const auto v = as_int(j);
  if (!v || *v < 0) return invalid_data(path + "." + key + " is " + describe(*j) + ", expected a non-negative integer");
  *out = *v;
  return ok_status();
}

Status parse_part(const json& rm, const char* key, PartHeader* out) {
  const std::string path = std::string("asset.extras.rmorph.") + key;
  const json* p = member(rm, key);
  if (p == nullptr) return invalid_data(path + " is missing");
  if (!p->is_object()) return invalid_data(path + " is " + describe(*p) + ", expected an object");
  RMORPH_RETURN_IF_ERROR(non_negative_int(*p, "components", path, &out->components));
  const json* s2 = member(*p, "sigma2");
  if (s2 == nullptr) return invalid_data(path + ".sigma2 is missing");
  if (!s2->is_number() || !std::isfinite(s2->get<double>()) || s2->get<double>() < 0.0) {
    return invalid_data(path + ".sigma2 is " + describe(*s2) + ", expected a finite number >= 0");
  }
  out->sigma2 = s2->get<double>();
  const json* w = member(*p, "w");
  if (w == nullptr) return invalid_data(path + ".w is missing");
  if (!w->is_array()) return invalid_data(path + ".w is " + describe(*w) + ", expected an array of numbers");
  if (static_cast<std::int64_t>(w->size()) != out->components) {
    return invalid_data(path + ".w has " + num(std::uint64_t{w->size()}) + " values but components is " +
                        num(out->components));
  }
  out->w.reserve(w->size());
  for (std::size_t i = 0; i < w->size(); ++i) {
    const json& v = (*w)[i];
    if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < 0.0) {
      return invalid_data(path + ".w[" + num(std::uint64_t{i}) + "] is " + describe(v) +
                          ", expected a finite number >= 0");
    }
    out->w.push_back(v.get<double>());
  }
  return ok_status();
}

StatusOr<Header> parse_header(const json& doc) {
  if (!doc.is_object()) return invalid_data("the glTF JSON is not an object");
  const json* asset = member(doc, "asset");
  const json* extras = asset != nullptr ? member(*asset, "extras") : nullptr;
  const json* rm = extras != nullptr ? member(*extras, "rmorph") : nullptr;
  if (rm == nullptr) return invalid_data("not an rmorph model (no asset.extras.rmorph)");
  if (!rm->is_object()) return invalid_data("not an rmorph model (asset.extras.rmorph is not an object)");
  const json* format = member(*rm, "format");
  if (format == nullptr) return invalid_data("asset.extras.rmorph.format is missing");
  if (!format->is_string() || format->get<std::string>() != kFormatName) {
    return invalid_data("asset.extras.rmorph.format is " + describe(*format) + ", expected \"" + kFormatName + "\"");
  }
  const json* version = member(*rm, "version");
  if (version == nullptr) return invalid_data("asset.extras.rmorph.version is missing");
  const auto v = as_int(version);
  if (!v && version->is_number_unsigned()) {  // beyond int64: certainly newer
    return unsupported("model file version " + version->dump() + " is newer than this rmorph reads (" +
                       num(kModelFileVersion) + ")");
  }
  if (!v || *v < 1) {
    return invalid_data("asset.extras.rmorph.version is " + describe(*version) + ", expected an integer >= 1");
  }
  if (*v > kModelFileVersion) {
    return unsupported("model file version " + num(*v) + " is newer than this rmorph reads (" +
                       num(kModelFileVersion) + ")");
  }
  Header h;
  const json* unit = member(*rm, "unit");
  if (unit == nullptr) return invalid_data("asset.extras.rmorph.unit is missing");
  if (unit->is_string()) h.unit = unit->get<std::string>();
  h.meters_per_unit = unit->is_string() ? meters_per_unit(h.unit) : 0.0;
  if (h.meters_per_unit == 0.0) {
    return invalid_data("asset.extras.rmorph.unit is " + describe(*unit) + ", expected \"m\", \"cm\" or \"mm\"");
  }
  const std::string path = "asset.extras.rmorph";
  RMORPH_RETURN_IF_ERROR(non_negative_int(*rm, "vertices", path, &h.vertices));
  RMORPH_RETURN_IF_ERROR(non_negative_int(*rm, "triangles", path, &h.triangles));
  RMORPH_RETURN_IF_ERROR(non_negative_int(*rm, "examples", path, &h.examples));
  if (h.examples > std::numeric_limits<int>::max()) return invalid_data(path + ".examples is too large");
  if (const json* g = member(*rm, "generator"); g != nullptr) {
    if (!g->is_string()) return invalid_data(path + ".generator is " + describe(*g) + ", expected a string");
    h.generator = g->get<std::string>();
  }
  RMORPH_RETURN_IF_ERROR(parse_part(*rm, "shape", &h.shape));
  RMORPH_RETURN_IF_ERROR(parse_part(*rm, "texture", &h.texture));
  return h;
}

// ------------------------------------------------------------------------------------------------
// Reading: structural pre-check of what tinygltf 2.7 trusts

bool is_base64_char(std::uint8_t c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '+' || c == '/';
}

#ifdef RMORPH_HAVE_DRACO
/// Decodes the Draco payload once before tinygltf does, to refuse what tinygltf 2.7 would dereference
/// blindly: attribute ids the payload lacks (null attribute), more than 4 components, no faces.
Status precheck_draco_payload(std::span<const std::uint8_t> payload, const json& attributes, bool has_indices,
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

Status precheck_structure(const json& doc, const Source& src) {
  for (const json& e : array_or_empty(doc, "extensionsRequired")) {
    if (!e.is_string()) continue;
    const std::string name = e.get<std::string>();
    if (name == kDraco) {
#ifndef RMORPH_HAVE_DRACO
      return unsupported(kNoDraco);
#endif
      continue;
    }
    return unsupported("the file requires the glTF extension " + name + ", which rmorph does not support");
  }

  // Buffers: byteLength >= 1 (schema minimum; tinygltf calls data.at(0) on an empty one).
  const json& buffers = array_or_empty(doc, "buffers");
  std::vector<std::uint64_t> buffer_lengths;
  std::vector<bool> buffer_in_bin;
  for (std::size_t i = 0; i < buffers.size(); ++i) {
    const std::string where = "buffer " + num(std::uint64_t{i});
    const auto len = as_int(member(buffers[i], "byteLength"));
    if (!len || *len < 1) return invalid_data(where + ": byteLength must be a positive integer");
    const json* uri = member(buffers[i], "uri");
    if (uri != nullptr && uri->is_string() && uri->get_ref<const std::string&>().rfind("data:", 0) != 0) {
      return unsupported(where + " refers to the external file " + describe(*uri) +
                         "; rmorph reads self-contained files only (GLB, or glTF with data URIs)");
    }
    const bool in_bin = src.binary && i == 0 && uri == nullptr;
    if (in_bin && (!src.has_bin || static_cast<std::uint64_t>(*len) > src.bin.size())) {
      return invalid_data(where + ": byteLength " + num(*len) + " exceeds the GLB binary chunk (" +
                          num(std::uint64_t{src.bin.size()}) + " bytes)");
    }
    buffer_lengths.push_back(static_cast<std::uint64_t>(*len));
    buffer_in_bin.push_back(in_bin);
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
      }
      const json& v = views[static_cast<std::size_t>(*view)];
      const auto b = static_cast<std::size_t>(*as_int(member(v, "buffer")));
      if (!buffer_in_bin[b]) {
        return unsupported(where + ": Draco-compressed data must be in the GLB binary chunk");
      }
      const json* off_json = member(v, "byteOffset");
      const auto off = static_cast<std::size_t>(off_json == nullptr ? 0 : *as_int(off_json));
      const auto len = static_cast<std::size_t>(*as_int(member(v, "byteLength")));
      RMORPH_RETURN_IF_ERROR(
          precheck_draco_payload(src.bin.subspan(off, len), *draco_attributes, index_accessor.has_value(), where));
#endif
    }
  }
  return ok_status();
}

bool ignore_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                  void*) {
  return true;  // rmorph never needs image pixels; the bytes stay undecoded
}

StatusOr<tinygltf::Model> load_with_tinygltf(const Source& src) {
  if (src.whole.size() > std::numeric_limits<unsigned int>::max()) return invalid_data("the file is larger than 4 GiB");
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&ignore_image, nullptr);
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

int component_size(int component_type) {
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

const char* type_name(int type) {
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
float component_value(const std::uint8_t* p, int component_type) {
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

std::uint32_t index_value(const std::uint8_t* p, int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return p[0];
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return static_cast<std::uint32_t>(p[0] | (p[1] << 8));
    default: return load_u32(p);
  }
}

/// Bounds-checked access to the loaded glTF's accessor data.
class AccessorReader {
 public:
  explicit AccessorReader(const tinygltf::Model& g) : g_(g) {}

  /// The bytes of bufferView `view` (checked against its buffer), or an error.
  StatusOr<std::span<const std::uint8_t>> view_bytes(int view, const std::string& what) const {
    if (view < 0 || static_cast<std::size_t>(view) >= g_.bufferViews.size()) {
      return invalid_data(what + " refers to bufferView " + num(view) + ", which does not exist");
    }
    const tinygltf::BufferView& v = g_.bufferViews[static_cast<std::size_t>(view)];
    if (v.buffer < 0 || static_cast<std::size_t>(v.buffer) >= g_.buffers.size()) {
      return invalid_data(what + ": bufferView " + num(view) + " refers to a buffer that does not exist");
    }
    const auto& data = g_.buffers[static_cast<std::size_t>(v.buffer)].data;
    if (v.byteOffset > data.size() || v.byteLength > data.size() - v.byteOffset) {
      return invalid_data(what + ": bufferView " + num(view) + " runs past the end of its buffer");
    }
    return std::span<const std::uint8_t>(data.data() + v.byteOffset, v.byteLength);
  }

  /// Accessor `index` as `count` 3-vectors into `out` (3·count floats). FLOAT or normalised 8/16-bit
  /// integer components; VEC3, or VEC4 (the 4th component dropped) when `allow_vec4`. An accessor
  /// without bufferView is zeros (plus its sparse values). Every value must be finite.
  /// `has_data` (optional) tells whether the accessor had a bufferView or sparse values.
  Status read_vec3(int index, Eigen::Index count, bool allow_vec4, float* out, const std::string& what,
                   bool* has_data = nullptr) const {
    if (index < 0 || static_cast<std::size_t>(index) >= g_.accessors.size()) {
      return invalid_data(what + " refers to accessor " + num(index) + ", which does not exist");
    }
    const tinygltf::Accessor& a = g_.accessors[static_cast<std::size_t>(index)];
    const std::string name = what + " (accessor " + num(index) + ")";
    int comps = 0;
    if (a.type == TINYGLTF_TYPE_VEC3) comps = 3;
    if (a.type == TINYGLTF_TYPE_VEC4 && allow_vec4) comps = 4;
    if (comps == 0) {
      return invalid_data(name + " is " + type_name(a.type) + ", expected VEC3" + (allow_vec4 ? " or VEC4" : ""));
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
    if (has_data != nullptr) *has_data = a.bufferView >= 0 || a.sparse.isSparse;
    if (a.bufferView < 0) {
      std::fill(out, out + 3 * n, 0.0f);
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
      for (std::size_t i = 0; i < n; ++i) {
        const std::uint8_t* p = base + i * stride;
        for (std::size_t c = 0; c < 3; ++c) {
          out[3 * i + c] = component_value(p + c * static_cast<std::size_t>(csize), a.componentType);
        }
      }
    }
    if (a.sparse.isSparse) RMORPH_RETURN_IF_ERROR(apply_sparse(a, n, comps, csize, out, name));
    for (std::size_t i = 0; i < 3 * n; ++i) {
      if (!std::isfinite(out[i])) {
        return invalid_data(name + ": vertex " + num(std::uint64_t{i / 3}) + " has " +
                            (std::isnan(out[i]) ? "a NaN" : "an infinite") + " value");
      }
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
  Status apply_sparse(const tinygltf::Accessor& a, std::size_t n, int comps, int csize, float* out,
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
      for (std::size_t c = 0; c < 3; ++c) {
        out[3 * i + c] = component_value(vp + s * elem + c * static_cast<std::size_t>(csize), a.componentType);
      }
    }
    return ok_status();
  }

  const tinygltf::Model& g_;
};

int attribute(const std::map<std::string, int>& attributes, const char* name) {
  const auto it = attributes.find(name);
  return it == attributes.end() ? -1 : it->second;
}

std::string target_name(bool shape, Eigen::Index j) {
  return std::string(shape ? "shape_" : "texture_") + std::to_string(j);
}

/// Reads one morph target's attribute into `column`, which must carry data (`required`) or be zero.
Status read_target_attribute(const AccessorReader& reader, const std::map<std::string, int>& target,
                             const char* semantic, bool required, Eigen::Index n, std::size_t t,
                             const std::string& label, float* column, std::vector<float>* scratch) {
  const std::string what = "morph target " + num(std::uint64_t{t}) + " (" + label + ") " + semantic;
  const int acc = attribute(target, semantic);
  if (acc < 0) {
    if (required) return invalid_data("morph target " + num(std::uint64_t{t}) + " (" + label + ") has no " + semantic);
    return ok_status();
  }
  const bool is_color = std::strcmp(semantic, "COLOR_0") == 0;
  if (required) return reader.read_vec3(acc, n, is_color, column, what);
  scratch->resize(static_cast<std::size_t>(3 * n));
  bool has_data = false;
  RMORPH_RETURN_IF_ERROR(reader.read_vec3(acc, n, is_color, scratch->data(), what, &has_data));
  if (has_data && std::any_of(scratch->begin(), scratch->end(), [](float v) { return v != 0.0f; })) {
    return invalid_data(what + " is not zero; an rmorph " + (label.rfind("shape", 0) == 0 ? "shape" : "texture") +
                        " target moves only " + (label.rfind("shape", 0) == 0 ? "POSITION" : "COLOR_0"));
  }
  return ok_status();
}

StatusOr<model::MorphableModel> extract_model(const tinygltf::Model& g, const Header& h, std::size_t file_size) {
  if (g.meshes.size() != 1) return invalid_data("expected one mesh, found " + num(std::uint64_t{g.meshes.size()}));
  const tinygltf::Mesh& mesh = g.meshes[0];
  if (mesh.primitives.size() != 1) {
    return invalid_data("the mesh has " + num(std::uint64_t{mesh.primitives.size()}) + " primitives, expected 1");
  }
  const tinygltf::Primitive& prim = mesh.primitives[0];
  if (prim.mode != TINYGLTF_MODE_TRIANGLES) {
    return invalid_data("the primitive is not a triangle list (mode " + num(prim.mode) + ")");
  }
  const int pos_acc = attribute(prim.attributes, "POSITION");
  if (pos_acc < 0 || static_cast<std::size_t>(pos_acc) >= g.accessors.size()) {
    return invalid_data("the primitive has no POSITION attribute");
  }
  if (prim.extensions.count(kDraco) != 0 && g.accessors[static_cast<std::size_t>(pos_acc)].bufferView < 0) {
    return invalid_data("the Draco-compressed mesh could not be decoded");
  }
  const std::size_t count = g.accessors[static_cast<std::size_t>(pos_acc)].count;
  if (count == 0) return invalid_data("POSITION has no vertices");
  if (count != static_cast<std::uint64_t>(h.vertices)) {
    return invalid_data("asset.extras.rmorph.vertices is " + num(h.vertices) + " but POSITION has " +
                        num(std::uint64_t{count}) + " vertices");
  }
  const auto n = static_cast<Eigen::Index>(count);
  const int color_acc = attribute(prim.attributes, "COLOR_0");
  const bool textured = color_acc >= 0;
  const std::size_t k = prim.targets.size();
  const auto ks = static_cast<std::size_t>(h.shape.components);
  const auto kt = static_cast<std::size_t>(h.texture.components);
  if (ks + kt != k) {
    return invalid_data("asset.extras.rmorph has " + num(h.shape.components) + " shape and " +
                        num(h.texture.components) + " texture components but the mesh has " +
                        num(std::uint64_t{k}) + " morph targets");
  }
  if (kt > 0 && !textured) {
    return invalid_data("asset.extras.rmorph has " + num(h.texture.components) +
                        " texture components but the primitive has no COLOR_0");
  }
  // Refuse counts that would allocate far more than the file holds (zero accessors are free in a file).
  const double columns = 1.0 + static_cast<double>(ks) + (textured ? 1.0 + static_cast<double>(kt) : 0.0);
  const double dense_bytes = 12.0 * static_cast<double>(n) * columns;
  if (dense_bytes > 16.0 * static_cast<double>(file_size) + 64.0 * 1024 * 1024) {
    return invalid_data("the model would need " + num(std::uint64_t(dense_bytes / 1e6)) +
                        " MB, far more than the file's " +
                        num(std::uint64_t{file_size}) + " bytes hold");
  }

  const AccessorReader reader(g);
  model::MorphableModel m;
  m.unit = h.unit;
  m.num_examples = static_cast<int>(h.examples);
  m.generator = h.generator;
  auto to_unit = [&](float* p, Eigen::Index size) {
    if (h.meters_per_unit == 1.0) return;
    for (Eigen::Index i = 0; i < size; ++i) p[i] = static_cast<float>(static_cast<double>(p[i]) / h.meters_per_unit);
  };

  m.shape.mean.resize(3 * n);
  RMORPH_RETURN_IF_ERROR(reader.read_vec3(pos_acc, n, false, m.shape.mean.data(), "POSITION"));
  to_unit(m.shape.mean.data(), 3 * n);
  if (textured) {
    m.texture.mean.resize(3 * n);
    RMORPH_RETURN_IF_ERROR(reader.read_vec3(color_acc, n, true, m.texture.mean.data(), "COLOR_0"));
  }
  if (prim.indices >= 0) {
    RMORPH_RETURN_IF_ERROR(reader.read_triangles(prim.indices, n, &m.triangles));
  } else {
    if (n % 3 != 0) {
      return invalid_data("the primitive has no indices and " + num(std::int64_t{n}) + " vertices, not a multiple of 3");
    }
    m.triangles.resize(3, n / 3);
    for (Eigen::Index i = 0; i < n; ++i) m.triangles(i % 3, i / 3) = static_cast<std::int32_t>(i);
  }
  if (m.triangles.cols() != h.triangles) {
    return invalid_data("asset.extras.rmorph.triangles is " + num(h.triangles) + " but the indices make " +
                        num(std::int64_t{m.triangles.cols()}) + " triangles");
  }

  std::vector<float> scratch;
  m.shape.basis.resize(3 * n, static_cast<Eigen::Index>(ks));
  for (std::size_t j = 0; j < ks; ++j) {
    const auto& target = prim.targets[j];
    const std::string label = target_name(true, static_cast<Eigen::Index>(j));
    float* column = m.shape.basis.col(static_cast<Eigen::Index>(j)).data();
    RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "POSITION", true, n, j, label, column, &scratch));
    to_unit(column, 3 * n);
    RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "COLOR_0", false, n, j, label, nullptr, &scratch));
  }
  m.texture.basis.resize(textured ? 3 * n : 0, static_cast<Eigen::Index>(kt));
  for (std::size_t j = 0; j < kt; ++j) {
    const std::size_t t = ks + j;
    const auto& target = prim.targets[t];
    const std::string label = target_name(false, static_cast<Eigen::Index>(j));
    float* column = m.texture.basis.col(static_cast<Eigen::Index>(j)).data();
    RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "COLOR_0", true, n, t, label, column, &scratch));
    RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "POSITION", false, n, t, label, nullptr, &scratch));
  }
  m.shape.w = Eigen::Map<const VectorXd>(h.shape.w.data(), static_cast<Eigen::Index>(h.shape.w.size()));
  m.shape.sigma2 = h.shape.sigma2;
  m.texture.w = Eigen::Map<const VectorXd>(h.texture.w.data(), static_cast<Eigen::Index>(h.texture.w.size()));
  m.texture.sigma2 = h.texture.sigma2;

  mesh::Mesh mean;
  mean.positions = Eigen::Map<const Matrix3Xf>(m.shape.mean.data(), 3, n);
  mean.triangles = m.triangles;
  RMORPH_RETURN_IF_ERROR(mesh::validate(mean));
  const Status valid = m.check();
  if (!valid.ok()) return invalid_data(valid.message());
  return m;
}

/// GLB lengths are 32-bit; `bytes` is the binary chunk plus a margin for the JSON.
Status check_glb_size(std::uint64_t bytes) {
  constexpr std::uint64_t kLimit = std::numeric_limits<std::uint32_t>::max() - (std::uint64_t{1} << 24);
  if (bytes > kLimit || bytes > std::numeric_limits<std::size_t>::max() / 2) {
    return invalid_argument("the data (" + num(bytes) + " bytes) is too large for a GLB file (4 GiB at most)");
  }
  return ok_status();
}

/// Replaces the non-finite columns of `m` (missing vertices) by `fill`.
void fill_non_finite(Matrix3Xf* m, const Vector3f& fill) {
  for (Eigen::Index i = 0; i < m->cols(); ++i) {
    if (!m->col(i).allFinite()) m->col(i) = fill;
  }
}

}  // namespace

// ------------------------------------------------------------------------------------------------

double meters_per_unit(const std::string& unit) {
  if (unit == "m") return 1.0;
  if (unit == "cm") return 0.01;
  if (unit == "mm") return 0.001;
  return 0.0;
}

StatusOr<std::vector<std::uint8_t>> model_to_glb(const model::MorphableModel& model) {
  const double mpu = meters_per_unit(model.unit);
  if (mpu == 0.0) return invalid_argument("model unit \"" + model.unit + "\" is not one of \"m\", \"cm\", \"mm\"");
  const Status valid = model.check();
  if (!valid.ok()) return invalid_argument("invalid model: " + valid.message());
  if (model.num_examples < 0) return invalid_argument("invalid model: num_examples is negative");
  const Eigen::Index n = model.num_vertices();
  const bool textured = model.has_texture();
  const Eigen::Index ks = model.shape.components();
  const Eigen::Index kt = textured ? model.texture.components() : 0;

  const std::uint64_t reserve =
      12 * static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(1 + ks + (textured ? 1 + kt : 0)) +
      12 * static_cast<std::uint64_t>(model.triangles.cols());
  RMORPH_RETURN_IF_ERROR(check_glb_size(reserve + 256 * static_cast<std::uint64_t>(ks + kt)));
  GltfWriter w(static_cast<std::size_t>(reserve));
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.attributes["POSITION"] = w.add_vec3(model.shape.mean.data(), n, mpu, true);
  if (textured) prim.attributes["COLOR_0"] = w.add_vec3(model.texture.mean.data(), n, 1.0, false);
  std::vector<std::uint32_t> indices(static_cast<std::size_t>(model.triangles.size()));
  for (Eigen::Index i = 0; i < model.triangles.size(); ++i) {
    indices[static_cast<std::size_t>(i)] = static_cast<std::uint32_t>(model.triangles.data()[i]);
  }
  prim.indices = w.add_indices(indices);
  // Every target carries the same attribute set (see model_file.hpp): a shape target's COLOR_0 and a
  // texture target's POSITION are one shared zero accessor each.
  const int zero_color = textured && ks > 0 ? w.add_zero_vec3(n, false) : -1;
  const int zero_position = kt > 0 ? w.add_zero_vec3(n, true) : -1;
  json names = json::array();
  for (Eigen::Index j = 0; j < ks; ++j) {
    std::map<std::string, int> target;
    target["POSITION"] = w.add_vec3(model.shape.basis.col(j).data(), n, mpu, true);
    if (textured) target["COLOR_0"] = zero_color;
    prim.targets.push_back(std::move(target));
    names.push_back(target_name(true, j));
  }
  for (Eigen::Index j = 0; j < kt; ++j) {
    std::map<std::string, int> target;
    target["POSITION"] = zero_position;
    target["COLOR_0"] = w.add_vec3(model.texture.basis.col(j).data(), n, 1.0, false);
    prim.targets.push_back(std::move(target));
    names.push_back(target_name(false, j));
  }
  w.set_mesh(std::move(prim), std::vector<double>(static_cast<std::size_t>(ks + kt), 0.0), "rmorph_model");
  RMORPH_ASSIGN_OR_RETURN(std::vector<std::uint8_t> glb,
                          w.write(4096 + model.generator.size() + 64 * static_cast<std::size_t>(ks + kt)));

  json rm = json::object();
  rm["format"] = kFormatName;
  rm["version"] = kModelFileVersion;
  rm["unit"] = model.unit;
  rm["vertices"] = static_cast<std::int64_t>(n);
  rm["triangles"] = static_cast<std::int64_t>(model.triangles.cols());
  rm["examples"] = model.num_examples;
  rm["generator"] = model.generator;
  rm["shape"] = rmorph_part(model.shape);
  model::LinearModel no_texture;
  rm["texture"] = rmorph_part(textured ? model.texture : no_texture);
  return edit_glb_json(std::move(glb), [&](json& doc) {
    doc["asset"]["extras"]["rmorph"] = std::move(rm);
    doc["meshes"][0]["extras"]["targetNames"] = std::move(names);
  });
}

StatusOr<model::MorphableModel> model_from_glb(std::span<const std::uint8_t> bytes, const std::string& name) {
  if (bytes.empty()) return invalid_data(name + ": empty file");
  auto parsed = [&]() -> StatusOr<model::MorphableModel> {
    RMORPH_ASSIGN_OR_RETURN(const Source src, split_source(bytes));
    RMORPH_RETURN_IF_ERROR(check_json_depth(src.json_text));
    const json doc = json::parse(src.json_text.begin(), src.json_text.end(), nullptr, /*allow_exceptions=*/false);
    if (doc.is_discarded()) {
      return invalid_data(src.binary ? "the GLB's JSON chunk is not valid JSON" : "not valid glTF JSON");
    }
    RMORPH_ASSIGN_OR_RETURN(const Header header, parse_header(doc));
    RMORPH_RETURN_IF_ERROR(precheck_structure(doc, src));
    RMORPH_ASSIGN_OR_RETURN(const tinygltf::Model gm, load_with_tinygltf(src));
    return extract_model(gm, header, src.whole.size());
  }();
  if (!parsed.ok()) return parsed.status().with_context(name);
  return parsed;
}

Status write_model(const std::string& path, const model::MorphableModel& model) {
  auto glb = model_to_glb(model);
  if (!glb.ok()) return glb.status().with_context(file_name(path));
  return write_file_atomic(path, std::span<const std::uint8_t>(glb->data(), glb->size()));
}

StatusOr<model::MorphableModel> read_model(const std::string& path) {
  RMORPH_ASSIGN_OR_RETURN(const auto bytes, read_file(path));
  return model_from_glb(bytes, file_name(path));
}

StatusOr<std::vector<std::uint8_t>> mesh_to_glb(const mesh::Mesh& mesh, double meters_per_unit) {
  if (!std::isfinite(meters_per_unit) || meters_per_unit <= 0.0) {
    return invalid_argument("meters_per_unit must be a finite number > 0, got " + num(meters_per_unit));
  }
  RMORPH_RETURN_IF_ERROR(mesh::validate(mesh));
  const Eigen::Index n = mesh.num_vertices();

  // Positions in metres; a missing vertex with no finite position takes an observed vertex's place
  // (it is referenced by no triangle, but glTF accessors must be finite).
  Matrix3Xf positions = (mesh.positions.cast<double>() * meters_per_unit).cast<float>();
  for (Eigen::Index i = 0; i < n; ++i) {
    if (mesh.is_valid(i) && !positions.col(i).allFinite()) {
      return invalid_argument("vertex " + std::to_string(i) + " is not finite once scaled to metres");
    }
  }
  Vector3f fill = Vector3f::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    if (mesh.is_valid(i)) {
      fill = positions.col(i);
      break;
    }
  }
  fill_non_finite(&positions, fill);

  Matrix3Xf normals = mesh::vertex_normals(mesh);
  for (Eigen::Index i = 0; i < n; ++i) {
    const float len = normals.col(i).norm();
    if (!(len > 0.5f) || !normals.col(i).allFinite()) {
      normals.col(i) = Vector3f(0.0f, 0.0f, 1.0f);  // the validator requires unit normals
    } else {
      normals.col(i) /= len;
    }
  }

  std::vector<std::uint32_t> indices;
  indices.reserve(static_cast<std::size_t>(mesh.triangles.size()));
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    const auto a = mesh.triangles(0, t);
    const auto b = mesh.triangles(1, t);
    const auto c = mesh.triangles(2, t);
    if (!mesh.is_valid(a) || !mesh.is_valid(b) || !mesh.is_valid(c)) continue;
    indices.push_back(static_cast<std::uint32_t>(a));
    indices.push_back(static_cast<std::uint32_t>(b));
    indices.push_back(static_cast<std::uint32_t>(c));
  }

  const std::uint64_t reserve = 12 * static_cast<std::uint64_t>(n) * (mesh.has_colors() ? 3 : 2) + 4 * indices.size();
  RMORPH_RETURN_IF_ERROR(check_glb_size(reserve));
  GltfWriter w(static_cast<std::size_t>(reserve));
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = w.add_vec3(positions.data(), n, 1.0, true);
  prim.attributes["NORMAL"] = w.add_vec3(normals.data(), n, 1.0, false);
  if (mesh.has_colors()) {
    Matrix3Xf colors = mesh.colors;
    fill_non_finite(&colors, Vector3f::Zero());
    colors = colors.cwiseMax(0.0f).cwiseMin(1.0f);
    prim.attributes["COLOR_0"] = w.add_vec3(colors.data(), n, 1.0, false);
  }
  if (indices.empty()) {
    prim.mode = TINYGLTF_MODE_POINTS;  // every triangle touches a missing vertex: the points remain
  } else {
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    prim.indices = w.add_indices(indices);
  }
  w.set_mesh(std::move(prim), {}, "rmorph_mesh");
  return w.write();
}

Status write_mesh_glb(const std::string& path, const mesh::Mesh& mesh, double meters_per_unit) {
  auto glb = mesh_to_glb(mesh, meters_per_unit);
  if (!glb.ok()) return glb.status().with_context(file_name(path));
  return write_file_atomic(path, std::span<const std::uint8_t>(glb->data(), glb->size()));
}

}  // namespace rmorph::io
