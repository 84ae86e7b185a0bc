// Reading a mesh from any file format rmorph knows (PLY, OBJ, STL, glTF/GLB), chosen by the file's magic
// bytes first and its extension second, and writing one by the output's extension.
//
// Every reader returns linear-RGB colours (file colours are taken as sRGB-encoded, glTF's COLOR_0 and
// base colour factor as linear, as the glTF specification says), refuses declared element counts that
// the bytes available cannot hold before allocating for them, and on any bad input returns a Status whose
// message starts with the file name and names the element and the problem ("scan.obj: line 12: face
// refers to vertex 9 but there are 8"). None throws.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::io {

enum class MeshFormat { kUnknown, kPly, kObj, kStl, kGltf };

/// "PLY", "OBJ", "STL", "glTF", "unknown".
const char* mesh_format_name(MeshFormat format);

/// Opens a file that another one refers to (an OBJ's .mtl and its textures, a glTF's external buffers
/// and images) by the name written in the referring file — for glTF the URI percent-decoded and made a
/// path below the glTF's folder ("textures/diffuse 1k.jpg"; absolute URIs and ".." leaving the folder
/// are refused before this is called); returns its bytes or kNotFound.
using OpenRelatedFile = std::function<StatusOr<std::vector<std::uint8_t>>(const std::string& name)>;

struct MeshReadOptions {
  mesh::ValidateOptions validate;  ///< applied to the mesh after parsing
  /// Refuse files declaring (or holding) more vertices or faces than this, default 50 million each.
  std::int64_t max_elements = 50'000'000;
  /// How an OBJ's `mtllib` and `map_Kd` files and a glTF's external buffers and base colour images are
  /// found. Empty (the default for bytes in memory): an OBJ's are not opened and the mesh has no texture
  /// colour; a glTF that refers to another file is refused (kUnsupported). `read_mesh(path)`,
  /// `read_obj(path)` and `read_gltf_mesh(path)` set it to open_beside(path) when it is empty.
  OpenRelatedFile open_related;
};

/// Opens names relative to the folder of `path` (read_file, at most 1 GiB each; kNotFound for a
/// missing file).
OpenRelatedFile open_beside(const std::string& path);

/// The format of `bytes`: "ply\n" → PLY, "glTF" or a JSON object → glTF, a binary STL whose size matches
/// its triangle count or "solid" text → STL, then by `name`'s extension (.ply .obj .stl .gltf .glb, any
/// case), else OBJ when the text starts with an OBJ keyword (v, vt, vn, f, o, g, #, mtllib…).
MeshFormat detect_mesh_format(std::span<const std::uint8_t> bytes, const std::string& name);

/// Reads a mesh in any known format; `name` is used in messages and for the extension.
/// Errors: kInvalidData "NAME: not a mesh file rmorph can read (PLY, OBJ, STL, glTF/GLB)" and the
/// readers' own (see ply.hpp, obj.hpp, stl.hpp, gltf.hpp).
StatusOr<mesh::Mesh> read_mesh_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                     const MeshReadOptions& options = {});
/// Reads a mesh file (see read_mesh_bytes); an OBJ's .mtl and texture, a glTF's external buffers and
/// images are looked up beside it (open_beside) unless `options.open_related` is set.
StatusOr<mesh::Mesh> read_mesh(const std::string& path, const MeshReadOptions& options = {});

/// Writes a mesh by the extension of `path`: .ply (binary, sRGB uchar colours), .obj (`v x y z r g b`),
/// .glb (GLB with vertex colours; Draco-compressed when `draco`). Atomic (file.hpp).
/// Errors: kInvalidArgument for another extension, the writers' own.
Status write_mesh(const std::string& path, const mesh::Mesh& mesh, bool draco = false);

}  // namespace rmorph::io
