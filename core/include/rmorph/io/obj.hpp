// Wavefront OBJ reading and writing.
//
// Reading: `v x y z [w]` and `v x y z r g b` (colour as 0..1 display values, decoded sRGB → linear; all
// vertices or none must carry one), `vt u v [w]`, faces `f` in every index form (`v`, `v/vt`, `v//vn`,
// `v/vt/vn`, negative = relative to the end), polygons triangulated (ear clipping in the polygon's plane
// up to 64 corners, a fan beyond). The mesh keeps the `v` list as its vertices (a vertex is not split at
// texture seams). With `MeshReadOptions::open_related`, `mtllib` files are read and the `map_Kd` texture
// of each face's `usemtl` material colours the vertices: each vertex gets the mean of the texture samples
// at its corners' `vt` (bilinear, linear RGB; the texture is used as is, not multiplied by Kd, because
// exporters write a default Kd of 0.8 beside textures). Vertices with no texture sample take the `Kd` of
// a face they are in (white when that face has no material).
// A material or texture file that cannot be found leaves the mesh uncoloured by it; one that is found but
// cannot be decoded is an error. Lines, points, normals, groups and smoothing are skipped.
//
// Writing: `v x y z` (and ` r g b` as sRGB 0..1 floats when the mesh has colours, printed with 9
// significant digits) and `f a b c` (1-based). OBJ has no mask: a missing vertex is written at its
// position, or at the first observed vertex's when its own is not finite, and triangles touching missing
// vertices are dropped.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::io {

/// Parses OBJ text. Errors (kInvalidData, "NAME: line L: …"): unknown numbers, NaN/Inf coordinates,
/// an index of 0 or out of range, a face with fewer than 3 vertices or repeating a vertex, vertices with
/// and without colour mixed, more than `max_elements` vertices or triangles, no vertex or no face, binary
/// garbage (a NUL byte), then mesh::validate's errors.
StatusOr<mesh::Mesh> read_obj_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                    const MeshReadOptions& options = {});
/// Reads an OBJ file; its .mtl and textures are looked up beside it unless `options.open_related` is set.
StatusOr<mesh::Mesh> read_obj(const std::string& path, const MeshReadOptions& options = {});

/// Serialises a mesh (see above). The mesh must pass mesh::validate. Colours are clamped to [0, 1]. A
/// texture is not written (write_obj writes it).
StatusOr<std::string> write_obj_text(const mesh::Mesh& mesh);

/// One file of a mesh that is written as several.
struct NamedFile {
  std::string name;  ///< file name, no folder
  std::vector<std::uint8_t> bytes;
};
/// A textured mesh as OBJ + MTL + PNG, the way photographic scanners write them: "<stem>.obj" (v, one vt
/// per distinct texture coordinate of a vertex with OBJ's v = 1 − ours, faces v/vt grouped by `usemtl`
/// per image), "<stem>.mtl" (material "texture_K" with map_Kd "<stem>_K.png", Kd 1 1 1; "untextured" for
/// triangles without an image, whose colours are then lost) and one PNG per image (its colour factor
/// multiplied in). No vertex colours: a reader takes them for the colour and ignores the texture. The
/// files are returned OBJ last. Errors: mesh::validate's, kInvalidArgument for a mesh without a texture.
StatusOr<std::vector<NamedFile>> textured_obj_files(const mesh::Mesh& mesh, const std::string& stem);

/// Writes an OBJ file atomically; a textured mesh as textured_obj_files beside it (each file atomically,
/// the OBJ last, the stem that of `path`).
Status write_obj(const std::string& path, const mesh::Mesh& mesh);

}  // namespace rmorph::io
