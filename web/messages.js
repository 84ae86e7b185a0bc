// The typed messages between the page (app.js, main thread) and the worker that owns the wasm module
// (worker.js). Every request carries an `id`; the worker answers it with exactly one `done` or `error`
// carrying the same id, after any events the request caused. Events (`progress`, `model`, `example`,
// `reconstruction`, ...) describe state changes and may come from any request. Mesh buffers travel as
// transferables, never copied: the sender gives them up.
//
// Requests, main → worker (handled one at a time, in order):
/**
 * @typedef {{ type: 'init', id: number, modelUrl: string, exampleUrl: string, wasmUrl: string }} InitRequest
 *   Instantiates the wasm module and loads the default model and example (URLs relative to the worker).
 * @typedef {{ type: 'loadModel', id: number, bytes: ArrayBuffer, name: string, sigma2: number | null }} LoadModelRequest
 *   Replaces the model by the .glb in `bytes` (transferred); keeps the current one when that fails. The
 *   current example is kept when it fits the new model's topology. `sigma2` null = the new model's σ².
 * @typedef {{ type: 'loadScan', id: number, bytes: ArrayBuffer, name: string, sigma2: number, fit?: boolean,
 *   related?: { name: string, bytes: ArrayBuffer }[], maxBytes?: number }} LoadScanRequest
 *   Reads a scan (PLY, OBJ, STL, glTF/GLB, Draco too). A PLY in the model's topology (same vertex count
 *   and triangles; `valid` optional) becomes the example as it is, unless `fit` is true; any other mesh is
 *   aligned and fitted (core/fit), then its resampling into model topology becomes the example.
 *   Files in parts: `related` are the other files given with it (transferred too), and `bytes` may be a
 *   .zip; the worker picks the one mesh file among them all (parts.js gatherScanParts: the first by name
 *   when there are several) and gives the rest to readScan as the files it refers to (an OBJ's .mtl and
 *   images, a .gltf's .bin and images). `maxBytes`: the most a .zip may unpack to (default MAX_SCAN_BYTES).
 *   `done.result` is { kind: 'registered' | 'fitted', ms, vertices?, matchedFraction?, name (the mesh file
 *   read), notes (string[]: several mesh files given, parts referred to but not given), warnings (string[],
 *   fitted only: why the fit may be poor, fit::FitResult::warnings) }.
 * @typedef {{ type: 'reconstruct', id: number, sigma2: number }} ReconstructRequest
 *   Reconstructs the current example at σ²_shape = sigma2 (≥ 0, model unit²).
 * @typedef {{ type: 'brush', id: number, points: Float32Array, radius: number, restore: boolean, sigma2: number }} BrushRequest
 *   Marks the example's observed vertices within `radius` (model unit) of any of `points` (3·m floats, the
 *   model frame) missing (or, `restore`, observed again) and re-infers eq. 8 from the rest; the hole error
 *   (mean |reconstruction − example| over the brushed vertices, whose positions stay the truth) joins the
 *   reconstruction and slider-state events. `done.result` is { brushed: vertices brushed out }.
 * @typedef {{ type: 'brushReset', id: number, sigma2: number }} BrushResetRequest  undoes every brush stroke.
 * @typedef {{ type: 'textureSigma2', id: number, sigma2Texture: number, sigma2: number }} TextureSigma2Request
 *   Sets the colour σ² (σ²_texture ≥ 0, colour unit²) of every later reconstruction, completion and
 *   export; re-sends the reconstruction at `sigma2` with its colours, and the completion.
 * @typedef {{ type: 'plain', id: number }} PlainRequest
 *   The reconstruction of the current example at σ² = 0 (plain PCA), for the side-by-side comparison:
 *   `done.result` is { positions, colors, normals } or null without example.
 * @typedef {{ type: 'complete', id: number, sigma2: number }} CompleteRequest
 *   The completion (core/fit complete) of the current example by its reconstruction at sigma2.
 * @typedef {{ sigma2: number, factor: number, shapeOffsets: number[], textureOffsets: number[],
 *   morphTo: 'none' | 'mean' | 'fit' | 'pinned', t: number }} ExploreParams
 *   The explore face: factor · ((1 − t)(base + offsets) + t · second face), base = the reconstruction's
 *   coefficients at sigma2 (or a random face, or the mean without example).
 * @typedef {{ type: 'explore', id: number, random?: number | null, useCurrent?: boolean, pin?: boolean,
 *   polymorph?: { source: string, weight: number }[] } & ExploreParams} ExploreRequest
 *   `random`: a seed, the base becomes a random face; `useCurrent`: back to the reconstruction; `pin`:
 *   remember the current base (with offsets) as the morph's second face and one more polymorph face;
 *   `polymorph`: the base becomes eq. 1's blend Σ wᵢSᵢ / Σ wᵢ of the named faces ('current', 'mean',
 *   'fit', 'pin-i', 'training-i'); refused when the weights sum to 0.
 * @typedef {{ type: 'export', id: number, what: 'reconstruction' | 'completion' | 'explored' | 'model',
 *   frame: 'scan' | 'model', format: 'glb' | 'ply' | 'obj', draco?: boolean, sigma2: number,
 *   explore?: ExploreParams }} ExportRequest
 *   A face (or the model, a model GLB) as a file, in a fitted scan's frame or the model's;
 *   `done.result` is { bytes: ArrayBuffer, frame: the frame written, name: a file name }.
 * @typedef {{ type: 'coefficients', id: number, what: string, sigma2: number, explore?: ExploreParams }} CoefficientsRequest
 *   The face's coefficients as the JSON `rmorph export --coefficients` reads; `done.result` is { text, name }.
 * @typedef {{ type: 'review', id: number, index: number, factor: number }} ReviewRequest
 *   Training example `index` with its coefficients scaled by `factor` (eq. 10; 2: caricature, −1: anti-face),
 *   for models that carry their training coefficients; `done.result` is { name, positions, colors }.
 * @typedef {{ type: 'recycle', buffers: ArrayBuffer[] }} RecycleMessage
 *   Not a request (no id, no reply, handled at once rather than queued): a reconstruction's arrays given
 *   back after the page copied them into its meshes, for the worker to fill again on the next σ² move
 *   instead of allocating fresh ones (a new 600 KB array at 50,000 vertices cost ~1.5 ms on the test machine,
 *   refilling an old one 0.008 ms).
 * @typedef {InitRequest | LoadModelRequest | LoadScanRequest | ReconstructRequest | BrushRequest |
 *   BrushResetRequest | TextureSigma2Request | PlainRequest | CompleteRequest |
 *   ExploreRequest | ExportRequest | CoefficientsRequest | ReviewRequest} Request
 */
//
// Events and replies, worker → main:
/**
 * @typedef {{ positions: Float32Array, colors: Float32Array | null, triangles: Uint32Array }} DisplayMesh
 *   3·n positions (model unit), 3·n linear RGB or null, 3·f indices (CCW from outside).
 * @typedef {{ vertices: number, triangles: number, shapeComponents: number, textureComponents: number,
 *   sigma2Shape: number, sigma2Texture: number, unit: string, examples: number, generator: string,
 *   shapeStddev: Float64Array }} ModelInfo  (a plain copy of rmorph's ModelInfo)
 * @typedef {{ type: 'progress', phase: string, fraction: number, message: string }} ProgressEvent
 *   fraction in [0, 1] of the current request, or -1 when unknown.
 * @typedef {{ type: 'model', name: string, info: ModelInfo, mean: DisplayMesh, training: { names: string[] } | null }} ModelEvent
 *   training: the names of the training examples when the model file carries their coefficients.
 * @typedef {{ type: 'example', name: string | null, kind: 'registered' | 'fitted' | null, partial: DisplayMesh | null,
 *   observed: number, brushed?: number }} ExampleEvent
 *   The scan panel: for a registered example (kind 'registered') only its observed triangles; for a fitted
 *   scan its own mesh mapped into the model's frame and unit. `observed`: observed vertices in model topology.
 *   (Missing vertices of a registered example take the mean's positions, so they stay finite.) null
 *   when the model has no example. `brushed`: vertices the brush removed (shown as missing).
 * @typedef {{ type: 'reconstruction', sigma2: number, df: number, observedRms: number | null, holeError: number | null,
 *   positions: Float32Array | null, colors: Float32Array | null, distance: Float32Array | null }} ReconstructionEvent
 *   positions/colors null when there is no example (df is still the model's df(σ²)); distance: per
 *   vertex |reconstruction − example| on the example's observed vertices, brushed ones included (model
 *   unit), −1 on missing ones; holeError: their mean over the brushed vertices, null without a brush.
 * @typedef {{ type: 'approximation', mesh: DisplayMesh | null, distance: Float32Array | null,
 *   observedRms: number | null, matchedFraction: number | null }} ApproximationEvent
 *   The fit's SND approximation and its closest distance to the scan (model unit, −1 unmatched); null
 *   for an example that was not fitted.
 * @typedef {{ type: 'completion', sigma2: number, mesh: DisplayMesh | null, observed: Uint8Array | null }} CompletionEvent
 * @typedef {{ type: 'curves', sigma2: Float64Array, df: Float64Array, rms: Float64Array | null }} CurvesEvent
 *   df and observed RMS (model unit) at every slider position.
 * @typedef {{ type: 'sliderStates', pending: boolean, sigma2?: Float64Array, df?: Float64Array, rms?: Float64Array,
 *   positions?: Float32Array, normals?: Float32Array, distance?: Float32Array, holeCurve?: Float64Array | null,
 *   holeOfMean?: number | null }} SliderStatesEvent
 *   With a brushed region, also (for any model size) the hole error at every slider position (holeCurve,
 *   model unit) and that of the mean face (holeOfMean): the U-curve.
 *   For models up to about 58,000 vertices, after each example: first { pending: true } (the states are
 *   being computed, one position per worker task, after the page is interactive) or { pending: false }
 *   alone (there will be none, or they were cancelled); then, complete, the reconstruction at every
 *   slider position p (σ² = sigma2[p]), positions and normals 3n floats and distance n floats per
 *   position, one after the other. The page shows a σ² move from these without asking
 *   (ReconstructionEvent's fields, position by position); until they arrive, moves ask the worker.
 * @typedef {{ type: 'explore', positions: Float32Array, colors: Float32Array | null, base: string,
 *   pinned: boolean, pins: number, fitted: boolean }} ExploreEvent
 * @typedef {{ type: 'done', id: number, result?: object }} DoneReply
 * @typedef {{ type: 'error', id: number | null, message: string }} ErrorReply
 *   id null: an error outside any request (e.g. the worker's own script failed).
 */

export const REQUEST = Object.freeze({
  init: 'init',
  loadModel: 'loadModel',
  loadScan: 'loadScan',
  reconstruct: 'reconstruct',
  brush: 'brush',
  brushReset: 'brushReset',
  plain: 'plain',
  textureSigma2: 'textureSigma2',
  export: 'export',
  coefficients: 'coefficients',
  complete: 'complete',
  explore: 'explore',
  review: 'review',
  recycle: 'recycle',
});

export const EVENT = Object.freeze({
  progress: 'progress',
  model: 'model',
  example: 'example',
  approximation: 'approximation',
  reconstruction: 'reconstruction',
  completion: 'completion',
  curves: 'curves',
  sliderStates: 'sliderStates',
  explore: 'explore',
  done: 'done',
  error: 'error',
});

/** The largest scan file the page opens (bytes), and the most vertices it fits (the worker checks). */
export const MAX_SCAN_BYTES = 256 * 1024 * 1024;
export const MAX_SCAN_VERTICES = 2_000_000;
/** The largest model file the page opens (bytes). */
export const MAX_MODEL_BYTES = 1024 * 1024 * 1024;

/** The buffers of a DisplayMesh, for postMessage's transfer list. */
export function meshTransfer(mesh) {
  if (!mesh) return [];
  return [mesh.positions, mesh.colors, mesh.triangles].filter(Boolean).map((a) => a.buffer);
}

/** A typed array that owns its whole buffer (so transferring it gives away nothing else). */
export function ownBuffer(array) {
  if (!array) return array;
  const shared = typeof SharedArrayBuffer !== 'undefined' && array.buffer instanceof SharedArrayBuffer;
  if (!shared && array.byteOffset === 0 && array.byteLength === array.buffer.byteLength) return array;
  return array.slice();
}
