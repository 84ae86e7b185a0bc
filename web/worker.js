// The module worker that owns rmorph's wasm module: the only code of the page that calls it. It answers the
// requests of messages.js one at a time, in order; every exception becomes an `error` reply with the
// Error's message. Long work cannot be interrupted from inside (single-threaded wasm): the page cancels by
// terminating this worker and starting a new one. A fit is stepped from here (one Gauss–Newton step at a
// time) only to report progress between steps.

import { REQUEST, EVENT, meshTransfer, ownBuffer, MAX_SCAN_BYTES, MAX_SCAN_VERTICES } from './messages.js';
import { gatherScanParts, isZip } from './parts.js';
import { Sigma2Scale } from './sigma2-scale.js';
import { isHdf5, readStatismo } from './statismo.js';
import { compressDracoGlb } from './draco_gltf.js';

/** @type {import('./rmorph.js').Rmorph | null} */
let rm = null;
/** @type {import('./rmorph.js').Model | null} */
let model = null;
let modelName = '';
/** The current example in model topology as given to setExample (MeshData), its file name, and how it came. */
let example = null;
// The brush (REQUEST.brush): 1 where the user removed an observed vertex of `example` (then missing for eq. 8;
// `example` keeps its position as the truth the hole error is measured against); null when nothing is brushed.
let brushed = null;
// σ²_texture of the colours shown and exported (REQUEST.textureSigma2; null: the model's own estimate).
let textureSigma2 = null;
const sigma2Texture = () => textureSigma2 ?? model.info.sigma2Texture;
let exampleName = null;
let exampleKind = null; // 'registered' (a PLY in the model's topology) | 'fitted' (a scan fitted by core/fit)
/** Coefficients of the fitted approximation (α, β), for the morph; null without a fit. */
let fitted = null;
/** σ²-indexed curves of the current example: observed RMS at every slider position (model unit). */
let curves = null;
/** Explore state: the base face's coefficients ('current' = the reconstruction at σ², or a random face). */
let exploreBase = { kind: 'current', alpha: null, beta: null };
let pinned = null; // { alpha, beta } of a pinned face, the morph's second face
let pins = []; // every face pinned since the model was opened ({ alpha, beta }), the polymorph's choices
let dracoDecoder = null;
let dracoEncoder = null; // npm draco3d's encoder, loaded on the first Draco export

const post = (message, transfer = []) => self.postMessage(message, transfer);
const progress = (phase, fraction, message) => post({ type: EVENT.progress, phase, fraction, message });

/** The message of anything thrown: Errors keep theirs; a bare number is a C++ exception that escaped. */
function messageOf(e) {
  if (e instanceof Error) return e.message || e.name;
  if (typeof e === 'number') return `internal error in the wasm module (C++ exception ${e})`;
  return String(e);
}

/** Fetches a file of the page as bytes, reporting download progress in [from, to] of the request. */
async function fetchBytes(url, phase, message, from, to) {
  progress(phase, from, message);
  let response;
  try {
    response = await fetch(url);
  } catch (e) {
    throw new Error(`${url}: could not be downloaded (${messageOf(e)})`);
  }
  if (!response.ok) throw new Error(`${url}: could not be downloaded (HTTP ${response.status})`);
  const total = Number(response.headers.get('Content-Length')) || 0;
  if (!response.body || !total) return new Uint8Array(await response.arrayBuffer());
  const bytes = new Uint8Array(total);
  const reader = response.body.getReader();
  let received = 0;
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    if (received + value.length > total) throw new Error(`${url}: longer than its Content-Length`);
    bytes.set(value, received);
    received += value.length;
    progress(phase, from + (to - from) * (received / total), message);
  }
  return received === total ? bytes : bytes.subarray(0, received);
}

/** A plain, cloneable copy of the model's info, with whether it carries training coefficients. */
function plainInfo(info) {
  return {
    vertices: info.vertices,
    triangles: info.triangles,
    shapeComponents: info.shapeComponents,
    textureComponents: info.textureComponents,
    sigma2Shape: info.sigma2Shape,
    sigma2Texture: info.sigma2Texture,
    unit: info.unit,
    examples: info.examples,
    generator: info.generator,
    shapeStddev: Float64Array.from(info.shapeStddev),
  };
}

/**
 * Whether a model GLB carries its training examples' coefficients (for the review panel): models written by
 * `rmorph train` have asset.extras.rmorph.training = { names, alpha: [[k_s]], beta: [[k_t]] } (core/io
 * model_file). Returns { names, alpha, beta } or null.
 */
function trainingOf(bytes) {
  try {
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    if (bytes.length < 20 || view.getUint32(0, true) !== 0x46546c67) return null;
    const length = view.getUint32(12, true);
    const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + length)));
    const t = json?.asset?.extras?.rmorph?.training;
    if (!t || !Array.isArray(t.names) || !Array.isArray(t.alpha) || t.alpha.length !== t.names.length) return null;
    return { names: t.names.map(String), alpha: t.alpha, beta: Array.isArray(t.beta) ? t.beta : null };
  } catch {
    return null;
  }
}
let training = null;

/**
 * The registered example as shown: the model's triangles whose three vertices are observed; missing
 * vertices take the mean's position (they belong to no shown triangle, but keep bounding boxes and
 * normals finite).
 */
function partialForDisplay(ex, mean) {
  const n = mean.positions.length / 3;
  const valid = ex.valid;
  const positions = Float32Array.from(ex.positions);
  let observed = n;
  if (valid) {
    observed = 0;
    for (let i = 0; i < n; ++i) {
      if (valid[i]) ++observed;
      else positions.set(mean.positions.subarray(3 * i, 3 * i + 3), 3 * i);
    }
  }
  const tri = mean.triangles;
  let triangles = tri.slice();
  if (valid) {
    let f = 0;
    for (let t = 0; t < tri.length; t += 3) {
      const a = tri[t], b = tri[t + 1], c = tri[t + 2];
      if (valid[a] && valid[b] && valid[c]) {
        triangles[f++] = a; triangles[f++] = b; triangles[f++] = c;
      }
    }
    triangles = triangles.slice(0, f);
  }
  const colors = ex.colors ? Float32Array.from(ex.colors) : null;
  return { mesh: { positions, colors, triangles }, observed };
}

function countObserved(ex) {
  if (!ex.valid) return ex.positions.length / 3;
  let k = 0;
  for (const v of ex.valid) if (v) ++k;
  return k;
}

/** The example eq. 8 sees: `example` with the brushed vertices missing (itself when nothing is brushed). */
function effectiveExample() {
  if (!example || !brushed) return example;
  const n = brushed.length, valid = new Uint8Array(n);
  for (let i = 0; i < n; ++i) valid[i] = (example.valid ? example.valid[i] : 1) && !brushed[i] ? 1 : 0;
  return { ...example, valid };
}

/**
 * The hole error: the mean distance |x_i − s_i| over the brushed vertices i between `positions` (3n, a
 * reconstruction) and the example's own positions there (the truth the brush hid), model unit; null
 * when nothing is brushed.
 */
function holeError(positions) {
  if (!brushed) return null;
  const p = example.positions;
  let sum = 0, count = 0;
  for (let i = 0; i < brushed.length; ++i) {
    if (!brushed[i]) continue;
    const dx = positions[3 * i] - p[3 * i], dy = positions[3 * i + 1] - p[3 * i + 1], dz = positions[3 * i + 2] - p[3 * i + 2];
    sum += Math.sqrt(dx * dx + dy * dy + dz * dz);
    count += 1;
  }
  return count ? sum / count : null;
}

function postModel() {
  const mean = model.mean();
  const shown = { positions: ownBuffer(mean.positions), colors: ownBuffer(mean.colors), triangles: ownBuffer(mean.triangles) };
  post({ type: EVENT.model, name: modelName, info: plainInfo(model.info), mean: shown,
         training: training ? { names: training.names } : null }, meshTransfer(shown));
}

/** The scan panel: for a registered example its observed triangles; for a fitted scan, `scanShown`. */
function postExample(scanShown = null) {
  if (!example) {
    post({ type: EVENT.example, name: null, kind: null, partial: null, observed: 0 });
    return;
  }
  const shown = effectiveExample();
  const mesh = scanShown ?? partialForDisplay(shown, model.mean()).mesh;
  post({ type: EVENT.example, name: exampleName, kind: exampleKind, partial: mesh, observed: countObserved(shown),
         brushed: brushed ? countObserved(example) - countObserved(shown) : 0 },
    meshTransfer(mesh));
}

/** df and observed RMS at every slider position (the two small plots), once per example. */
function postCurves() {
  const scale = new Sigma2Scale(model.info.sigma2Shape);
  const n = scale.max + 1;
  const sigma2 = new Float64Array(n), df = new Float64Array(n);
  const rms = example ? new Float64Array(n) : null;
  for (let p = 0; p < n; ++p) {
    sigma2[p] = scale.sigma2At(p);
    df[p] = model.df(sigma2[p]);
    if (rms) rms[p] = model.observedRms(sigma2[p]);
  }
  curves = { sigma2, df, rms };
  post({ type: EVENT.curves, sigma2, df, rms });
}

/** The observed RMS at σ²: from the curve when σ² is one of its positions, else computed. */
function observedRmsAt(sigma2) {
  if (curves?.rms) {
    const i = curves.sigma2.indexOf(sigma2);
    if (i >= 0) return curves.rms[i];
  }
  return model.observedRms(sigma2);
}

// Buffers the page gave back (REQUEST.recycle), refilled by the next reconstruction instead of new ones.
const spareBuffers = [];
const MAX_SPARE_BUFFERS = 12;

let recycledArrays = 0; // how many arrays float32() served from spareBuffers (sent with each reconstruction)

/** A Float32Array of `length` on a recycled buffer of exactly that size, or a new one. */
function float32(length) {
  const i = spareBuffers.findIndex((b) => b.byteLength === 4 * length);
  if (i < 0) return new Float32Array(length);
  recycledArrays += 1;
  return new Float32Array(spareBuffers.splice(i, 1)[0]);
}

/** Per vertex |reconstruction − example| over the observed vertices (model unit), −1 elsewhere (into `d`). */
function distanceToExample(positions, d = float32(positions.length / 3)) {
  const n = positions.length / 3;
  const p = example.positions, valid = example.valid;
  for (let i = 0; i < n; ++i) {
    if (valid && !valid[i]) { d[i] = -1; continue; }
    const dx = positions[3 * i] - p[3 * i], dy = positions[3 * i + 1] - p[3 * i + 1], dz = positions[3 * i + 2] - p[3 * i + 2];
    d[i] = Math.sqrt(dx * dx + dy * dy + dz * dz);
  }
  return d;
}

/** Absolute milliseconds (comparable between the page and this worker). */
const clock = () => performance.timeOrigin + performance.now();

function postReconstruction(sigma2, { withDistance = true, withColors = true, sentAt = null } = {}) {
  if (!Number.isFinite(sigma2) || sigma2 < 0) throw new Error(`σ² must be a number ≥ 0 (got ${sigma2})`);
  const t0 = performance.now();
  const startedAt = clock();
  const df = model.df(sigma2);
  if (!example) {
    post({ type: EVENT.reconstruction, sigma2, df, observedRms: null, positions: null, colors: null, distance: null });
    return;
  }
  const n3 = 3 * model.info.vertices;
  const r = model.reconstructArrays(sigma2, sigma2Texture(), withColors, { positions: float32(n3), normals: float32(n3) });
  const positions = ownBuffer(r.positions);
  const colors = ownBuffer(r.colors);
  const normals = ownBuffer(r.normals);
  const observedRms = observedRmsAt(sigma2);
  const distance = withDistance ? distanceToExample(positions) : null;
  const hole = holeError(positions);
  const workerMs = performance.now() - t0;
  post({ type: EVENT.reconstruction, sigma2, df, observedRms, holeError: hole, positions, colors, normals, distance, workerMs, recycledArrays,
         queueMs: sentAt === null ? null : startedAt - sentAt, postedAt: clock() },
    [positions, colors, normals, distance].filter(Boolean).map((a) => a.buffer));
}

function postCompletion(sigma2) {
  if (!example) {
    post({ type: EVENT.completion, sigma2, mesh: null, observed: null });
    return;
  }
  const c = model.complete(sigma2, sigma2Texture());
  const mesh = { positions: ownBuffer(c.mesh.positions), colors: ownBuffer(c.mesh.colors), triangles: ownBuffer(c.mesh.triangles) };
  const observed = ownBuffer(c.observed);
  post({ type: EVENT.completion, sigma2, mesh, observed }, [...meshTransfer(mesh), observed.buffer]);
}

/** Makes `ex` the example, naming the file in the error if the model refuses it; restores the old one then. */
function setExample(ex, name, kind) {
  try {
    model.setExample(ex);
  } catch (e) {
    if (example) {
      try { model.setExample(example); } catch { example = null; exampleName = null; exampleKind = null; }
    }
    const m = messageOf(e);
    throw new Error(m.includes(name) ? m : `${name}: ${m}`);
  }
  example = ex;
  exampleName = name;
  exampleKind = kind;
  brushed = null;
}

/** Whether a mesh is in the model's topology: the model's vertex count and the same triangles. */
function inModelTopology(mesh) {
  const n = model.info.vertices;
  if (mesh.positions.length !== 3 * n) return false;
  const mine = model.mean().triangles;
  if (mesh.triangles.length !== mine.length) return false;
  for (let i = 0; i < mine.length; ++i) if (mesh.triangles[i] !== mine[i]) return false;
  return true;
}

// The reconstruction at every slider position (positions, normals, distance to the example: 7 floats per
// vertex and position), computed once per example and kept by the page, which then shows a σ² move
// without a round trip to this worker (the browser holds a worker's reply back until its next frame after
// a key press: 10-13 ms of waiting against 0.5 ms of work at the default model's size; at 50,176 × 199 a
// round trip measured 14 ms, 8.7 of them here). Up to SLIDER_STATES_BYTES, about 58,000 vertices at 82
// positions (the default model: 19 MB; 50,176 vertices: 115 MB); larger models ask this worker at every
// move.
const SLIDER_STATES_BYTES = 128 * 1024 * 1024;
let sliderStatesWanted = true;

let sliderStatesJob = 0; // bumped by every new example or cancel: a job whose number is old stops

/**
 * Computes the slider states position by position after the page is interactive: each position is its
 * own task (setTimeout), so the page's requests (a σ² move, a fit) are answered in between, and the
 * states are posted once complete. Posts { pending: true } first (the page's whenIdle waits for the
 * states), or { pending: false } when there will be none.
 */
function postSliderStates() {
  const job = ++sliderStatesJob;
  const n = model?.info.vertices ?? 0, count = curves?.sigma2.length ?? 0;
  const states = Boolean(example && sliderStatesWanted && curves && count * 7 * n * 4 <= SLIDER_STATES_BYTES);
  const hole = Boolean(example && brushed && curves);
  if (!states && !hole) {
    post({ type: EVENT.sliderStates, pending: false });
    return;
  }
  post({ type: EVENT.sliderStates, pending: true });
  // Without states (a big model) the hole curve still needs every position's reconstruction: one scratch.
  const positions = new Float32Array((states ? count : 1) * 3 * n), normals = new Float32Array((states ? count : 1) * 3 * n);
  const distance = states ? new Float32Array(count * n) : null;
  const holeCurve = hole ? new Float64Array(count) : null;
  const sigma2 = curves.sigma2.slice(), df = curves.df.slice(), rms = curves.rms.slice();
  const at = model;
  let p = 0;
  const next = () => {
    if (job !== sliderStatesJob || at !== model) return; // superseded: the newer job posts its own
    try {
      const q = states ? p : 0;
      const into = { positions: positions.subarray(3 * n * q, 3 * n * (q + 1)), normals: normals.subarray(3 * n * q, 3 * n * (q + 1)) };
      const r = model.reconstructArrays(sigma2[p], sigma2Texture(), false, into);
      if (states) distanceToExample(r.positions, distance.subarray(n * p, n * (p + 1)));
      if (hole) holeCurve[p] = holeError(r.positions);
    } catch (e) {
      post({ type: EVENT.sliderStates, pending: false });
      post({ type: EVENT.error, id: null, message: `slider states: ${messageOf(e)}` });
      return;
    }
    if (++p < count) {
      setTimeout(next, 0);
      return;
    }
    const holeOfMean = hole ? holeError(model.mean().positions) : null;
    post({ type: EVENT.sliderStates, pending: false, sigma2, df, rms, holeCurve, holeOfMean,
           ...(states ? { positions, normals, distance } : {}) },
      states ? [positions.buffer, normals.buffer, distance.buffer] : []);
  };
  setTimeout(next, 0);
}

/** Stops slider states in progress (a new scan or model is coming); the page stops waiting for them. */
function cancelSliderStates() {
  sliderStatesJob += 1;
  post({ type: EVENT.sliderStates, pending: false });
}

/** All shown state after a new example: the scan panel, the fit, the reconstruction, completion, curves. */
function postAllForExample(sigma2, scanShown = null) {
  postExample(scanShown);
  post({ type: EVENT.approximation, mesh: fitted?.mesh ?? null, distance: fitted?.distance ?? null,
         observedRms: fitted?.observedRms ?? null, matchedFraction: fitted?.matchedFraction ?? null });
  if (fitted) fitted.mesh = null; // transferred
  postCurves();
  postReconstruction(sigma2);
  postCompletion(sigma2);
  postSliderStates();
}

/**
 * One of npm draco3d's modules from vendor/draco: `kind` 'decoder' or 'encoder' (draco_KIND.js + .wasm),
 * with progress in `phase` from `from` to `to`. The script is classic (UMD); module workers have no
 * importScripts, so it is evaluated here and returns its factory (DracoDecoderModule / DracoEncoderModule).
 */
async function loadDracoModule(kind, phase, from, to) {
  const label = `Loading the Draco ${kind}…`;
  progress(phase, from, label);
  const script = `vendor/draco/draco_${kind}.js`;
  const response = await fetch(script);
  if (!response.ok) throw new Error(`${script}: could not be downloaded (HTTP ${response.status})`);
  const source = await response.text();
  const wasmBinary = await fetchBytes(`vendor/draco/draco_${kind}.wasm`, phase, label, from, to);
  const global = kind === 'decoder' ? 'DracoDecoderModule' : 'DracoEncoderModule';
  // eslint-disable-next-line no-new-func
  const factory = new Function(`${source}\nreturn ${global};`)();
  return factory({ wasmBinary });
}

/** The Draco encoder, loaded on the first Draco export. */
async function loadDracoEncoder() {
  dracoEncoder ??= await loadDracoModule('encoder', 'export', 0.1, 0.3);
  return dracoEncoder;
}

const baseName = (name) => String(name ?? 'model').replace(/\.(glb|h5)$/i, '');

/** The Draco decoder, loaded on the first Draco scan, and given to the wasm readers. */
async function loadDraco() {
  if (dracoDecoder) return dracoDecoder;
  dracoDecoder = await loadDracoModule('decoder', 'scan', 0.05, 0.08);
  rm.setDracoDecoder(dracoDecoder);
  return dracoDecoder;
}

function looksLikeGltf(bytes) {
  if (bytes.length >= 4 && new DataView(bytes.buffer, bytes.byteOffset, 4).getUint32(0, true) === 0x46546c67) return true;
  for (let i = 0; i < Math.min(bytes.length, 64); ++i) {
    if (bytes[i] > 32) return bytes[i] === 0x7b; // '{': glTF JSON
  }
  return false;
}

function usesDracoBytes(bytes) {
  // Cheap check before loading the decoder: the extension's name appears in the glTF JSON.
  const head = new TextDecoder('latin1').decode(bytes.subarray(0, Math.min(bytes.length, 1 << 20)));
  return head.includes('KHR_draco_mesh_compression');
}

function randomNormals(k, seed) {
  // A small seeded xorshift32 stream with Box–Muller: the same face for the same seed.
  let s = (seed >>> 0) || 1;
  const next = () => { s ^= s << 13; s >>>= 0; s ^= s >>> 17; s ^= s << 5; s >>>= 0; return (s + 0.5) / 4294967296; };
  const out = new Float64Array(k);
  for (let i = 0; i < k; i += 2) {
    const u = next(), v = next();
    const r = Math.sqrt(-2 * Math.log(u));
    out[i] = r * Math.cos(2 * Math.PI * v);
    if (i + 1 < k) out[i + 1] = r * Math.sin(2 * Math.PI * v);
  }
  return out;
}

/** The explore face's coefficients: factor · ((1 − t)(base + offsets) + t · second). */
/**
 * The coefficients of polymorph source `source` ('current': the reconstruction at σ², 'mean', 'fit',
 * 'pin-i': pinned face i, 'training-i': training example i of a model that carries them).
 */
function sourceCoefficients(source, sigma2) {
  const ks = model.info.shapeComponents, kt = model.info.textureComponents;
  const padded = (a, k) => { const out = new Float64Array(k); (a ?? []).forEach((v, j) => { if (j < k) out[j] = v; }); return out; };
  if (source === 'mean') return { alpha: new Float64Array(ks), beta: new Float64Array(kt) };
  if (source === 'current') {
    if (!example) throw new Error('the polymorph names the reconstruction, but there is no scan');
    const c = model.coefficients(sigma2, sigma2Texture());
    return { alpha: padded(c.alpha, ks), beta: padded(c.beta, kt) };
  }
  if (source === 'fit') {
    if (!fitted) throw new Error('the polymorph names the fitted scan, but there is none');
    return { alpha: padded(fitted.alpha, ks), beta: padded(fitted.beta, kt) };
  }
  const m = /^(pin|training)-(\d+)$/.exec(source);
  if (m && m[1] === 'pin' && pins[Number(m[2])]) return { alpha: padded(pins[Number(m[2])].alpha, ks), beta: padded(pins[Number(m[2])].beta, kt) };
  if (m && m[1] === 'training' && training && Number(m[2]) < training.names.length) {
    const i = Number(m[2]);
    return { alpha: padded(training.alpha[i], ks), beta: padded(training.beta?.[i], kt) };
  }
  throw new Error(`the polymorph names an unknown face ${JSON.stringify(source)}`);
}

/**
 * eq. 1's polymorph: Σ wᵢ Sᵢ over faces of the model, Sᵢ = s̄ + Cαᵢ (and the same for colour). eq. 1 asks
 * Σ wᵢ = 1; other weights are divided by their sum, so the blend is Σ wᵢαᵢ / Σ wᵢ (refused at Σ = 0).
 */
function polymorphCoefficients(weights, sigma2) {
  const ks = model.info.shapeComponents, kt = model.info.textureComponents;
  const alpha = new Float64Array(ks), beta = new Float64Array(kt);
  const sum = weights.reduce((a, w) => a + w.weight, 0);
  if (!(Math.abs(sum) > 1e-12)) throw new Error('the polymorph weights sum to 0: eq. 1 needs a sum of 1');
  for (const { source, weight } of weights) {
    if (weight === 0) continue;
    const c = sourceCoefficients(source, sigma2);
    for (let j = 0; j < ks; ++j) alpha[j] += (weight / sum) * c.alpha[j];
    for (let j = 0; j < kt; ++j) beta[j] += (weight / sum) * c.beta[j];
  }
  return { alpha, beta };
}

function exploreCoefficients({ sigma2, factor, shapeOffsets, textureOffsets, morphTo, t }) {
  const ks = model.info.shapeComponents, kt = model.info.textureComponents;
  let alpha, beta;
  if (exploreBase.kind === 'polymorph') {
    ({ alpha, beta } = polymorphCoefficients(exploreBase.weights, sigma2));
  } else if (exploreBase.kind === 'current' && example) {
    const c = model.coefficients(sigma2, sigma2Texture());
    alpha = Float64Array.from(c.alpha);
    beta = c.beta.length ? Float64Array.from(c.beta) : new Float64Array(kt);
  } else if (exploreBase.kind === 'random') {
    alpha = Float64Array.from(exploreBase.alpha);
    beta = Float64Array.from(exploreBase.beta);
  } else {
    alpha = new Float64Array(ks);
    beta = new Float64Array(kt);
  }
  (shapeOffsets ?? []).forEach((v, j) => { if (j < ks) alpha[j] += v; });
  (textureOffsets ?? []).forEach((v, j) => { if (j < kt) beta[j] += v; });
  const base = { alpha: Float64Array.from(alpha), beta: Float64Array.from(beta) };
  let second = null;
  if (morphTo === 'pinned' && pinned) second = pinned;
  else if (morphTo === 'fit' && fitted) second = { alpha: fitted.alpha, beta: fitted.beta };
  else if (morphTo === 'mean') second = { alpha: new Float64Array(ks), beta: new Float64Array(kt) };
  if (second && t !== 0) {
    for (let j = 0; j < ks; ++j) alpha[j] = (1 - t) * alpha[j] + t * (second.alpha[j] ?? 0);
    for (let j = 0; j < kt; ++j) beta[j] = (1 - t) * beta[j] + t * (second.beta[j] ?? 0);
  }
  return { alpha, beta, factor, base };
}

/**
 * Makes `next` (Uint8Array n or null) the brush and eq. 8 follow it; refuses (keeping the brush as it
 * was) a brush that leaves no observed vertex. Returns { brushed }.
 */
function applyBrush(next, sigma2) {
  const before = brushed;
  brushed = next && next.some((v) => v) ? next : null;
  const shown = effectiveExample();
  if (countObserved(shown) === 0) {
    brushed = before;
    throw new Error('the brush would leave no observed vertex: eq. 8 needs some of the scan');
  }
  try {
    model.setExample(shown);
  } catch (e) {
    brushed = before;
    model.setExample(effectiveExample());
    throw e;
  }
  postExample();
  postCurves();
  postReconstruction(sigma2 ?? model.info.sigma2Shape);
  postCompletion(sigma2 ?? model.info.sigma2Shape);
  postSliderStates();
  return { brushed: brushed ? countObserved(example) - countObserved(shown) : 0 };
}

const handlers = {
  async [REQUEST.init]({ modelUrl, exampleUrl, wasmUrl, sliderStates = true }) {
    sliderStatesWanted = sliderStates;
    progress('wasm', 0, 'Loading the wasm module…');
    // The three downloads start together; the module compiles while the model and example arrive.
    const modelDownload = fetchBytes(modelUrl, 'model', 'Downloading the default model…', 0.5, 0.8);
    const exampleDownload = fetchBytes(exampleUrl, 'example', 'Downloading the example scan…', 0.85, 0.92);
    modelDownload.catch(() => {});
    exampleDownload.catch(() => {});
    let factory, createRmorph;
    try {
      ({ default: factory } = await import('./rmorph_web.js'));
      ({ createRmorph } = await import('./rmorph.js'));
    } catch (e) {
      throw new Error(`the wasm module could not be loaded (${messageOf(e)})`);
    }
    const wasmBinary = await fetchBytes(wasmUrl, 'wasm', 'Loading the wasm module…', 0, 0.45);
    progress('wasm', 0.45, 'Starting the wasm module…');
    rm = await createRmorph(factory, { wasmBinary });
    const modelBytes = await modelDownload;
    progress('model', 0.8, 'Reading the default model…');
    const name = modelUrl.split('/').pop();
    model = rm.loadModel(modelBytes, name);
    training = trainingOf(modelBytes);
    modelName = name;
    const exampleBytes = await exampleDownload;
    progress('example', 0.92, 'Reconstructing the example…');
    const exName = exampleUrl.split('/').pop();
    setExample(rm.readPly(exampleBytes, exName), exName, 'registered');
    fitted = null;
    postModel();
    postAllForExample(model.info.sigma2Shape);
    progress('done', 1, 'Ready');
  },

  async [REQUEST.loadModel]({ bytes, name, sigma2 }) {
    if (!rm) throw new Error('the wasm module is not loaded yet');
    cancelSliderStates();
    progress('model', 0.1, `Reading ${name}…`);
    const u8 = new Uint8Array(bytes);
    // A statismo / Basel Face Model .h5 (by its HDF5 signature): h5wasm reads the datasets, the core
    // converts them (the CLI's `rmorph import`); statismo files carry no training examples.
    const h5 = isHdf5(u8);
    if (h5) progress('model', 0.2, `Reading ${name} (statismo HDF5)…`);
    const next = h5 ? rm.loadStatismo(await readStatismo(u8, name), name) : rm.loadModel(u8, name);
    const old = model;
    model = next;
    textureSigma2 = null; // the new model's own estimate
    modelName = name;
    training = h5 ? null : trainingOf(u8);
    old?.delete();
    fitted = null;
    pinned = null;
    pins = [];
    exploreBase = { kind: 'current', alpha: null, beta: null };
    // Keep the example when it is in the new model's topology; otherwise the model has none. A brush is
    // dropped (the new model shows the example whole).
    brushed = null;
    if (example && example.positions.length === 3 * model.info.vertices) {
      try {
        model.setExample(example);
      } catch {
        example = null; exampleName = null; exampleKind = null;
      }
    } else {
      example = null; exampleName = null; exampleKind = null;
    }
    progress('model', 0.8, 'Reconstructing…');
    postModel();
    const s2 = sigma2 ?? model.info.sigma2Shape;
    postAllForExample(s2);
    progress('done', 1, 'Ready');
  },

  async [REQUEST.loadScan]({ bytes, name: given, sigma2, fit, related: relatedGiven, maxBytes }) {
    cancelSliderStates();
    if (!model) throw new Error('no model is loaded yet');
    const t0 = performance.now();
    progress('scan', 0.02, `Reading ${given}…`);
    // Several files, or a .zip: the one mesh file among them, the others as the files it refers to.
    let u8 = new Uint8Array(bytes);
    let name = given;
    let related = [];
    const notes = [];
    if ((relatedGiven?.length ?? 0) > 0 || isZip(given)) {
      const files = [{ name: given, bytes: u8 }, ...(relatedGiven ?? []).map((f) => ({ name: f.name, bytes: new Uint8Array(f.bytes) }))];
      const parts = await gatherScanParts(files, { maxBytes: maxBytes ?? MAX_SCAN_BYTES });
      ({ name, bytes: u8 } = parts.main);
      related = parts.related;
      notes.push(...parts.notes);
      progress('scan', 0.03, `Reading ${name}${related.length ? ` with ${related.length} related file${related.length > 1 ? 's' : ''}` : ''}…`);
    }
    if (looksLikeGltf(u8) && usesDracoBytes(u8)) await loadDraco();
    let mesh;
    try {
      mesh = rm.readScan(u8, name, related);
    } catch (e) {
      // A part the scan refers to was not given: say how to give it.
      if (e instanceof Error && /which was not found beside it$/.test(e.message)) {
        throw new Error(`${e.message} (open or drop the scan together with the files it refers to, or a .zip of them)`);
      }
      throw e;
    }
    if (mesh.related.missing.length > 0 && mesh.colors === null) {
      notes.push(`${name} refers to ${mesh.related.missing.join(', ')}, not given, so the scan has no texture colours ` +
                 '(open it with its .mtl and images, or a .zip of them)');
    } else if (mesh.related.missing.length > 0) {
      notes.push(`${name} refers to ${mesh.related.missing.join(', ')}, not given`);
    }
    const vertices = mesh.positions.length / 3;
    if (vertices > MAX_SCAN_VERTICES) {
      throw new Error(`${name}: ${vertices.toLocaleString('en')} vertices; the page fits scans of at most ` +
                      `${MAX_SCAN_VERTICES.toLocaleString('en')} vertices (decimate it first, or use the rmorph command line)`);
    }
    if (fit !== true && inModelTopology(mesh)) {
      progress('scan', 0.6, 'Reconstructing…');
      setExample(mesh, name, 'registered');
      fitted = null;
      postAllForExample(sigma2);
      progress('done', 1, 'Ready');
      return { result: { kind: 'registered', ms: performance.now() - t0, name, notes } };
    }
    // Any other mesh: align and fit (core/fit), one step per progress report.
    progress('align', 0.05, `Aligning ${name} (${vertices.toLocaleString('en')} vertices) to the model…`);
    const begin = model.fitBegin(mesh, name, {}, (phase, fraction, message) => {
      progress('align', 0.05 + 0.25 * Math.min(1, Math.max(0, fraction)), message ? `Aligning: ${message}` : 'Aligning…');
    });
    const iterations = begin.iterations;
    let step = null;
    for (let i = 0; i < iterations; ++i) {
      step = model.fitStep();
      progress('fit', 0.3 + 0.6 * (step.iteration / iterations),
        `Fitting ${name}: step ${step.iteration} of ${iterations}, ${step.components} components`);
      if (step.done) break;
    }
    progress('fit', 0.92, 'Matching every vertex…');
    const out = model.fitFinish();
    const fitMs = performance.now() - t0;
    fitted = {
      alpha: out.alpha, beta: out.beta, pose: out.pose, // pose: model → scan, for exports in the scan's frame
      mesh: { positions: ownBuffer(out.approximation.positions), colors: ownBuffer(out.approximation.colors),
              triangles: ownBuffer(out.approximation.triangles) },
      distance: ownBuffer(out.distance), observedRms: out.observedRms, matchedFraction: out.matchedFraction,
    };
    example = out.warped;
    brushed = null;
    exampleName = name;
    exampleKind = 'fitted';
    const scanShown = { positions: ownBuffer(out.scan), colors: mesh.colors ? ownBuffer(mesh.colors) : null,
                        triangles: ownBuffer(mesh.triangles) };
    progress('fit', 0.96, 'Reconstructing…');
    postAllForExample(sigma2, scanShown);
    progress('done', 1, 'Ready');
    // Why the fit may be poor (little overlap, a large residual, a scale at its bound): the page shows them.
    return { result: { kind: 'fitted', ms: fitMs, vertices, matchedFraction: out.matchedFraction, name, notes,
                       warnings: Array.from(out.warnings ?? []) } };
  },

  /**
   * The brush: marks the example's observed vertices within `radius` (model unit) of any of `points`
   * (3·m floats, model frame) as missing, or with `restore` observed again; then eq. 8 from what is left,
   * and everything that depends on it (scan panel, curves, reconstruction at `sigma2`, completion, slider
   * states and the hole curve). Returns { brushed: vertices brushed out }.
   */
  async [REQUEST.brush]({ points, radius, restore, sigma2 }) {
    if (!model) throw new Error('no model is loaded yet');
    if (!example) throw new Error('there is no scan to brush: open or fit one first');
    if (!(radius > 0) || !Number.isFinite(radius)) throw new Error(`the brush radius must be a positive number (got ${radius})`);
    const n = model.info.vertices;
    const next = brushed ? brushed.slice() : new Uint8Array(n);
    const p = example.positions, valid = example.valid, r2 = radius * radius;
    for (let i = 0; i < n; ++i) {
      if (valid && !valid[i]) continue;
      const x = p[3 * i], y = p[3 * i + 1], z = p[3 * i + 2];
      for (let j = 0; j + 2 < points.length; j += 3) {
        const dx = x - points[j], dy = y - points[j + 1], dz = z - points[j + 2];
        if (dx * dx + dy * dy + dz * dz <= r2) { next[i] = restore ? 0 : 1; break; }
      }
    }
    return { result: applyBrush(next, sigma2) };
  },

  async [REQUEST.brushReset]({ sigma2 }) {
    if (!model) throw new Error('no model is loaded yet');
    if (!example) return { result: { brushed: 0 } };
    return { result: applyBrush(null, sigma2) };
  },

  async [REQUEST.plain]() {
    if (!model) throw new Error('no model is loaded yet');
    if (!example) return { result: null };
    const r = model.reconstructArrays(0, sigma2Texture(), true);
    const positions = ownBuffer(r.positions), colors = ownBuffer(r.colors), normals = ownBuffer(r.normals);
    return { result: { positions, colors, normals }, transfer: [positions, colors, normals].filter(Boolean).map((a) => a.buffer) };
  },

  /**
   * The colour σ² (σ²_texture, colour unit², ≥ 0): the reconstruction's colours (eq. 8 on the texture
   * model), its completion and what is exported follow it; `sigma2` is the shape σ² shown.
   */
  async [REQUEST.textureSigma2]({ sigma2Texture: s2t, sigma2 }) {
    if (!model) throw new Error('no model is loaded yet');
    if (!Number.isFinite(s2t) || s2t < 0) throw new Error(`the colour σ² must be a number ≥ 0 (got ${s2t})`);
    textureSigma2 = s2t;
    if (!example) return;
    postReconstruction(sigma2, { withColors: true });
    postCompletion(sigma2);
  },

  async [REQUEST.reconstruct]({ sigma2, sentAt }) {
    if (!model) throw new Error('no model is loaded yet');
    // σ² moves σ²_shape only: the colours shown stay right (the first reconstruction of an example sent them).
    postReconstruction(sigma2, { withColors: false, sentAt: sentAt ?? null });
  },

  async [REQUEST.complete]({ sigma2 }) {
    if (!model) throw new Error('no model is loaded yet');
    postCompletion(sigma2);
  },

  async [REQUEST.explore](params) {
    if (!model) throw new Error('no model is loaded yet');
    const previousBase = exploreBase;
    if (params.random !== undefined && params.random !== null) {
      exploreBase = { kind: 'random', alpha: randomNormals(model.info.shapeComponents, params.random),
                      beta: randomNormals(model.info.textureComponents, params.random ^ 0x9e3779b9) };
    } else if (params.useCurrent) {
      exploreBase = { kind: example ? 'current' : 'mean', alpha: null, beta: null };
    } else if (Array.isArray(params.polymorph)) {
      if (!params.polymorph.every((w) => typeof w.source === 'string' && Number.isFinite(w.weight))) {
        throw new Error('the polymorph weights must be { source, weight } with finite weights');
      }
      exploreBase = { kind: 'polymorph', weights: params.polymorph };
    }
    if (exploreBase.kind === 'current' && !example) exploreBase.kind = 'mean';
    let c;
    try {
      c = exploreCoefficients(params);
    } catch (e) {
      exploreBase = previousBase; // a refused base (polymorph weights summing to 0, a face gone) keeps the one shown
      throw e;
    }
    if (params.pin) {
      pinned = { alpha: c.base.alpha, beta: c.base.beta };
      pins.push(pinned);
    }
    const m = model.caricature(c.alpha, c.beta, c.factor);
    const positions = ownBuffer(m.positions), colors = ownBuffer(m.colors);
    post({ type: EVENT.explore, positions, colors, base: exploreBase.kind, pinned: pinned !== null, pins: pins.length,
           fitted: fitted !== null }, [positions, colors].filter(Boolean).map((a) => a.buffer));
  },

  /**
   * One face or the model as a file: `what` reconstruction | completion | explored (at `sigma2`, with
   * `explore`'s parameters) | model; `frame` scan (a fitted scan's own frame and unit, overlaying it as
   * `rmorph fit` writes; a registered example's frame is the model's) | model; `format` glb | ply | obj
   * (the model: glb only); `draco`: the GLB compressed with KHR_draco_mesh_compression (npm draco3d's
   * encoder, loaded on first use). `done.result` is { bytes, frame (the one written), name }.
   */
  async [REQUEST.export]({ what, frame = 'model', format = 'glb', draco = false, sigma2, explore }) {
    if (!model) throw new Error('no model is loaded yet');
    if (!['glb', 'ply', 'obj'].includes(format)) throw new Error(`unknown export format ${JSON.stringify(format)}`);
    if (what === 'model') {
      if (format !== 'glb') throw new Error('the model is written as an rmorph model GLB only (choose .glb)');
      const bytes = ownBuffer(model.modelGlb());
      return { result: { bytes: bytes.buffer, frame: 'model', name: `${baseName(modelName)}-model.glb` }, transfer: [bytes.buffer] };
    }
    let mesh;
    if (what === 'explored') {
      const c = exploreCoefficients(explore);
      mesh = model.caricature(c.alpha, c.beta, c.factor);
    } else if (what === 'reconstruction' || what === 'completion') {
      if (!example) throw new Error(`there is no ${what} to export: open a scan first`);
      mesh = what === 'completion' ? model.complete(sigma2, sigma2Texture()).mesh : model.reconstruct(sigma2, sigma2Texture());
    } else {
      throw new Error(`unknown export ${JSON.stringify(what)}`);
    }
    const pose = frame === 'scan' && fitted?.pose ? fitted.pose : null;
    let bytes = ownBuffer(model.exportMesh(mesh, format, pose));
    if (draco) {
      if (format !== 'glb') throw new Error('Draco compression is for .glb exports');
      bytes = compressDracoGlb(await loadDracoEncoder(), bytes, `${what}.glb`);
    }
    const names = { reconstruction: 'rmorph-reconstruction', completion: 'rmorph-completion', explored: 'rmorph-face' };
    return { result: { bytes: bytes.buffer, frame: pose ? 'scan' : 'model', name: `${names[what]}.${format}` },
             transfer: [bytes.buffer] };
  },

  /**
   * The coefficients of the reconstruction at `sigma2` (what reconstruction | completion) or of the
   * explored face (factor applied), as the JSON `rmorph export --coefficients` reads: { alpha, beta,
   * gamma, ... }. `done.result` is { text, name }.
   */
  async [REQUEST.coefficients]({ what, sigma2, explore }) {
    if (!model) throw new Error('no model is loaded yet');
    const info = model.info;
    let alpha, beta, gamma = [];
    if (what === 'explored') {
      const c = exploreCoefficients(explore);
      alpha = Array.from(c.alpha, (v) => v * c.factor);
      beta = Array.from(c.beta, (v) => v * c.factor);
    } else {
      if (!example) throw new Error('there are no coefficients to export: open a scan first');
      const c = model.coefficients(sigma2, sigma2Texture());
      alpha = Array.from(c.alpha); beta = Array.from(c.beta); gamma = Array.from(c.gamma);
    }
    const doc = { generator: 'rmorph page', model: modelName, example: exampleName, face: what === 'explored' ? 'explored' : 'reconstruction',
                  sigma2_shape: sigma2, sigma2_texture: sigma2Texture(), unit: info.unit, alpha, beta, gamma };
    return { result: { text: JSON.stringify(doc, null, 1) + '\n', name: `rmorph-${doc.face}-coefficients.json` } };
  },


  async [REQUEST.review]({ index, factor }) {
    if (!training) throw new Error('this model carries no training coefficients to review');
    if (!Number.isInteger(index) || index < 0 || index >= training.names.length) {
      throw new Error(`review: there is no training example ${index} (the model has ${training.names.length})`);
    }
    const alpha = Float64Array.from(training.alpha[index]);
    const beta = training.beta ? Float64Array.from(training.beta[index]) : new Float64Array(0);
    const face = model.caricature(alpha, beta, factor);
    const positions = ownBuffer(face.positions);
    const colors = ownBuffer(face.colors);
    return {
      result: { name: training.names[index], positions, colors },
      transfer: [positions.buffer, ...(colors ? [colors.buffer] : [])],
    };
  },
};

let queue = Promise.resolve();

self.addEventListener('message', (event) => {
  const request = event.data;
  if (request?.type === REQUEST.recycle) {
    for (const b of request.buffers ?? []) {
      if (b instanceof ArrayBuffer && b.byteLength > 0 && spareBuffers.length < MAX_SPARE_BUFFERS) spareBuffers.push(b);
    }
    return;
  }
  queue = queue.then(async () => {
    const handler = handlers[request?.type];
    try {
      if (!handler) throw new Error(`unknown request ${JSON.stringify(request?.type)}`);
      const out = await handler(request);
      post({ type: EVENT.done, id: request.id, result: out?.result }, out?.transfer ?? []);
    } catch (e) {
      try { model?.fitAbort(); } catch { /* the handle may be gone */ }
      post({ type: EVENT.error, id: request?.id ?? null, message: messageOf(e) });
    }
  });
});

self.addEventListener('unhandledrejection', (event) => {
  post({ type: EVENT.error, id: null, message: messageOf(event.reason) });
});
