// readScan for the page: any mesh format rmorph reads (PLY, OBJ, STL, glTF/GLB), from bytes, through the
// same core readers as the CLI (core/src/io). Draco-compressed glTF is decompressed by the JS layer first
// (wasm/draco_gltf.js). The files a scan refers to (an OBJ's .mtl and texture, a glTF's external
// buffers and images) come from a JS lookup function (rmorph.js findRelated over the files given), called
// by the core reader through MeshReadOptions::open_related exactly as the CLI's reads the folder.
#include "scan_io.hpp"

#include "conversions.hpp"
#include "rmorph/io/mesh_io.hpp"

namespace rmorph::wasm {

emscripten::val read_scan(const emscripten::val& bytes, const std::string& name, const emscripten::val& find_related) {
  io::MeshReadOptions options;
  if (find_related.typeOf().as<std::string>() == "function") {
    options.open_related = [find_related](const std::string& related) -> StatusOr<std::vector<std::uint8_t>> {
      const emscripten::val found = find_related(related);
      if (found.isUndefined() || found.isNull()) return not_found(related + ": not among the files given");
      return bytes_from_js(found);
    };
  }
  auto m = io::read_mesh_bytes(bytes_from_js(bytes), name, options);
  if (!m.ok()) return error_to_js(m.status());
  return mesh_to_js(*m);
}

std::string scan_format(const emscripten::val& bytes, const std::string& name) {
  return io::mesh_format_name(io::detect_mesh_format(bytes_from_js(bytes), name));
}

}  // namespace rmorph::wasm
