// The module worker that owns rmorph's wasm module: the only code of the page that calls it. It answers the
// requests of messages.js one at a time, in order; every exception becomes an `error` reply with the
// Error's message. Long work cannot be interrupted from inside (single-threaded wasm): the page cancels by
// terminating this worker and starting a new one.

import { REQUEST, EVENT, meshTransfer, ownBuffer } from './messages.js';

/** @type {import('./rmorph.js').Rmorph | null} */
let rm = null;
/** @type {import('./rmorph.js').Model | null} */
let model = null;
let modelName = '';
/** The current example as given to setExample (MeshData), and its file name; null when none. */
let example = null;
let exampleName = null;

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

/** A plain, cloneable copy of the model's info. */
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
 * The example as shown: the model's triangles whose three vertices are observed; missing vertices take the
 * mean's position (they belong to no shown triangle, but keep bounding boxes and normals finite).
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

function postModel() {
  const mean = model.mean();
  const shown = { positions: ownBuffer(mean.positions), colors: ownBuffer(mean.colors), triangles: ownBuffer(mean.triangles) };
  post({ type: EVENT.model, name: modelName, info: plainInfo(model.info), mean: shown }, meshTransfer(shown));
}

function postExample() {
  if (!example) {
    post({ type: EVENT.example, name: null, partial: null, observed: 0 });
    return;
  }
  const { mesh, observed } = partialForDisplay(example, model.mean());
  post({ type: EVENT.example, name: exampleName, partial: mesh, observed }, meshTransfer(mesh));
}

function postReconstruction(sigma2) {
  if (!Number.isFinite(sigma2) || sigma2 < 0) throw new Error(`σ² must be a number ≥ 0 (got ${sigma2})`);
  const df = model.df(sigma2);
  if (!example) {
    post({ type: EVENT.reconstruction, sigma2, df, observedRms: null, positions: null, colors: null });
    return;
  }
  const r = model.reconstruct(sigma2);
  const positions = ownBuffer(r.positions);
  const colors = ownBuffer(r.colors);
  const observedRms = model.observedRms(sigma2);
  post({ type: EVENT.reconstruction, sigma2, df, observedRms, positions, colors },
    [positions, colors].filter(Boolean).map((a) => a.buffer));
}

/** Makes `ex` the example, naming the file in the error if the model refuses it; restores the old one then. */
function setExample(ex, name) {
  try {
    model.setExample(ex);
  } catch (e) {
    if (example) {
      try { model.setExample(example); } catch { example = null; exampleName = null; }
    }
    const m = messageOf(e);
    throw new Error(m.includes(name) ? m : `${name}: ${m}`);
  }
  example = ex;
  exampleName = name;
}

const handlers = {
  async [REQUEST.init]({ modelUrl, exampleUrl, wasmUrl }) {
    progress('wasm', 0, 'Loading the wasm module…');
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
    const modelBytes = await fetchBytes(modelUrl, 'model', 'Downloading the default model…', 0.5, 0.8);
    progress('model', 0.8, 'Reading the default model…');
    const name = modelUrl.split('/').pop();
    model = rm.loadModel(modelBytes, name);
    modelName = name;
    const exampleBytes = await fetchBytes(exampleUrl, 'example', 'Downloading the example scan…', 0.85, 0.92);
    progress('example', 0.92, 'Reconstructing the example…');
    const exName = exampleUrl.split('/').pop();
    setExample(rm.readPly(exampleBytes, exName), exName);
    postModel();
    postExample();
    postReconstruction(model.info.sigma2Shape);
    progress('done', 1, 'Ready');
  },

  async [REQUEST.loadModel]({ bytes, name, sigma2 }) {
    if (!rm) throw new Error('the wasm module is not loaded yet');
    progress('model', 0.1, `Reading ${name}…`);
    const next = rm.loadModel(new Uint8Array(bytes), name);
    const old = model;
    model = next;
    modelName = name;
    old?.delete();
    // Keep the example when it is in the new model's topology; otherwise the model has none.
    if (example && example.positions.length === 3 * model.info.vertices) {
      try {
        model.setExample(example);
      } catch {
        example = null; exampleName = null;
      }
    } else {
      example = null; exampleName = null;
    }
    progress('model', 0.8, 'Reconstructing…');
    postModel();
    postExample();
    postReconstruction(sigma2 ?? model.info.sigma2Shape);
    progress('done', 1, 'Ready');
  },

  async [REQUEST.loadScan]({ bytes, name, sigma2 }) {
    if (!model) throw new Error('no model is loaded yet');
    progress('scan', 0.1, `Reading ${name}…`);
    const mesh = rm.readPly(new Uint8Array(bytes), name);
    progress('scan', 0.6, 'Reconstructing…');
    setExample(mesh, name);
    postExample();
    postReconstruction(sigma2);
    progress('done', 1, 'Ready');
  },

  async [REQUEST.reconstruct]({ sigma2 }) {
    if (!model) throw new Error('no model is loaded yet');
    postReconstruction(sigma2);
  },

  async [REQUEST.exportGlb]({ sigma2 }) {
    if (!model) throw new Error('no model is loaded yet');
    if (!example) throw new Error('there is no reconstruction to export: open a scan first');
    const bytes = ownBuffer(model.exportGlb(model.reconstruct(sigma2)));
    return { result: { bytes: bytes.buffer }, transfer: [bytes.buffer] };
  },
};

let queue = Promise.resolve();

self.addEventListener('message', (event) => {
  const request = event.data;
  queue = queue.then(async () => {
    const handler = handlers[request?.type];
    try {
      if (!handler) throw new Error(`unknown request ${JSON.stringify(request?.type)}`);
      const out = await handler(request);
      post({ type: EVENT.done, id: request.id, result: out?.result }, out?.transfer ?? []);
    } catch (e) {
      post({ type: EVENT.error, id: request?.id ?? null, message: messageOf(e) });
    }
  });
});

self.addEventListener('unhandledrejection', (event) => {
  post({ type: EVENT.error, id: null, message: messageOf(event.reason) });
});
