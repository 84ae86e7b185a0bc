// readScan for the page: any mesh format rmorph reads (PLY, OBJ, STL, glTF/GLB), from bytes, through the
// same core readers as the CLI (core/src/io). Draco-compressed glTF is decompressed by the JS layer first
// (wasm/draco_gltf.js); an OBJ's .mtl and texture are not available from bytes alone.
#include "scan_io.hpp"

#include "conversions.hpp"
#include "rmorph/io/mesh_io.hpp"

namespace rmorph::wasm {

emscripten::val read_scan(const emscripten::val& bytes, const std::string& name) {
  auto m = io::read_mesh_bytes(bytes_from_js(bytes), name);
  if (!m.ok()) return error_to_js(m.status());
  return mesh_to_js(*m);
}

std::string scan_format(const emscripten::val& bytes, const std::string& name) {
  return io::mesh_format_name(io::detect_mesh_format(bytes_from_js(bytes), name));
}

}  // namespace rmorph::wasm
