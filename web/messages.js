// The typed messages between the page (app.js, main thread) and the worker that owns the wasm module
// (worker.js). Every request carries an `id`; the worker answers it with exactly one `done` or `error`
// carrying the same id, after any events the request caused. Events (`progress`, `model`, `example`,
// `reconstruction`) describe state changes and may come from any request. Mesh buffers travel as
// transferables, never copied: the sender gives them up.
//
// Requests, main → worker (handled one at a time, in order):
/**
 * @typedef {{ type: 'init', id: number, modelUrl: string, exampleUrl: string, wasmUrl: string }} InitRequest
 *   Instantiates the wasm module and loads the default model and example (URLs relative to the worker).
 * @typedef {{ type: 'loadModel', id: number, bytes: ArrayBuffer, name: string, sigma2: number | null }} LoadModelRequest
 *   Replaces the model by the .glb in `bytes` (transferred); keeps the current one when that fails. The
 *   current example is kept when it fits the new model's topology. `sigma2` null = the new model's σ².
 * @typedef {{ type: 'loadScan', id: number, bytes: ArrayBuffer, name: string, sigma2: number }} LoadScanRequest
 *   Reads a PLY in the model's topology (`valid` property optional) and makes it the example.
 * @typedef {{ type: 'reconstruct', id: number, sigma2: number }} ReconstructRequest
 *   Reconstructs the current example at σ²_shape = sigma2 (≥ 0, model unit²).
 * @typedef {{ type: 'exportGlb', id: number, sigma2: number }} ExportGlbRequest
 *   The reconstruction at sigma2 as a GLB; `done.result` is { bytes: ArrayBuffer }.
 * @typedef {InitRequest | LoadModelRequest | LoadScanRequest | ReconstructRequest | ExportGlbRequest} Request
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
 * @typedef {{ type: 'model', name: string, info: ModelInfo, mean: DisplayMesh }} ModelEvent
 * @typedef {{ type: 'example', name: string | null, partial: DisplayMesh | null, observed: number }} ExampleEvent
 *   The example as shown: only triangles whose three vertices are observed (positions of missing vertices
 *   are replaced by the mean's, so they stay finite); null when the model has no example.
 * @typedef {{ type: 'reconstruction', sigma2: number, df: number, observedRms: number | null,
 *   positions: Float32Array | null, colors: Float32Array | null }} ReconstructionEvent
 *   positions/colors null when there is no example (df is still the model's df(σ²)).
 * @typedef {{ type: 'done', id: number, result?: object }} DoneReply
 * @typedef {{ type: 'error', id: number | null, message: string }} ErrorReply
 *   id null: an error outside any request (e.g. the worker's own script failed).
 */

export const REQUEST = Object.freeze({
  init: 'init',
  loadModel: 'loadModel',
  loadScan: 'loadScan',
  reconstruct: 'reconstruct',
  exportGlb: 'exportGlb',
});

export const EVENT = Object.freeze({
  progress: 'progress',
  model: 'model',
  example: 'example',
  reconstruction: 'reconstruction',
  done: 'done',
  error: 'error',
});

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
