// The state the page keeps in wasm: one model and the Reconstructor of the current example. Glue only:
// every computation is a call into core/ (DESIGN.md §3: wasm/ never holds algorithms). Methods return a
// result value or { error } (error_to_js); no exception crosses into JS.
#pragma once

#include <emscripten/val.h>

#include <memory>
#include <optional>
#include <string>

#include "rmorph/fit/fit.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/model/morphable_model.hpp"

namespace rmorph::wasm {

class ModelHandle {
 public:
  /// An empty handle; `load` fills it (embind owns construction, so no factory returns a handle).
  ModelHandle() = default;
  /// Parses a model GLB into this handle: undefined or { error }. On error the handle stays as it was.
  emscripten::val load(const emscripten::val& bytes, const std::string& name);
  /// A statismo / Basel Face Model file's content, read on the JS side by an HDF5 reader (StatismoContent
  /// in rmorph.d.ts: the datasets of io::StatismoContent as { dims, values } typed arrays, plus `unit`),
  /// validated and converted by io::model_from_statismo: undefined or { error } ("NAME: …").
  emscripten::val load_statismo(const emscripten::val& content, const std::string& name);

  emscripten::val info() const;
  emscripten::val mean() const;
  double df(double sigma2) const;
  /// undefined or { error }.
  emscripten::val set_example(const emscripten::val& mesh);
  /// MeshData or { error }.
  emscripten::val reconstruct(double sigma2_shape, double sigma2_texture) const;
  /// Only the arrays the viewer updates: { positions, colors, normals (area-weighted unit vertex normals) }
  /// of `reconstruct`, no triangles copied (the σ² slider's hot path); colors are null unless
  /// `with_colors` (they depend on σ²_texture only). positions and normals are views of this handle's
  /// buffers, valid until the next call into the module (rmorph.js copies them at once); colors is a copy.
  /// { error } without example or for a bad σ².
  emscripten::val reconstruct_arrays(double sigma2_shape, double sigma2_texture, bool with_colors) const;
  /// number or { error }.
  emscripten::val observed_rms(double sigma2_shape) const;
  /// Uint8Array or { error }.
  emscripten::val export_glb(const emscripten::val& mesh) const;
  /// `mesh` (MeshData, model frame) as `format` "glb" (metres), "ply" or "obj" (the unit of the frame):
  /// in the model's frame when `pose` is null, else mapped into a fitted scan's frame by `pose`
  /// ({ scale, rotation: 9 numbers row-major, translation: 3 }, model → scan as fitFinish gives it; the
  /// GLB then declares the scan unit the pose implies, fit::nearest_scan_meters_per_unit). Uint8Array or
  /// { error }.
  emscripten::val export_mesh(const emscripten::val& mesh, const std::string& format, const emscripten::val& pose) const;
  emscripten::val model_glb() const;

  // --- Fitting a scan in any topology (core/fit), stepped so the worker can report progress ------------
  /// Starts a fit of `scan` (MeshData in its own frame and unit). `options`: { iterations?, seed?,
  /// unitsPerMetre? } (defaults: FitOptions'; the scan's unit guessed). `progress` (a JS function
  /// (phase, fraction, message) or undefined) receives the alignment's reports during this call.
  /// Returns { iterations, alignment: { rms, overlap, start } | null } or { error }.
  emscripten::val fit_begin(const emscripten::val& scan, const std::string& name, const emscripten::val& options,
                            const emscripten::val& progress);
  /// One Gauss–Newton step: { iteration, iterations, components, samples, matched, rms (scan units) } or
  /// { error }.
  emscripten::val fit_step();
  /// The fit's outcome, and the current example becomes the scan resampled into model topology (so
  /// `reconstruct` gives eq. 8 at any σ² on its observed part). Returns { approximation, warped (MeshData,
  /// model frame and unit), scan (the scan's positions mapped into the model frame: Float32Array 3·m),
  /// distance (Float32Array n, closest distance of each approximation vertex to the scan in MODEL units;
  /// -1 where unmatched), matchedFraction, observedRms (model units), poseScale, alpha, beta
  /// (Float64Array), gamma (expression coefficients, empty without an expression part) } or { error }.
  /// Ends the fit session either way.
  emscripten::val fit_finish();
  /// Drops a fit in progress (nothing to do when none is).
  void fit_abort();

  // --- The current example's coefficients and the explore helpers of morphable_model.hpp ---------------
  /// { alpha, beta, gamma } (Float64Array; gamma empty without an expression part) of the reconstruction
  /// at σ² (eq. 8), or { error }.
  emscripten::val coefficients(double sigma2_shape, double sigma2_texture) const;
  /// model::caricature(α, β, factor) (α, β Float64Array, zero-padded): MeshData or { error }.
  emscripten::val caricature(const emscripten::val& alpha, const emscripten::val& beta, double factor) const;
  /// The completion (fit::complete) of the current example by its reconstruction at σ²:
  /// { mesh: MeshData, observed: Uint8Array n } or { error }.
  emscripten::val complete(double sigma2_shape, double sigma2_texture) const;

 private:
  void install(model::MorphableModel&& model);  // replaces the model, dropping what pointed into the old
  std::unique_ptr<model::MorphableModel> model_;  // stable address for the Reconstructor
  std::optional<model::Reconstructor> example_;
  mesh::Mesh example_mesh_;  // the example given to the Reconstructor (model topology, `valid` mask)
  std::unique_ptr<mesh::Mesh> fit_scan_;  // stable address for the Fitter
  std::shared_ptr<const fit::PreparedModel> prepared_;  // of model_, made by the first fit
  // What every example's eq. 8 shares, made by the first example: s̄ + Cα of model_->shape in the panel
  // layout (a second copy of C: 2.5 MB for the default model, 119 MB at 50,000 vertices × 199; the σ²
  // slider's positions come from it), the joint [C_s | C_e] of an expression model, and the probes of
  // the bases' orthogonality (InferenceBasis).
  std::shared_ptr<const model::InferenceBasis> basis_;
  // reconstruct_arrays' output, kept between calls (it returns views of these; rmorph.js copies them).
  mutable mesh::Mesh slider_mesh_;
  mutable Matrix3Xf slider_normals_;
  const std::shared_ptr<const model::InferenceBasis>& inference_basis();
  std::optional<fit::Fitter> fitter_;
};

/// MeshData or { error }.
emscripten::val read_ply(const emscripten::val& bytes, const std::string& name);

}  // namespace rmorph::wasm
