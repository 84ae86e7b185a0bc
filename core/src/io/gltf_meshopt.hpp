// EXT_meshopt_compression on whole GLBs (private to rmorph_io): compressing chosen bufferViews of a GLB
// rmorph wrote, and expanding a GLB's compressed bufferViews before tinygltf reads it (tinygltf knows no
// meshopt). Only mode ATTRIBUTES without filter, and only data in the GLB's binary chunk (buffer 0), are
// read; anything else is kUnsupported with a message saying which.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "gltf_common.hpp"

namespace rmorph::io::gltf_detail {

inline constexpr const char* kMeshopt = "EXT_meshopt_compression";

/// The GLB with bufferViews `views` (each with a byteStride, or tightly packed elements of `strides[i]`
/// bytes) compressed in mode ATTRIBUTES: their data moves to the binary chunk compressed and the views
/// point into a fallback buffer without data (buffer 1), as the extension specifies; the extension is
/// added to extensionsUsed and extensionsRequired. kUnsupported where this build has no encoder.
StatusOr<std::vector<std::uint8_t>> meshopt_compress_glb(const std::vector<std::uint8_t>& glb,
                                                         const std::vector<int>& views,
                                                         const std::vector<int>& strides);

/// Whether the glTF JSON has a bufferView compressed with the extension.
bool uses_meshopt(const json& doc);

/// A GLB equal to `src` with every compressed bufferView decoded into the binary chunk, the fallback
/// buffers dropped and the extension removed from extensionsUsed/Required. `max_bytes` bounds the
/// decoded data (refused before decoding). Errors: kInvalidData for a malformed extension object or
/// stream (naming the bufferView), kUnsupported for other modes, filters or buffers.
StatusOr<std::vector<std::uint8_t>> meshopt_decompress_glb(const Source& src, const json& doc,
                                                           std::uint64_t max_bytes);

}  // namespace rmorph::io::gltf_detail
