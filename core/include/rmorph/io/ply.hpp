// PLY (Stanford polygon file) reading and writing. Reads ascii, binary little- and big-endian, any scalar
// types, polygons (fan-triangulated), unknown properties and elements skipped; writes ascii or binary
// little-endian.
//
// Colours: PLY has no colour-space tag; scanners and tools write display (sRGB-encoded) values, as uchar
// 0..255 or float 0..1. rmorph decodes them to linear RGB on reading and encodes linear → sRGB uchar on
// writing (DESIGN.md §4: linear inside, sRGB at the file boundary).
// Missing vertices: a `uchar valid` vertex property (1 observed, 0 missing) maps to Mesh::valid
// (DESIGN.md §6).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::io {

enum class PlyFormat { kBinaryLittleEndian, kAscii };

struct PlyWriteOptions {
  PlyFormat format = PlyFormat::kBinaryLittleEndian;  ///< default binary (smaller, exact floats)
};

struct PlyReadOptions {
  mesh::ValidateOptions validate;  ///< applied to the mesh after parsing
  /// Refuse files declaring more vertices or faces than this (default 50 million each), before
  /// allocating anything.
  std::int64_t max_elements = 50'000'000;
};

/// Parses PLY bytes. `name` is used in messages ("scan.ply: vertex 12: ..."). Errors (kInvalidData):
/// not a PLY, bad header, unsupported format, truncated data, counts that do not match the data or exceed
/// `max_elements`, NaN/Inf coordinates, indices out of range, faces with fewer than 3 vertices, empty mesh.
StatusOr<mesh::Mesh> read_ply_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                    const PlyReadOptions& options = {});
/// Reads a PLY file (messages name its file name).
StatusOr<mesh::Mesh> read_ply(const std::string& path, const PlyReadOptions& options = {});

/// Serialises a mesh: float x y z, uchar red green blue (sRGB) when it has colours, uchar valid when it
/// has a mask; faces as `list uchar int vertex_indices`. The mesh must pass `mesh::validate`.
StatusOr<std::vector<std::uint8_t>> write_ply_bytes(const mesh::Mesh& mesh, const PlyWriteOptions& options = {});
/// Writes a PLY file atomically (see file.hpp).
Status write_ply(const std::string& path, const mesh::Mesh& mesh, const PlyWriteOptions& options = {});

/// sRGB transfer function and its inverse, per channel, on [0, 1] (IEC 61966-2-1).
float srgb_to_linear(float v);
float linear_to_srgb(float v);

}  // namespace rmorph::io
