// EXT_meshopt_compression on whole GLBs (see gltf_meshopt.hpp). The extension's layout (Khronos glTF
// registry, EXT_meshopt_compression README): a compressed bufferView keeps its own buffer/byteOffset/
// byteLength in an uncompressed "fallback" space and carries extensions.EXT_meshopt_compression
// { buffer, byteOffset, byteLength (of the compressed stream), byteStride, count, mode, filter? }.
#include "gltf_meshopt.hpp"

#include <algorithm>
#include <string>

#include "meshopt.hpp"

namespace rmorph::io::gltf_detail {
namespace {

void pad4(std::vector<std::uint8_t>* v, std::uint8_t fill = 0) { v->resize((v->size() + 3) / 4 * 4, fill); }

void add_extension_name(json& doc, const char* key) {
  json& list = doc[key];
  if (!list.is_array()) list = json::array();
  if (std::find(list.begin(), list.end(), kMeshopt) == list.end()) list.push_back(kMeshopt);
}

void remove_extension_name(json& doc, const char* key) {
  if (!doc.contains(key) || !doc[key].is_array()) return;
  json& list = doc[key];
  list.erase(std::remove(list.begin(), list.end(), kMeshopt), list.end());
  if (list.empty()) doc.erase(key);
}

const json* meshopt_of(const json& view) {
  const json* ext = member(view, "extensions");
  return ext != nullptr && ext->is_object() ? member(*ext, kMeshopt) : nullptr;
}

}  // namespace

bool uses_meshopt(const json& doc) {
  for (const json& v : array_or_empty(doc, "bufferViews")) {
    if (v.is_object() && meshopt_of(v) != nullptr) return true;
  }
  return false;
}

StatusOr<std::vector<std::uint8_t>> meshopt_compress_glb(const std::vector<std::uint8_t>& glb,
                                                         const std::vector<int>& views,
                                                         const std::vector<int>& strides) {
  RMORPH_ASSIGN_OR_RETURN(const Source src, split_glb(glb));
  json doc = json::parse(src.json_text.begin(), src.json_text.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded() || !doc.contains("bufferViews")) return internal_error("meshopt: the GLB to compress has no bufferViews");
  std::vector<std::uint8_t> bin;
  bin.reserve(src.bin.size());
  std::uint64_t fallback = 0;
  json& bufferViews = doc["bufferViews"];
  for (std::size_t i = 0; i < bufferViews.size(); ++i) {
    json& v = bufferViews[i];
    const auto offset = static_cast<std::size_t>(v.value("byteOffset", std::uint64_t{0}));
    const auto length = static_cast<std::size_t>(v.value("byteLength", std::uint64_t{0}));
    if (v.value("buffer", 0) != 0 || offset + length > src.bin.size()) return internal_error("meshopt: a bufferView outside the binary chunk");
    const std::span<const std::uint8_t> data = src.bin.subspan(offset, length);
    const auto chosen = std::find(views.begin(), views.end(), static_cast<int>(i));
    pad4(&bin);
    if (chosen == views.end()) {
      v["byteOffset"] = bin.size();
      bin.insert(bin.end(), data.begin(), data.end());
      continue;
    }
    const auto stride = static_cast<std::size_t>(v.value("byteStride", strides[static_cast<std::size_t>(chosen - views.begin())]));
    const std::size_t count = length / stride;
    RMORPH_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> stream, meshopt::encode_attributes(data, count, stride));
    json ext = json::object();
    ext["buffer"] = 0;
    ext["byteOffset"] = bin.size();
    ext["byteLength"] = stream.size();
    ext["byteStride"] = stride;
    ext["count"] = count;
    ext["mode"] = "ATTRIBUTES";
    bin.insert(bin.end(), stream.begin(), stream.end());
    fallback = (fallback + 3) / 4 * 4;
    v["buffer"] = 1;
    v["byteOffset"] = fallback;
    v["byteStride"] = stride;
    fallback += length;
    v["extensions"][kMeshopt] = std::move(ext);
  }
  pad4(&bin);
  doc["buffers"][0]["byteLength"] = bin.size();
  json fb = json::object();
  fb["byteLength"] = std::max<std::uint64_t>(fallback, 4);
  fb["extensions"][kMeshopt]["fallback"] = true;
  doc["buffers"].push_back(std::move(fb));
  add_extension_name(doc, "extensionsUsed");
  add_extension_name(doc, "extensionsRequired");
  return assemble_glb(doc, std::move(bin));
}

StatusOr<std::vector<std::uint8_t>> meshopt_decompress_glb(const Source& src, const json& source_doc,
                                                           std::uint64_t max_bytes) {
  if (!src.binary) return unsupported(std::string(kMeshopt) + " is read in GLB files only");
  json doc = source_doc;
  std::vector<std::uint8_t> bin(src.bin.begin(), src.bin.end());
  json& bufferViews = doc["bufferViews"];
  if (!bufferViews.is_array()) return invalid_data("bufferViews is not an array");
  // Pass 1: the sizes, so that nothing is decoded when the total is out of bounds.
  std::uint64_t total = 0;
  for (std::size_t i = 0; i < bufferViews.size(); ++i) {
    const json* e = bufferViews[i].is_object() ? meshopt_of(bufferViews[i]) : nullptr;
    if (e == nullptr) continue;
    const std::string at = "bufferView " + num(std::uint64_t{i}) + " (" + kMeshopt + ")";
    const auto count = as_int(member(*e, "count"));
    const auto stride = as_int(member(*e, "byteStride"));
    if (!count || !stride || *count < 0 || *stride < 4 || *stride > 256 || *stride % 4 != 0) {
      return invalid_data(at + ": count and byteStride (a multiple of 4 in 4..256) are required");
    }
    total += static_cast<std::uint64_t>(*count) * static_cast<std::uint64_t>(*stride);
    if (total > max_bytes) {
      return invalid_data(at + ": the compressed views would expand to more than " + num(max_bytes) +
                          " bytes, far more than the file holds");
    }
  }
  std::vector<std::uint8_t> decoded;
  for (std::size_t i = 0; i < bufferViews.size(); ++i) {
    json& v = bufferViews[i];
    const json* e = v.is_object() ? meshopt_of(v) : nullptr;
    if (e == nullptr) continue;
    const std::string at = "bufferView " + num(std::uint64_t{i}) + " (" + kMeshopt + ")";
    const json* mode = member(*e, "mode");
    if (mode == nullptr || !mode->is_string()) return invalid_data(at + ": mode is missing");
    if (mode->get<std::string>() != "ATTRIBUTES") {
      return unsupported(at + ": mode " + mode->get<std::string>() + " is not read by rmorph (ATTRIBUTES only)");
    }
    if (const json* f = member(*e, "filter"); f != nullptr && !(f->is_string() && f->get<std::string>() == "NONE")) {
      return unsupported(at + ": filter " + describe(*f) + " is not read by rmorph");
    }
    const auto buffer = as_int(member(*e, "buffer"));
    const auto offset = as_int(member(*e, "byteOffset"));
    const auto length = as_int(member(*e, "byteLength"));
    if (!buffer || *buffer != 0) return unsupported(at + ": compressed data outside the GLB's binary chunk");
    if (!length || *length < 0 || (offset && *offset < 0) ||
        static_cast<std::uint64_t>(offset.value_or(0)) + static_cast<std::uint64_t>(*length) > src.bin.size()) {
      return invalid_data(at + ": the compressed data runs past the binary chunk");
    }
    const auto count = static_cast<std::size_t>(*as_int(member(*e, "count")));
    const auto stride = static_cast<std::size_t>(*as_int(member(*e, "byteStride")));
    const Status s = meshopt::decode_attributes(
        src.bin.subspan(static_cast<std::size_t>(offset.value_or(0)), static_cast<std::size_t>(*length)), count, stride,
        &decoded);
    if (!s.ok()) return s.with_context(at);
    pad4(&bin);
    v["buffer"] = 0;
    v["byteOffset"] = bin.size();
    v["byteLength"] = decoded.size();
    bin.insert(bin.end(), decoded.begin(), decoded.end());
    v["extensions"].erase(kMeshopt);
    if (v["extensions"].empty()) v.erase("extensions");
  }
  // Drop buffers nothing refers to any more (the fallback buffers), renumbering the views' references.
  json& buffers = doc["buffers"];
  if (!buffers.is_array() || buffers.empty()) return invalid_data("the GLB has no buffers");
  std::vector<int> used(buffers.size(), 0);
  for (const json& v : bufferViews) {
    const auto b = as_int(member(v, "buffer"));
    if (b && *b >= 0 && static_cast<std::size_t>(*b) < used.size()) used[static_cast<std::size_t>(*b)] = 1;
  }
  used[0] = 1;
  std::vector<std::int64_t> renumber(buffers.size(), -1);
  json kept = json::array();
  for (std::size_t b = 0; b < buffers.size(); ++b) {
    if (!used[b]) continue;
    renumber[b] = static_cast<std::int64_t>(kept.size());
    kept.push_back(buffers[b]);
  }
  for (json& v : bufferViews) {
    const auto b = as_int(member(v, "buffer"));
    if (b && *b >= 0 && static_cast<std::size_t>(*b) < renumber.size()) v["buffer"] = renumber[static_cast<std::size_t>(*b)];
  }
  pad4(&bin);
  kept[0]["byteLength"] = bin.size();
  if (kept[0].contains("extensions")) kept[0]["extensions"].erase(kMeshopt);
  buffers = std::move(kept);
  remove_extension_name(doc, "extensionsUsed");
  remove_extension_name(doc, "extensionsRequired");
  return assemble_glb(doc, std::move(bin));
}

}  // namespace rmorph::io::gltf_detail
