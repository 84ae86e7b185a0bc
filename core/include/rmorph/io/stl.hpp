// STL (stereolithography) reading, ascii and binary. STL stores each triangle's three corners on their
// own; the reader welds corners with bit-identical coordinates (−0 and +0 equal) into one vertex, in the
// order of first appearance, and drops triangles that welding makes degenerate (two equal corners: zero
// area). Binary STL's optional per-face colour (the VisCAM/SolidView 15-bit convention in the attribute
// word) is not read: the mesh has no colours.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "rmorph/common/status.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::io {

/// Parses STL bytes: binary when the size is 84 + 50·count for the count at byte 80 (even if the header
/// starts with "solid", as some exporters write), else ascii when it starts with "solid", else binary.
/// Errors (kInvalidData): "NAME: truncated binary STL: the header declares N triangles (B bytes) but the
/// file has S", "NAME: line L: expected 'vertex x y z', found …", NaN/Inf coordinates ("triangle T
/// corner C"), more than `max_elements` triangles, no triangle left, then mesh::validate's errors.
StatusOr<mesh::Mesh> read_stl_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                    const MeshReadOptions& options = {});
StatusOr<mesh::Mesh> read_stl(const std::string& path, const MeshReadOptions& options = {});

}  // namespace rmorph::io
