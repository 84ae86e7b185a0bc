// The embind table of rmorph's wasm module: names only. Conversions live in conversions.cpp, state in
// model_handle.cpp, the API's shape in rmorph.js, its types in rmorph.d.ts.
#include <emscripten/bind.h>

#include "model_handle.hpp"
#include "scan_io.hpp"

EMSCRIPTEN_BINDINGS(rmorph) {
  using rmorph::wasm::ModelHandle;
  emscripten::class_<ModelHandle>("ModelHandle")
      .constructor<>()
      .function("load", &ModelHandle::load)
      .function("loadStatismo", &ModelHandle::load_statismo)
      .function("info", &ModelHandle::info)
      .function("mean", &ModelHandle::mean)
      .function("df", &ModelHandle::df)
      .function("setExample", &ModelHandle::set_example)
      .function("reconstruct", &ModelHandle::reconstruct)
      .function("reconstructArrays", &ModelHandle::reconstruct_arrays)
      .function("observedRms", &ModelHandle::observed_rms)
      .function("exportGlb", &ModelHandle::export_glb)
      .function("exportMesh", &ModelHandle::export_mesh)
      .function("modelGlb", &ModelHandle::model_glb)
      .function("fitBegin", &ModelHandle::fit_begin)
      .function("fitStep", &ModelHandle::fit_step)
      .function("fitFinish", &ModelHandle::fit_finish)
      .function("fitAbort", &ModelHandle::fit_abort)
      .function("coefficients", &ModelHandle::coefficients)
      .function("caricature", &ModelHandle::caricature)
      .function("complete", &ModelHandle::complete);
  emscripten::function("readPly", &rmorph::wasm::read_ply);
  emscripten::function("readScan", &rmorph::wasm::read_scan);
  emscripten::function("scanFormat", &rmorph::wasm::scan_format);
}
