// The wasm module's scan reading (see scan_io.cpp).
#pragma once

#include <emscripten/val.h>

#include <string>

namespace rmorph::wasm {

/// Bytes (Uint8Array) of a PLY, OBJ, STL or glTF/GLB → MeshData, or { error } naming `name`.
emscripten::val read_scan(const emscripten::val& bytes, const std::string& name);
/// "PLY", "OBJ", "STL", "glTF" or "unknown" (io::detect_mesh_format).
std::string scan_format(const emscripten::val& bytes, const std::string& name);

}  // namespace rmorph::wasm
