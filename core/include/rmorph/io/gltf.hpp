// glTF 2.0 / GLB mesh reading (any glTF, not only rmorph models): every triangle primitive of the
// default scene (or of scene 0, or every mesh when there is no scene), with the node transforms applied
// (matrix or TRS, composed down the hierarchy; a mirroring transform flips the winding so triangles stay
// counter-clockwise), merged into one mesh. Primitive modes TRIANGLES, TRIANGLE_STRIP and TRIANGLE_FAN
// are read; POINTS and LINES primitives are skipped. Colour per vertex: COLOR_0 (linear, float or
// normalised integers, VEC3 or VEC4 with alpha dropped) times the material's baseColorFactor, or the
// base colour texture (sRGB, decoded to linear) sampled at TEXCOORD_n times the factor; when no
// primitive has any of these the mesh has no colours, otherwise an uncoloured primitive takes its factor
// (white by default). KHR_draco_mesh_compression is decoded natively (Draco); the Emscripten build
// refuses it (kUnsupported) and the JS layer decompresses such files first (wasm/rmorph.js).
// Files in parts: a buffer or a base colour image whose URI names another file (relative, percent-
// encoded, e.g. "scan.bin", "textures/diffuse%201k.jpg") is opened through MeshReadOptions::open_related,
// which read_gltf_mesh(path) and read_mesh(path) set to the glTF's folder; absolute URIs ("http:",
// "file:", "/x") and ".." leaving the folder are refused. Without open_related only self-contained files
// are read: GLB, or glTF JSON with data URIs.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "rmorph/common/status.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::io {

/// Parses GLB or glTF JSON bytes into one mesh. Errors (kInvalidData unless said, "NAME: …"): the GLB
/// container's (truncated, bad chunk), invalid JSON or glTF, accessors out of range of their buffers,
/// NaN/Inf, indices out of range, node cycles or hierarchies deeper than 256, more than `max_elements`
/// vertices or triangles in all, no triangle in the scene ("no triangle mesh in the scene"), kUnsupported
/// for required extensions other than Draco; then mesh::validate's errors. Files in parts: kUnsupported
/// "NAME: buffer 0 refers to the external file "scan.bin", and no files beside the glTF were given" when
/// `options.open_related` is empty; kNotFound "NAME: buffer 0 refers to scan.bin, which was not found
/// beside it" (the same for "image N", reported by the primitive that uses it); kInvalidData "NAME:
/// buffer 0: scan.bin has N bytes, fewer than the buffer's byteLength of L" (a longer file is cut to
/// byteLength); kUnsupported for an absolute URI or path, kInvalidData for ".." leaving the folder or a
/// malformed percent-encoding.
StatusOr<mesh::Mesh> read_gltf_mesh_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                          const MeshReadOptions& options = {});
/// Reads a glTF/GLB file; the files it refers to are opened beside it (open_beside) unless
/// `options.open_related` is set.
StatusOr<mesh::Mesh> read_gltf_mesh(const std::string& path, const MeshReadOptions& options = {});

}  // namespace rmorph::io
