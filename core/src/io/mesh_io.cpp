// One entry point for every mesh format: the format is recognised by its magic bytes (PLY "ply", GLB
// "glTF", glTF JSON "{", binary STL by its size, ascii STL "solid") and, failing that, by the extension.
#include "rmorph/io/mesh_io.hpp"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <string_view>

#include "rmorph/io/file.hpp"
#include "rmorph/io/gltf.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/obj.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/io/stl.hpp"

namespace rmorph::io {

namespace {

std::string lower_extension(const std::string& name) {
  const std::size_t dot = name.find_last_of('.');
  const std::size_t slash = name.find_last_of("/\\");
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return {};
  std::string ext = name.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

bool starts_with(std::span<const std::uint8_t> bytes, std::size_t at, std::string_view s) {
  return bytes.size() >= at + s.size() && std::memcmp(bytes.data() + at, s.data(), s.size()) == 0;
}

std::size_t skip_space(std::span<const std::uint8_t> bytes) {
  std::size_t i = 0;
  while (i < bytes.size() && (bytes[i] == ' ' || bytes[i] == '\t' || bytes[i] == '\r' || bytes[i] == '\n')) ++i;
  return i;
}

/// Text whose first statement is an OBJ keyword.
bool looks_like_obj(std::span<const std::uint8_t> bytes) {
  std::size_t i = skip_space(bytes);
  // Skip comment lines.
  while (i < bytes.size() && bytes[i] == '#') {
    while (i < bytes.size() && bytes[i] != '\n') ++i;
    while (i < bytes.size() && std::isspace(bytes[i]) != 0) ++i;
  }
  if (i >= bytes.size()) return false;
  for (const char* k : {"v ", "vt ", "vn ", "f ", "o ", "g ", "s ", "mtllib ", "usemtl ", "v\t", "f\t"}) {
    if (starts_with(bytes, i, k)) return true;
  }
  return false;
}

}  // namespace

const char* mesh_format_name(MeshFormat format) {
  switch (format) {
    case MeshFormat::kPly: return "PLY";
    case MeshFormat::kObj: return "OBJ";
    case MeshFormat::kStl: return "STL";
    case MeshFormat::kGltf: return "glTF";
    case MeshFormat::kUnknown: break;
  }
  return "unknown";
}

MeshFormat detect_mesh_format(std::span<const std::uint8_t> bytes, const std::string& name) {
  if (starts_with(bytes, 0, "ply\n") || starts_with(bytes, 0, "ply\r\n")) return MeshFormat::kPly;
  if (starts_with(bytes, 0, "glTF")) return MeshFormat::kGltf;
  if (bytes.size() >= 84) {
    const std::uint64_t count = static_cast<std::uint64_t>(bytes[80]) | (static_cast<std::uint64_t>(bytes[81]) << 8) |
                                (static_cast<std::uint64_t>(bytes[82]) << 16) |
                                (static_cast<std::uint64_t>(bytes[83]) << 24);
    if (84 + 50 * count == bytes.size()) return MeshFormat::kStl;
  }
  const std::size_t first = skip_space(bytes);
  if (starts_with(bytes, first, "solid ") || starts_with(bytes, first, "solid\n") ||
      starts_with(bytes, first, "solid\r")) {
    return MeshFormat::kStl;
  }
  const std::string ext = lower_extension(name);
  if (ext == "ply") return MeshFormat::kPly;
  if (ext == "obj") return MeshFormat::kObj;
  if (ext == "stl") return MeshFormat::kStl;
  if (ext == "gltf" || ext == "glb") return MeshFormat::kGltf;
  if (first < bytes.size() && bytes[first] == '{') return MeshFormat::kGltf;
  if (looks_like_obj(bytes)) return MeshFormat::kObj;
  return MeshFormat::kUnknown;
}

StatusOr<mesh::Mesh> read_mesh_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                     const MeshReadOptions& options) {
  if (bytes.empty()) return invalid_data(name + ": empty file");
  switch (detect_mesh_format(bytes, name)) {
    case MeshFormat::kPly: {
      PlyReadOptions ply;
      ply.validate = options.validate;
      ply.max_elements = options.max_elements;
      return read_ply_bytes(bytes, name, ply);
    }
    case MeshFormat::kObj: return read_obj_bytes(bytes, name, options);
    case MeshFormat::kStl: return read_stl_bytes(bytes, name, options);
    case MeshFormat::kGltf: return read_gltf_mesh_bytes(bytes, name, options);
    case MeshFormat::kUnknown: break;
  }
  return invalid_data(name + ": not a mesh file rmorph can read (PLY, OBJ, STL, glTF/GLB)");
}

OpenRelatedFile open_beside(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? std::string() : path.substr(0, slash + 1);
  return [dir](const std::string& related) { return read_file(dir + related, 1ULL << 30); };
}

StatusOr<mesh::Mesh> read_mesh(const std::string& path, const MeshReadOptions& options) {
  RMORPH_ASSIGN_OR_RETURN(const auto bytes, read_file(path));
  const std::string name = file_name(path);
  const MeshFormat format = detect_mesh_format(bytes, name);
  if ((format == MeshFormat::kObj || format == MeshFormat::kGltf) && !options.open_related) {
    MeshReadOptions with_files = options;
    with_files.open_related = open_beside(path);
    return read_mesh_bytes(bytes, name, with_files);
  }
  return read_mesh_bytes(bytes, name, options);
}

Status write_mesh(const std::string& path, const mesh::Mesh& mesh, bool draco) {
  const std::string ext = lower_extension(path);
  if (ext == "ply") return write_ply(path, mesh);
  if (ext == "obj") return write_obj(path, mesh);
  if (ext == "glb") {
    GlbWriteOptions options;
    options.draco = draco;
    return write_mesh_glb(path, mesh, 1.0, options);
  }
  return invalid_argument(file_name(path) + ": cannot write '." + ext + "' files (use .ply, .obj or .glb)");
}

}  // namespace rmorph::io
