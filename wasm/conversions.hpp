// Conversions between JS values and rmorph types for the embind layer. A mesh crosses the boundary as a
// plain object of flat typed arrays (MeshData in rmorph.d.ts), copied both ways.
#pragma once

#include <emscripten/val.h>

#include <cstdint>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/io/statismo.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::wasm {

/// Copies a Uint8Array (or any array-like of numbers) into bytes.
std::vector<std::uint8_t> bytes_from_js(const emscripten::val& array);
/// A new Uint8Array holding a copy of `bytes`.
emscripten::val bytes_to_js(const std::vector<std::uint8_t>& bytes);

/// MeshData → Mesh. Errors (kInvalidArgument) name the field: "positions must have a length divisible by
/// 3", "valid has 10 entries for 12 vertices". Does not run mesh::validate.
StatusOr<mesh::Mesh> mesh_from_js(const emscripten::val& data);
/// Mesh → MeshData (copies).
emscripten::val mesh_to_js(const mesh::Mesh& mesh);

/// StatismoContent (rmorph.d.ts) → io::StatismoContent. Absent datasets stay absent (the conversion names
/// them); a dataset is { dims: number[], values: typed array or array of numbers }. Errors
/// (kInvalidData) name the field: "shape.basis.values has 12 numbers for dims 75 × 10".
StatusOr<io::StatismoContent> statismo_from_js(const emscripten::val& content);

/// { error: message } — the JS layer turns it into a thrown Error.
emscripten::val error_to_js(const Status& status);

}  // namespace rmorph::wasm
