// The state the page keeps in wasm: one model and the Reconstructor of the current example. Glue only:
// every computation is a call into core/ (DESIGN.md §3: wasm/ never holds algorithms). Methods return a
// result value or { error } (error_to_js); no exception crosses into JS.
#pragma once

#include <emscripten/val.h>

#include <memory>
#include <optional>
#include <string>

#include "rmorph/model/morphable_model.hpp"

namespace rmorph::wasm {

class ModelHandle {
 public:
  /// An empty handle; `load` fills it (embind owns construction, so no factory returns a handle).
  ModelHandle() = default;
  /// Parses a model GLB into this handle: undefined or { error }. On error the handle stays as it was.
  emscripten::val load(const emscripten::val& bytes, const std::string& name);

  emscripten::val info() const;
  emscripten::val mean() const;
  double df(double sigma2) const;
  /// undefined or { error }.
  emscripten::val set_example(const emscripten::val& mesh);
  /// MeshData or { error }.
  emscripten::val reconstruct(double sigma2_shape, double sigma2_texture) const;
  /// number or { error }.
  emscripten::val observed_rms(double sigma2_shape) const;
  /// Uint8Array or { error }.
  emscripten::val export_glb(const emscripten::val& mesh) const;
  emscripten::val model_glb() const;

 private:
  std::unique_ptr<model::MorphableModel> model_;  // stable address for the Reconstructor
  std::optional<model::Reconstructor> example_;
};

/// MeshData or { error }.
emscripten::val read_ply(const emscripten::val& bytes, const std::string& name);

}  // namespace rmorph::wasm
