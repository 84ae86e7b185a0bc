// The wasm module's scan reading (see scan_io.cpp).
#pragma once

#include <emscripten/val.h>

#include <string>

namespace rmorph::wasm {

/// Bytes (Uint8Array) of a PLY, OBJ, STL or glTF/GLB → MeshData, or { error } naming `name`.
/// `find_related`: a JS function (relatedName: string) → Uint8Array | undefined that gives the files the
/// scan refers to (an OBJ's .mtl and texture, a glTF's .bin and images) by the name written in it (for
/// glTF the URI percent-decoded, a path below the scan's folder); undefined or null: none are given
/// (an OBJ is then read without texture colours, a glTF with external parts is refused).
emscripten::val read_scan(const emscripten::val& bytes, const std::string& name, const emscripten::val& find_related);
/// "PLY", "OBJ", "STL", "glTF" or "unknown" (io::detect_mesh_format).
std::string scan_format(const emscripten::val& bytes, const std::string& name);

}  // namespace rmorph::wasm
