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
// Self-contained files only: GLB, or glTF JSON with data URIs.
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
/// for external buffers or required extensions other than Draco; then mesh::validate's errors.
StatusOr<mesh::Mesh> read_gltf_mesh_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                          const MeshReadOptions& options = {});
StatusOr<mesh::Mesh> read_gltf_mesh(const std::string& path, const MeshReadOptions& options = {});

}  // namespace rmorph::io
