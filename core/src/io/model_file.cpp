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
#include <tuple>
#include <utility>
#include <vector>

#include "gltf_common.hpp"

#ifdef RMORPH_HAVE_DRACO
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#endif

#include "gltf_meshopt.hpp"
#include "image_decode.hpp"
#include "meshopt.hpp"
#include "rmorph/io/file.hpp"

namespace rmorph::io {

namespace {

using namespace gltf_detail;  // NOLINT(google-build-using-namespace): this file is its main user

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

  /// `count` 3-vectors v times `scale` quantized to normalized SHORT VEC3 (KHR_mesh_quantization; each
  /// element padded to 8 bytes, byteStride 8): q = round(v / δ), δ = max(step, max |v| / 32767), stored
  /// as q / 32767 of s = 32767 δ. Returns the accessor and s; min/max are the integers q (POSITION
  /// targets need them).
  std::pair<int, double> add_int16_vec3(const float* src, Eigen::Index count, double scale, double step, int min_bits) {
    double largest = 0.0;
    for (Eigen::Index i = 0; i < 3 * count; ++i) largest = std::max(largest, std::abs(static_cast<double>(src[i]) * scale));
    double delta = std::min(std::max(step, largest / 32767.0), largest / static_cast<double>((1 << min_bits) - 1));
    if (!(delta > 0)) delta = 1.0 / 32767.0;  // an all-zero column
    const double s = 32767.0 * delta;
    auto& data = model_.buffers[0].data;
    const std::size_t bytes = static_cast<std::size_t>(count) * 8;
    const int view = add_view(bytes, TINYGLTF_TARGET_ARRAY_BUFFER);
    model_.bufferViews[static_cast<std::size_t>(view)].byteStride = 8;
    const std::size_t start = data.size();
    data.resize(start + bytes, 0);
    std::int16_t lo[3] = {32767, 32767, 32767}, hi[3] = {-32767, -32767, -32767};
    for (Eigen::Index i = 0; i < count; ++i) {
      for (int c = 0; c < 3; ++c) {
        const double v = static_cast<double>(src[3 * i + c]) * scale / s;
        const auto q = static_cast<std::int16_t>(std::clamp(std::lround(v * 32767.0), -32767L, 32767L));
        const auto u = static_cast<std::uint16_t>(q);
        data[start + 8 * static_cast<std::size_t>(i) + 2 * static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(u & 0xFF);
        data[start + 8 * static_cast<std::size_t>(i) + 2 * static_cast<std::size_t>(c) + 1] = static_cast<std::uint8_t>(u >> 8);
        lo[c] = std::min(lo[c], q);
        hi[c] = std::max(hi[c], q);
      }
    }
    tinygltf::Accessor a;
    a.bufferView = view;
    a.componentType = TINYGLTF_COMPONENT_TYPE_SHORT;
    a.normalized = true;
    a.count = static_cast<std::size_t>(count);
    a.type = TINYGLTF_TYPE_VEC3;
    if (count == 0) lo[0] = lo[1] = lo[2] = hi[0] = hi[1] = hi[2] = 0;
    // KHR_mesh_quantization: min/max of a quantized accessor hold the stored integers.
    a.minValues = {static_cast<double>(lo[0]), static_cast<double>(lo[1]), static_cast<double>(lo[2])};
    a.maxValues = {static_cast<double>(hi[0]), static_cast<double>(hi[1]), static_cast<double>(hi[2])};
    model_.accessors.push_back(std::move(a));
    return {static_cast<int>(model_.accessors.size() - 1), s};
  }

  [[nodiscard]] int view_of(int accessor) const { return model_.accessors[static_cast<std::size_t>(accessor)].bufferView; }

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

  /// A FLOAT VEC3 accessor of `count` elements whose data lives elsewhere (in a Draco-compressed
  /// bufferView, KHR_draco_mesh_compression): no bufferView, min/max from `src` when `bounds`.
  int add_vec3_meta(const float* src, Eigen::Index count, bool bounds) {
    tinygltf::Accessor a;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.count = static_cast<std::size_t>(count);
    a.type = TINYGLTF_TYPE_VEC3;
    if (bounds) {
      double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                      std::numeric_limits<double>::infinity()};
      double hi[3] = {-lo[0], -lo[1], -lo[2]};
      for (Eigen::Index i = 0; i < 3 * count; ++i) {
        const auto c = static_cast<std::size_t>(i % 3);
        lo[c] = std::min(lo[c], static_cast<double>(src[i]));
        hi[c] = std::max(hi[c], static_cast<double>(src[i]));
      }
      a.minValues = {lo[0], lo[1], lo[2]};
      a.maxValues = {hi[0], hi[1], hi[2]};
    }
    model_.accessors.push_back(std::move(a));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  /// UNSIGNED_INT SCALAR indices without bufferView (Draco-compressed).
  int add_indices_meta(std::size_t count) {
    tinygltf::Accessor a;
    a.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    a.count = count;
    a.type = TINYGLTF_TYPE_SCALAR;
    model_.accessors.push_back(std::move(a));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  /// A bufferView holding `bytes` verbatim (no target), e.g. a Draco payload.
  int add_raw_view(const std::vector<std::uint8_t>& bytes) {
    const int view = add_view(bytes.size(), 0);
    auto& data = model_.buffers[0].data;
    data.insert(data.end(), bytes.begin(), bytes.end());
    return view;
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
    std::vector<tinygltf::Primitive> primitives;
    primitives.push_back(std::move(primitive));
    set_mesh(std::move(primitives), std::move(weights), name);
  }

  /// `count` 2-vectors (consecutive floats from `src`) as a FLOAT VEC2 accessor (texture coordinates).
  int add_vec2(const float* src, Eigen::Index count) {
    auto& data = model_.buffers[0].data;
    const std::size_t bytes = static_cast<std::size_t>(count) * 2 * sizeof(float);
    const int view = add_view(bytes, TINYGLTF_TARGET_ARRAY_BUFFER);
    const std::size_t start = data.size();
    data.resize(start + bytes);
    if (bytes > 0) std::memcpy(data.data() + start, src, bytes);
    tinygltf::Accessor a;
    a.bufferView = view;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.count = static_cast<std::size_t>(count);
    a.type = TINYGLTF_TYPE_VEC2;
    model_.accessors.push_back(std::move(a));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  /// A material whose base colour is the PNG `png` (embedded in a bufferView) times `factor`; returns
  /// its index. Sampler: linear filtering with mipmaps, repeat.
  int add_png_material(const std::vector<std::uint8_t>& png, const Vector3f& factor) {
    tinygltf::Image image;
    image.bufferView = add_raw_view(png);
    image.mimeType = "image/png";
    model_.images.push_back(std::move(image));
    if (model_.samplers.empty()) {
      tinygltf::Sampler sampler;
      sampler.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
      sampler.minFilter = TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR;
      model_.samplers.push_back(std::move(sampler));
    }
    tinygltf::Texture texture;
    texture.source = static_cast<int>(model_.images.size() - 1);
    texture.sampler = 0;
    model_.textures.push_back(std::move(texture));
    tinygltf::Material material;
    material.pbrMetallicRoughness.baseColorTexture.index = static_cast<int>(model_.textures.size() - 1);
    material.pbrMetallicRoughness.baseColorFactor = {factor[0], factor[1], factor[2], 1.0};
    material.pbrMetallicRoughness.metallicFactor = 0.0;
    material.doubleSided = true;
    model_.materials.push_back(std::move(material));
    return static_cast<int>(model_.materials.size() - 1);
  }

  void set_mesh(std::vector<tinygltf::Primitive> primitives, std::vector<double> weights, const std::string& name) {
    tinygltf::Mesh mesh;
    mesh.name = name;
    mesh.primitives = std::move(primitives);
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

// ------------------------------------------------------------------------------------------------
// Writing: KHR_draco_mesh_compression

/// One FLOAT VEC3 attribute to compress.
struct DracoInput {
  const char* semantic;  ///< glTF attribute name
  const float* data;     ///< 3·n floats
  bool bounds;           ///< min/max on the accessor (POSITION)
};

#ifdef RMORPH_HAVE_DRACO
draco::GeometryAttribute::Type draco_type(const std::string& semantic) {
  if (semantic == "POSITION") return draco::GeometryAttribute::POSITION;
  if (semantic == "NORMAL") return draco::GeometryAttribute::NORMAL;
  if (semantic == "COLOR_0") return draco::GeometryAttribute::COLOR;
  return draco::GeometryAttribute::GENERIC;
}

/// Encodes `n` points with `inputs` and the triangles `indices` as one Draco mesh. `ids` receives each
/// semantic's Draco attribute id. With `sequential` the point order is kept as it is; otherwise
/// Edgebreaker is tried and kept only when decoding it gives back n points and the same number of faces
/// (Edgebreaker drops unreferenced points and splits non-manifold ones, which would break accessors that
/// count n), else the sequential encoding is used.
StatusOr<std::vector<std::uint8_t>> draco_encode(Eigen::Index n, const std::vector<DracoInput>& inputs,
                                                 const std::vector<std::uint32_t>& indices,
                                                 const GlbWriteOptions& options, bool sequential,
                                                 std::map<std::string, int>* ids) {
  draco::Mesh dm;
  dm.set_num_points(static_cast<std::uint32_t>(n));
  const std::size_t faces = indices.size() / 3;
  dm.SetNumFaces(faces);
  for (std::size_t f = 0; f < faces; ++f) {
    draco::Mesh::Face face;
    for (int c = 0; c < 3; ++c) face[c] = draco::PointIndex(indices[3 * f + static_cast<std::size_t>(c)]);
    dm.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(f)), face);
  }
  ids->clear();
  for (const DracoInput& in : inputs) {
    draco::GeometryAttribute ga;
    ga.Init(draco_type(in.semantic), nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
    const int id = dm.AddAttribute(ga, /*identity_mapping=*/true, static_cast<std::uint32_t>(n));
    draco::PointAttribute* pa = dm.attribute(id);
    for (Eigen::Index i = 0; i < n; ++i) {
      pa->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(i)), in.data + 3 * i);
    }
    (*ids)[in.semantic] = static_cast<int>(pa->unique_id());
  }
  const auto encode = [&](bool seq) -> StatusOr<std::vector<std::uint8_t>> {
    draco::Encoder enc;
    enc.SetAttributeQuantization(draco::GeometryAttribute::POSITION, options.position_bits);
    enc.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, options.normal_bits);
    enc.SetAttributeQuantization(draco::GeometryAttribute::COLOR, options.color_bits);
    const int speed = 10 - std::clamp(options.compression_level, 0, 10);
    enc.SetSpeedOptions(speed, speed);
    enc.SetEncodingMethod(seq ? draco::MESH_SEQUENTIAL_ENCODING : draco::MESH_EDGEBREAKER_ENCODING);
    draco::EncoderBuffer buffer;
    const draco::Status st = enc.EncodeMeshToBuffer(dm, &buffer);
    if (!st.ok()) return internal_error("Draco encoding failed: " + st.error_msg_string());
    return std::vector<std::uint8_t>(reinterpret_cast<const std::uint8_t*>(buffer.data()),
                                     reinterpret_cast<const std::uint8_t*>(buffer.data()) + buffer.size());
  };
  const auto decodes_whole = [&](const std::vector<std::uint8_t>& bytes) {
    draco::DecoderBuffer buffer;
    buffer.Init(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    draco::Decoder decoder;
    auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
    return decoded.ok() && decoded.value() != nullptr && decoded.value()->num_points() == static_cast<std::uint32_t>(n) &&
           decoded.value()->num_faces() == faces;
  };
  if (!sequential) {
    auto edgebreaker = encode(false);
    if (edgebreaker.ok() && decodes_whole(*edgebreaker)) return edgebreaker;
  }
  RMORPH_ASSIGN_OR_RETURN(auto bytes, encode(true));
  if (!decodes_whole(bytes)) return internal_error("the Draco encoding does not decode to the mesh it encodes");
  return bytes;
}
#endif

/// Makes `prim` a KHR_draco_mesh_compression primitive of `inputs` and `indices`: accessors without
/// bufferView (count, type, min/max), the payload in its own bufferView, the extension used and required.
Status add_draco_primitive(GltfWriter& w, tinygltf::Primitive* prim, Eigen::Index n,
                           const std::vector<DracoInput>& inputs, const std::vector<std::uint32_t>& indices,
                           const GlbWriteOptions& options, bool sequential) {
#ifdef RMORPH_HAVE_DRACO
  if (options.position_bits < 1 || options.position_bits > 30 || options.normal_bits < 1 || options.normal_bits > 30 ||
      options.color_bits < 1 || options.color_bits > 30) {
    return invalid_argument("Draco quantization bits must be in 1..30");
  }
  std::map<std::string, int> ids;
  RMORPH_ASSIGN_OR_RETURN(const auto payload, draco_encode(n, inputs, indices, options, sequential, &ids));
  for (const DracoInput& in : inputs) prim->attributes[in.semantic] = w.add_vec3_meta(in.data, n, in.bounds);
  prim->indices = w.add_indices_meta(indices.size());
  tinygltf::Value::Object attributes;
  for (const auto& [semantic, id] : ids) attributes[semantic] = tinygltf::Value(id);
  tinygltf::Value::Object ext;
  ext["bufferView"] = tinygltf::Value(w.add_raw_view(payload));
  ext["attributes"] = tinygltf::Value(attributes);
  prim->extensions[kDraco] = tinygltf::Value(ext);
  auto& model = w.model();
  if (std::find(model.extensionsUsed.begin(), model.extensionsUsed.end(), kDraco) == model.extensionsUsed.end()) {
    model.extensionsUsed.emplace_back(kDraco);
    model.extensionsRequired.emplace_back(kDraco);
  }
  return ok_status();
#else
  (void)w, (void)prim, (void)n, (void)inputs, (void)indices, (void)options, (void)sequential;
  return unsupported("Draco compression is not available in this build (the Emscripten build has no Draco encoder)");
#endif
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
  std::vector<double> target_scale;  ///< empty: 1 for every target (float storage)
};

struct Header {
  int version = 0;  ///< asset.extras.rmorph.version of the file
  std::string unit;
  double meters_per_unit = 0.0;
  std::int64_t vertices = 0;
  std::int64_t triangles = 0;
  std::int64_t examples = 0;
  std::string generator;
  PartHeader shape;
  PartHeader texture;
  std::optional<PartHeader> expression;  ///< version 2: present when the model has an expression part
  std::vector<model::Landmark> landmarks;
  model::TrainingExamples training;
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
  if (const json* ts = member(*p, "target_scale"); ts != nullptr) {
    // One per target of this part: k, plus the expression mean's for the expression part.
    const std::size_t want = static_cast<std::size_t>(out->components) + (std::strcmp(key, "expression") == 0 ? 1 : 0);
    if (!ts->is_array() || ts->size() != want) {
      return invalid_data(path + ".target_scale must be an array of " + num(std::uint64_t{want}) + " numbers");
    }
    for (std::size_t i = 0; i < ts->size(); ++i) {
      const json& v = (*ts)[i];
      if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() <= 0.0) {
        return invalid_data(path + ".target_scale[" + num(std::uint64_t{i}) + "] is " + describe(v) +
                            ", expected a finite number > 0");
      }
      out->target_scale.push_back(v.get<double>());
    }
  }
  return ok_status();
}

/// asset.extras.rmorph.training (optional): {names: [string], alpha: [[k_s numbers]], beta: [[k_t numbers]]}.
Status parse_training(const json& tr, Header& h) {
  const std::string path = "asset.extras.rmorph.training";
  if (!tr.is_object()) return invalid_data(path + " is " + describe(tr) + ", expected an object");
  const json* names = member(tr, "names");
  if (names == nullptr || !names->is_array()) return invalid_data(path + ".names is missing or not an array");
  for (std::size_t i = 0; i < names->size(); ++i) {
    if (!(*names)[i].is_string()) {
      return invalid_data(path + ".names[" + num(std::uint64_t{i}) + "] is " + describe((*names)[i]) + ", expected a string");
    }
    h.training.names.push_back((*names)[i].get<std::string>());
  }
  const auto rows = [&](const char* key, std::int64_t length, std::vector<VectorXd>* out) -> Status {
    const json* a = member(tr, key);
    if (a == nullptr) return ok_status();
    const std::string at = path + "." + key;
    if (!a->is_array() || a->size() != names->size()) {
      return invalid_data(at + " must be an array of " + num(std::uint64_t{names->size()}) + " arrays (one per name)");
    }
    for (std::size_t i = 0; i < a->size(); ++i) {
      const json& row = (*a)[i];
      if (!row.is_array() || static_cast<std::int64_t>(row.size()) != length) {
        return invalid_data(at + "[" + num(std::uint64_t{i}) + "] must be an array of " + num(length) + " numbers");
      }
      VectorXd x(static_cast<Eigen::Index>(length));
      for (std::size_t j = 0; j < row.size(); ++j) {
        if (!row[j].is_number() || !std::isfinite(row[j].get<double>())) {
          return invalid_data(at + "[" + num(std::uint64_t{i}) + "][" + num(std::uint64_t{j}) + "] is " +
                              describe(row[j]) + ", expected a finite number");
        }
        x[static_cast<Eigen::Index>(j)] = row[j].get<double>();
      }
      out->push_back(std::move(x));
    }
    return ok_status();
  };
  if (member(tr, "alpha") == nullptr) return invalid_data(path + ".alpha is missing");
  RMORPH_RETURN_IF_ERROR(rows("alpha", h.shape.components, &h.training.alpha));
  RMORPH_RETURN_IF_ERROR(rows("beta", h.texture.components, &h.training.beta));
  return ok_status();
}

/// asset.extras.rmorph.landmarks (optional): [{name: string, point: [x, y, z]}], model unit.
Status parse_landmarks(const json& lm, Header& h) {
  const std::string path = "asset.extras.rmorph.landmarks";
  if (!lm.is_array()) return invalid_data(path + " is " + describe(lm) + ", expected an array");
  for (std::size_t i = 0; i < lm.size(); ++i) {
    const std::string at = path + "[" + num(std::uint64_t{i}) + "]";
    const json& e = lm[i];
    const json* name = e.is_object() ? member(e, "name") : nullptr;
    const json* point = e.is_object() ? member(e, "point") : nullptr;
    if (name == nullptr || !name->is_string() || name->get<std::string>().empty()) {
      return invalid_data(at + ".name is missing or not a non-empty string");
    }
    if (point == nullptr || !point->is_array() || point->size() != 3) {
      return invalid_data(at + ".point must be an array of 3 numbers");
    }
    model::Landmark l{name->get<std::string>(), Vector3d::Zero()};
    for (std::size_t j = 0; j < 3; ++j) {
      const json& v = (*point)[j];
      if (!v.is_number() || !std::isfinite(v.get<double>())) {
        return invalid_data(at + ".point[" + num(std::uint64_t{j}) + "] is " + describe(v) + ", expected a finite number");
      }
      l.point[static_cast<Eigen::Index>(j)] = v.get<double>();
    }
    h.landmarks.push_back(std::move(l));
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
  h.version = static_cast<int>(*v);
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
  if (member(*rm, "expression") != nullptr) {
    h.expression.emplace();
    RMORPH_RETURN_IF_ERROR(parse_part(*rm, "expression", &*h.expression));
  }
  if (const json* lm = member(*rm, "landmarks"); lm != nullptr) RMORPH_RETURN_IF_ERROR(parse_landmarks(*lm, h));
  if (const json* tr = member(*rm, "training"); tr != nullptr) RMORPH_RETURN_IF_ERROR(parse_training(*tr, h));
  return h;
}

/// The morph targets' parts, in file order: shape, expression (then its mean), texture.
enum class Part { kShape, kExpression, kTexture };

std::string target_name(Part part, Eigen::Index j) {
  switch (part) {
    case Part::kShape: return "shape_" + std::to_string(j);
    case Part::kExpression: return "expression_" + std::to_string(j);
    case Part::kTexture: break;
  }
  return "texture_" + std::to_string(j);
}
const char* const kExpressionMeanName = "expression_mean";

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
    return invalid_data(what + " is not zero; an rmorph " + label.substr(0, label.find('_')) +
                        " target moves only " + (is_color ? "POSITION" : "COLOR_0"));
  }
  return ok_status();
}

/// `bin0` (optional): buffer 0's bytes when `g` was loaded from glb_without_bin (`bin0_length` of them).
StatusOr<model::MorphableModel> extract_model(const tinygltf::Model& g, const Header& h, std::size_t file_size,
                                              std::optional<std::span<const std::uint8_t>> bin0 = std::nullopt,
                                              std::size_t bin0_length = 0) {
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
  // With an expression part: its k_e components, then its mean ē as one more target.
  const std::size_t ke = h.expression ? static_cast<std::size_t>(h.expression->components) : 0;
  const std::size_t ke_targets = h.expression ? ke + 1 : 0;
  if (ks + ke_targets + kt != k) {
    return invalid_data("asset.extras.rmorph has " + num(h.shape.components) + " shape, " +
                        (h.expression ? num(h.expression->components) + " expression (and its mean), " : "") +
                        num(h.texture.components) + " texture components but the mesh has " +
                        num(std::uint64_t{k}) + " morph targets");
  }
  if (kt > 0 && !textured) {
    return invalid_data("asset.extras.rmorph has " + num(h.texture.components) +
                        " texture components but the primitive has no COLOR_0");
  }
  // Refuse counts that would allocate far more than the file holds (zero accessors are free in a file).
  const double columns = 1.0 + static_cast<double>(ks + ke_targets) + (textured ? 1.0 + static_cast<double>(kt) : 0.0);
  const double dense_bytes = 12.0 * static_cast<double>(n) * columns;
  if (dense_bytes > 16.0 * static_cast<double>(file_size) + 64.0 * 1024 * 1024) {
    return invalid_data("the model would need " + num(std::uint64_t(dense_bytes / 1e6)) +
                        " MB, far more than the file's " +
                        num(std::uint64_t{file_size}) + " bytes hold");
  }

  const AccessorReader reader = bin0 ? AccessorReader(g, *bin0, bin0_length) : AccessorReader(g);
  model::MorphableModel m;
  m.unit = h.unit;
  m.num_examples = static_cast<int>(h.examples);
  m.generator = h.generator;
  m.training = h.training;
  m.landmarks = h.landmarks;
  // Quantized targets: the decoded values times the target's scale (model_file.hpp).
  const auto scale_column = [](float* p, Eigen::Index size, const std::vector<double>& scales, std::size_t j) {
    if (scales.empty()) return;
    const double s = scales[j];
    for (Eigen::Index i = 0; i < size; ++i) p[i] = static_cast<float>(static_cast<double>(p[i]) * s);
  };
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
    const std::string label = target_name(Part::kShape, static_cast<Eigen::Index>(j));
    float* column = m.shape.basis.col(static_cast<Eigen::Index>(j)).data();
    RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "POSITION", true, n, j, label, column, &scratch));
    scale_column(column, 3 * n, h.shape.target_scale, j);
    to_unit(column, 3 * n);
    RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "COLOR_0", false, n, j, label, nullptr, &scratch));
  }
  if (h.expression) {
    m.expression.basis.resize(3 * n, static_cast<Eigen::Index>(ke));
    m.expression.mean.resize(3 * n);
    for (std::size_t j = 0; j <= ke; ++j) {
      const std::size_t t = ks + j;
      const auto& target = prim.targets[t];
      const std::string label = j < ke ? target_name(Part::kExpression, static_cast<Eigen::Index>(j)) : kExpressionMeanName;
      float* column = j < ke ? m.expression.basis.col(static_cast<Eigen::Index>(j)).data() : m.expression.mean.data();
      RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "POSITION", true, n, t, label, column, &scratch));
      scale_column(column, 3 * n, h.expression->target_scale, j);
      to_unit(column, 3 * n);
      RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "COLOR_0", false, n, t, label, nullptr, &scratch));
    }
    m.expression.w = Eigen::Map<const VectorXd>(h.expression->w.data(), static_cast<Eigen::Index>(ke));
    m.expression.sigma2 = h.expression->sigma2;
  }
  m.texture.basis.resize(textured ? 3 * n : 0, static_cast<Eigen::Index>(kt));
  for (std::size_t j = 0; j < kt; ++j) {
    const std::size_t t = ks + ke_targets + j;
    const auto& target = prim.targets[t];
    const std::string label = target_name(Part::kTexture, static_cast<Eigen::Index>(j));
    float* column = m.texture.basis.col(static_cast<Eigen::Index>(j)).data();
    RMORPH_RETURN_IF_ERROR(read_target_attribute(reader, target, "COLOR_0", true, n, t, label, column, &scratch));
    scale_column(column, 3 * n, h.texture.target_scale, j);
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

StatusOr<std::vector<std::uint8_t>> model_to_glb(const model::MorphableModel& model, const GlbWriteOptions& options) {
  const double mpu = meters_per_unit(model.unit);
  if (mpu == 0.0) return invalid_argument("model unit \"" + model.unit + "\" is not one of \"m\", \"cm\", \"mm\"");
  if (!(options.quantization_step > 0) || !std::isfinite(options.quantization_step) ||
      !(options.color_quantization_step > 0) || !std::isfinite(options.color_quantization_step) ||
      options.quantization_min_bits < 8 || options.quantization_min_bits > 15) {
    return invalid_argument("quantization steps must be finite numbers > 0 and quantization_min_bits in 8..15");
  }
  const Status valid = model.check();
  if (!valid.ok()) return invalid_argument("invalid model: " + valid.message());
  if (model.num_examples < 0) return invalid_argument("invalid model: num_examples is negative");
  const Eigen::Index n = model.num_vertices();
  const bool textured = model.has_texture();
  const Eigen::Index ks = model.shape.components();
  const Eigen::Index kt = textured ? model.texture.components() : 0;
  const Eigen::Index ke_targets = model.has_expression() ? model.expression.components() + 1 : 0;

  const std::uint64_t reserve =
      12 * static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(1 + ks + ke_targets + (textured ? 1 + kt : 0)) +
      12 * static_cast<std::uint64_t>(model.triangles.cols());
  RMORPH_RETURN_IF_ERROR(check_glb_size(reserve + 256 * static_cast<std::uint64_t>(ks + ke_targets + kt)));
  GltfWriter w(static_cast<std::size_t>(reserve));
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  std::vector<std::uint32_t> indices(static_cast<std::size_t>(model.triangles.size()));
  for (Eigen::Index i = 0; i < model.triangles.size(); ++i) {
    indices[static_cast<std::size_t>(i)] = static_cast<std::uint32_t>(model.triangles.data()[i]);
  }
  if (options.draco) {
    // Sequential encoding keeps the vertex order, which the morph targets (plain accessors, as
    // KHR_draco_mesh_compression requires) index.
    std::vector<float> mean_m(static_cast<std::size_t>(3 * n));
    for (Eigen::Index i = 0; i < 3 * n; ++i) {
      mean_m[static_cast<std::size_t>(i)] = mpu == 1.0 ? model.shape.mean[i]
                                                       : static_cast<float>(static_cast<double>(model.shape.mean[i]) * mpu);
    }
    std::vector<DracoInput> inputs = {{"POSITION", mean_m.data(), true}};
    if (textured) inputs.push_back({"COLOR_0", model.texture.mean.data(), false});
    RMORPH_RETURN_IF_ERROR(add_draco_primitive(w, &prim, n, inputs, indices, options, /*sequential=*/true));
  } else {
    prim.attributes["POSITION"] = w.add_vec3(model.shape.mean.data(), n, mpu, true);
    if (textured) prim.attributes["COLOR_0"] = w.add_vec3(model.texture.mean.data(), n, 1.0, false);
    prim.indices = w.add_indices(indices);
  }
  // Every target carries the same attribute set (see model_file.hpp): a shape target's COLOR_0 and a
  // texture target's POSITION are one shared zero accessor each.
  const int zero_color = textured && ks + ke_targets > 0 ? w.add_zero_vec3(n, false) : -1;
  const int zero_position = kt > 0 ? w.add_zero_vec3(n, true) : -1;
  json names = json::array();
  const bool meshopt_targets = options.targets == TargetStorage::kInt16Meshopt ||
                               (options.targets == TargetStorage::kCompact && meshopt::can_encode());
  if (options.targets == TargetStorage::kInt16Meshopt && !meshopt::can_encode()) {
    return unsupported("EXT_meshopt_compression is not available in this build (the Emscripten build has no encoder)");
  }
  const bool quantized = options.targets != TargetStorage::kFloat32;
  std::vector<double> shape_scale, expression_scale, texture_scale;
  std::vector<int> target_views, target_strides;  // for EXT_meshopt_compression
  // One target's accessor: quantized (its scale recorded in `scales`) or float; `scale` takes the column
  // to the file's unit, `step` is the quantization step there, POSITION targets need bounds.
  const auto target_accessor = [&](const float* column, double scale, double step, bool bounds,
                                   std::vector<double>* scales) {
    int acc = -1;
    if (quantized) {
      double s = 0.0;
      std::tie(acc, s) = w.add_int16_vec3(column, n, scale, step, options.quantization_min_bits);
      scales->push_back(s);
    } else {
      acc = w.add_vec3(column, n, scale, bounds);
    }
    target_views.push_back(w.view_of(acc));
    target_strides.push_back(quantized ? 8 : 12);
    return acc;
  };
  const auto position_target = [&](const float* column, std::vector<double>* scales) {
    return target_accessor(column, mpu, options.quantization_step, true, scales);
  };
  for (Eigen::Index j = 0; j < ks; ++j) {
    std::map<std::string, int> target;
    target["POSITION"] = position_target(model.shape.basis.col(j).data(), &shape_scale);
    if (textured) target["COLOR_0"] = zero_color;
    prim.targets.push_back(std::move(target));
    names.push_back(target_name(Part::kShape, j));
  }
  for (Eigen::Index j = 0; j < ke_targets; ++j) {
    // The expression components, then ē (weight 0: shape.mean, the base POSITION, already includes it).
    const bool is_mean = j == ke_targets - 1;
    std::map<std::string, int> target;
    target["POSITION"] = position_target(is_mean ? model.expression.mean.data() : model.expression.basis.col(j).data(),
                                         &expression_scale);
    if (textured) target["COLOR_0"] = zero_color;
    prim.targets.push_back(std::move(target));
    names.push_back(is_mean ? std::string(kExpressionMeanName) : target_name(Part::kExpression, j));
  }
  for (Eigen::Index j = 0; j < kt; ++j) {
    std::map<std::string, int> target;
    target["POSITION"] = zero_position;
    target["COLOR_0"] = target_accessor(model.texture.basis.col(j).data(), 1.0, options.color_quantization_step,
                                        false, &texture_scale);
    prim.targets.push_back(std::move(target));
    names.push_back(target_name(Part::kTexture, j));
  }
  w.set_mesh(std::move(prim), std::vector<double>(static_cast<std::size_t>(ks + ke_targets + kt), 0.0), "rmorph_model");
  RMORPH_ASSIGN_OR_RETURN(std::vector<std::uint8_t> glb,
                          w.write(4096 + model.generator.size() + 64 * static_cast<std::size_t>(ks + ke_targets + kt)));

  json rm = json::object();
  rm["format"] = kFormatName;
  // Version 2 adds the expression part; a model without one is written as version 1 (landmarks are an
  // optional member older readers ignore; quantized targets they refuse by the required extension).
  rm["version"] = model.has_expression() ? kModelFileVersion : 1;
  rm["unit"] = model.unit;
  rm["vertices"] = static_cast<std::int64_t>(n);
  rm["triangles"] = static_cast<std::int64_t>(model.triangles.cols());
  rm["examples"] = model.num_examples;
  rm["generator"] = model.generator;
  if (!model.training.empty()) {
    // The training examples' coefficients, for review: names, α (k_s each), β (k_t each; absent untextured).
    json tr = json::object();
    tr["names"] = model.training.names;
    const auto rows = [](const std::vector<VectorXd>& v) {
      json a = json::array();
      for (const VectorXd& x : v) a.push_back(std::vector<double>(x.data(), x.data() + x.size()));
      return a;
    };
    tr["alpha"] = rows(model.training.alpha);
    if (!model.training.beta.empty()) tr["beta"] = rows(model.training.beta);
    rm["training"] = std::move(tr);
  }
  rm["shape"] = rmorph_part(model.shape);
  model::LinearModel no_texture;
  rm["texture"] = rmorph_part(textured ? model.texture : no_texture);
  if (model.has_expression()) rm["expression"] = rmorph_part(model.expression);
  if (quantized && ks > 0) rm["shape"]["target_scale"] = shape_scale;
  if (quantized && model.has_expression()) rm["expression"]["target_scale"] = expression_scale;
  if (quantized && kt > 0) rm["texture"]["target_scale"] = texture_scale;
  if (!model.landmarks.empty()) {
    json lm = json::array();
    for (const model::Landmark& l : model.landmarks) {
      lm.push_back({{"name", l.name}, {"point", {l.point.x(), l.point.y(), l.point.z()}}});
    }
    rm["landmarks"] = std::move(lm);
  }
  const bool any_quantized = quantized && !(shape_scale.empty() && expression_scale.empty() && texture_scale.empty());
  RMORPH_ASSIGN_OR_RETURN(glb, edit_glb_json(std::move(glb), [&](json& doc) {
    doc["asset"]["extras"]["rmorph"] = std::move(rm);
    doc["meshes"][0]["extras"]["targetNames"] = std::move(names);
    if (any_quantized) {
      for (const char* key : {"extensionsUsed", "extensionsRequired"}) {
        if (!doc[key].is_array()) doc[key] = json::array();
        doc[key].push_back(kQuantization);
      }
    }
  }));
  if (!meshopt_targets || target_views.empty()) return glb;
  return meshopt_compress_glb(glb, target_views, target_strides);
}

namespace {

/// A model GLB's parts, its JSON and its rmorph header: what every reader of the file starts from.
struct ModelJson {
  Source src;
  json doc;
  Header header;
};

StatusOr<ModelJson> parse_model_json(std::span<const std::uint8_t> bytes) {
  RMORPH_ASSIGN_OR_RETURN(Source src, split_source(bytes));
  RMORPH_RETURN_IF_ERROR(check_json_depth(src.json_text));
  json doc = json::parse(src.json_text.begin(), src.json_text.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) {
    return invalid_data(src.binary ? "the GLB's JSON chunk is not valid JSON" : "not valid glTF JSON");
  }
  RMORPH_ASSIGN_OR_RETURN(Header header, parse_header(doc));
  return ModelJson{std::move(src), std::move(doc), std::move(header)};
}

}  // namespace

StatusOr<int> model_file_version(std::span<const std::uint8_t> bytes, const std::string& name) {
  if (bytes.empty()) return invalid_data(name + ": empty file");
  auto parsed = parse_model_json(bytes);
  if (!parsed.ok()) return parsed.status().with_context(name);
  return parsed->header.version;
}

/// tinygltf parses the pre-checked `src` without its BIN chunk where buffer 0 is that chunk (nothing of the
/// targets is copied), and the model is read from the chunk itself.
StatusOr<model::MorphableModel> load_and_extract(const json& doc, const Source& src, const Header& header,
                                                 std::size_t file_size) {
  if (const auto light = glb_without_bin(doc, src)) {
    RMORPH_ASSIGN_OR_RETURN(const Source lsrc, split_source(*light));
    RMORPH_ASSIGN_OR_RETURN(const tinygltf::Model gm, load_with_tinygltf(lsrc));
    const auto length = as_int(member((*member(doc, "buffers"))[0], "byteLength"));  // pre-checked: 1 ≤ length ≤ bin
    return extract_model(gm, header, file_size, src.bin, static_cast<std::size_t>(length.value_or(0)));
  }
  RMORPH_ASSIGN_OR_RETURN(const tinygltf::Model gm, load_with_tinygltf(src));
  return extract_model(gm, header, file_size);
}

StatusOr<model::MorphableModel> model_from_glb(std::span<const std::uint8_t> bytes, const std::string& name) {
  if (bytes.empty()) return invalid_data(name + ": empty file");
  auto parsed = [&]() -> StatusOr<model::MorphableModel> {
    RMORPH_ASSIGN_OR_RETURN(const ModelJson m, parse_model_json(bytes));
    const Source& src = m.src;
    const json& doc = m.doc;
    const Header& header = m.header;
    if (uses_meshopt(doc)) {
      // Compressed targets: expanded into a plain GLB first (tinygltf knows no meshopt). The expansion
      // may not exceed what the model reader accepts anyway (extract_model's bound).
      RMORPH_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> plain,
                              meshopt_decompress_glb(src, doc, 16 * std::uint64_t{src.whole.size()} + (std::uint64_t{64} << 20)));
      RMORPH_ASSIGN_OR_RETURN(const Source psrc, split_source(plain));
      const json pdoc = json::parse(psrc.json_text.begin(), psrc.json_text.end(), nullptr, false);
      if (pdoc.is_discarded()) return internal_error("the expanded GLB's JSON does not parse");
      RMORPH_RETURN_IF_ERROR(precheck_structure(pdoc, psrc));
      return load_and_extract(pdoc, psrc, header, src.whole.size());
    }
    RMORPH_RETURN_IF_ERROR(precheck_structure(doc, src));
    return load_and_extract(doc, src, header, src.whole.size());
  }();
  if (!parsed.ok()) return parsed.status().with_context(name);
  return parsed;
}

Status write_model(const std::string& path, const model::MorphableModel& model, const GlbWriteOptions& options) {
  auto glb = model_to_glb(model, options);
  if (!glb.ok()) return glb.status().with_context(file_name(path));
  return write_file_atomic(path, std::span<const std::uint8_t>(glb->data(), glb->size()));
}

StatusOr<model::MorphableModel> read_model(const std::string& path) {
  RMORPH_ASSIGN_OR_RETURN(const auto bytes, read_file(path));
  return model_from_glb(bytes, file_name(path));
}

namespace {

/// A textured mesh's GLB (mesh_to_glb): one primitive per texture image (its material the image times its
/// factor) and one for the untextured triangles (COLOR_0 from the vertex colours); in each, one vertex
/// per distinct (mesh vertex, texture coordinate), numbered in mesh vertex order, so a mesh whose vertices
/// each have one coordinate keeps its vertex order. Textured primitives carry no COLOR_0 (a reader
/// multiplies it into the texture). `positions` and `normals` are the mesh's, prepared by mesh_to_glb.
StatusOr<std::vector<std::uint8_t>> textured_mesh_to_glb(const mesh::Mesh& mesh, const Matrix3Xf& positions,
                                                         const Matrix3Xf& normals, const Matrix3Xf& colors) {
  const mesh::SurfaceTexture& tex = *mesh.texture;
  std::uint64_t reserve = 0;
  std::vector<std::vector<std::uint8_t>> pngs;
  for (const auto& im : tex.images) {
    mesh::TextureImage plain = *im;
    plain.factor = Vector3f::Ones();  // the factor goes into the material
    RMORPH_ASSIGN_OR_RETURN(std::vector<std::uint8_t> png, image_detail::encode_png(plain));
    reserve += png.size();
    pngs.push_back(std::move(png));
  }
  reserve += 40 * static_cast<std::uint64_t>(3 * mesh.num_triangles()) + 12 * static_cast<std::uint64_t>(mesh.num_triangles());
  RMORPH_RETURN_IF_ERROR(check_glb_size(reserve));
  GltfWriter w(static_cast<std::size_t>(reserve));
  std::vector<tinygltf::Primitive> primitives;
  for (int image = -1; image < static_cast<int>(tex.images.size()); ++image) {
    // The group's corners as (vertex, u, v) keys; sorted, they number the primitive's vertices.
    std::vector<std::tuple<std::int32_t, float, float>> keys;
    std::vector<Eigen::Index> faces;
    for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
      if (tex.image[t] != image) continue;
      const auto c = mesh.triangles.col(t);
      if (!mesh.is_valid(c[0]) || !mesh.is_valid(c[1]) || !mesh.is_valid(c[2])) continue;
      faces.push_back(t);
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector2f uv = image >= 0 ? Eigen::Vector2f(tex.uv.col(3 * t + k)) : Eigen::Vector2f::Zero();
        keys.emplace_back(c[k], std::isfinite(uv.x()) ? uv.x() : 0.0f, std::isfinite(uv.y()) ? uv.y() : 0.0f);
      }
    }
    if (faces.empty()) continue;
    std::vector<std::tuple<std::int32_t, float, float>> unique = keys;
    std::sort(unique.begin(), unique.end());
    unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
    const auto nv = static_cast<Eigen::Index>(unique.size());
    Matrix3Xf p(3, nv), nrm(3, nv), col(3, nv);
    Matrix2Xf uv(2, nv);
    for (Eigen::Index i = 0; i < nv; ++i) {
      const auto& [v, u, vv] = unique[static_cast<std::size_t>(i)];
      p.col(i) = positions.col(v);
      nrm.col(i) = normals.col(v);
      if (colors.cols() != 0) col.col(i) = colors.col(v);
      uv.col(i) = Eigen::Vector2f(u, vv);
    }
    std::vector<std::uint32_t> indices;
    indices.reserve(keys.size());
    for (const auto& k : keys) {
      indices.push_back(static_cast<std::uint32_t>(std::lower_bound(unique.begin(), unique.end(), k) - unique.begin()));
    }
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    prim.attributes["POSITION"] = w.add_vec3(p.data(), nv, 1.0, true);
    prim.attributes["NORMAL"] = w.add_vec3(nrm.data(), nv, 1.0, false);
    if (image >= 0) {
      prim.attributes["TEXCOORD_0"] = w.add_vec2(uv.data(), nv);
      prim.material = w.add_png_material(pngs[static_cast<std::size_t>(image)], tex.images[static_cast<std::size_t>(image)]->factor);
    } else if (colors.cols() != 0) {
      prim.attributes["COLOR_0"] = w.add_vec3(col.data(), nv, 1.0, false);
    }
    prim.indices = w.add_indices(indices);
    primitives.push_back(std::move(prim));
  }
  if (primitives.empty()) return invalid_argument("the textured mesh has no triangle with three observed vertices");
  w.set_mesh(std::move(primitives), {}, "rmorph_mesh");
  return w.write();
}

}  // namespace

StatusOr<std::vector<std::uint8_t>> mesh_to_glb(const mesh::Mesh& mesh, double meters_per_unit,
                                                const GlbWriteOptions& options) {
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
  Matrix3Xf colors;
  if (mesh.has_colors()) {
    colors = mesh.colors;
    fill_non_finite(&colors, Vector3f::Zero());
    colors = colors.cwiseMax(0.0f).cwiseMin(1.0f);
  }
  if (mesh.has_texture() && !options.draco) return textured_mesh_to_glb(mesh, positions, normals, colors);
  if (options.draco && !indices.empty()) {
    std::vector<DracoInput> inputs = {{"POSITION", positions.data(), true}, {"NORMAL", normals.data(), false}};
    if (mesh.has_colors()) inputs.push_back({"COLOR_0", colors.data(), false});
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    RMORPH_RETURN_IF_ERROR(add_draco_primitive(w, &prim, n, inputs, indices, options, options.draco_keep_order));
    w.set_mesh(std::move(prim), {}, "rmorph_mesh");
    return w.write();
  }
  prim.attributes["POSITION"] = w.add_vec3(positions.data(), n, 1.0, true);
  prim.attributes["NORMAL"] = w.add_vec3(normals.data(), n, 1.0, false);
  if (mesh.has_colors()) prim.attributes["COLOR_0"] = w.add_vec3(colors.data(), n, 1.0, false);
  if (indices.empty()) {
    prim.mode = TINYGLTF_MODE_POINTS;  // every triangle touches a missing vertex: the points remain
  } else {
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    prim.indices = w.add_indices(indices);
  }
  w.set_mesh(std::move(prim), {}, "rmorph_mesh");
  return w.write();
}

Status write_mesh_glb(const std::string& path, const mesh::Mesh& mesh, double meters_per_unit,
                      const GlbWriteOptions& options) {
  auto glb = mesh_to_glb(mesh, meters_per_unit, options);
  if (!glb.ok()) return glb.status().with_context(file_name(path));
  return write_file_atomic(path, std::span<const std::uint8_t>(glb->data(), glb->size()));
}

}  // namespace rmorph::io
