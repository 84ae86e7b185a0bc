// The page's main thread: wires the controls (index.html), the viewer (viewer.js) and the worker that owns
// the wasm module (worker.js, through worker-client.js). No wasm runs here: the main thread only shows
// what the worker sends and sends it what the user asks for.
//
// Test interface (read-only; browser tests rely on it, so change it with them):
//   window.rmorphPage.ready       Promise that resolves when the page first becomes ready (default model
//                                 loaded, first reconstruction shown) and rejects if that start fails.
//   window.rmorphPage.whenIdle()  Promise that resolves once the page is ready with no worker request in
//                                 flight or waiting (e.g. after moving the slider: the reconstruction
//                                 shown is the one of the slider's σ²).
//   window.rmorphPage.state()     A snapshot (copies; changing it changes nothing):
//     phase              'loading' | 'ready' | 'busy' | 'failed'
//     status, statusKind the status line's text and 'info' | 'error'
//     generation         how many workers were started (cancel starts a new one)
//     modelName, vertices, shapeComponents, sigma2Model, unit
//     sliderPosition, sliderMax, sliderDefault
//     sigma2, df, observedRms   of the reconstruction shown (σ² in unit², RMS in unit; null without example)
//     exampleName, observedVertices
//     reconstructionPositions   Float32Array copy of the shown reconstruction's positions (or null)
//     reconstructRequests, maxInFlight  how many reconstructions were asked for; the most at once (≤ 1)
//     webgl, frames, view       whether the 3D view works, frames drawn, the view shown

import { Viewer } from './viewer.js';
import { WorkerClient, CancelledError } from './worker-client.js';
import { REQUEST, EVENT } from './messages.js';
import { Sigma2Scale, formatSigma2, mmPerUnit } from './sigma2-scale.js';

const DEFAULTS = Object.freeze({
  modelUrl: 'default_model.glb',
  exampleUrl: 'default_example.ply',
  wasmUrl: 'rmorph_web.wasm',
});
const EXPORT_NAME = 'rmorph-reconstruction.glb';

const $ = (id) => document.getElementById(id);
const ui = {
  viewport: $('viewport'),
  scanInput: $('scan-input'),
  modelInput: $('model-input'),
  slider: $('sigma2-slider'),
  sigma2Text: $('sigma2-text'),
  modelTick: $('sigma2-model-tick'),
  modelMark: $('sigma2-model-mark'),
  df: $('df-value'),
  rms: $('rms-value'),
  view: $('view-select'),
  resetView: $('reset-view'),
  exportGlb: $('export-glb'),
  progress: $('progress'),
  cancel: $('cancel'),
  status: $('status'),
  summary: $('model-summary'),
};

const page = {
  phase: 'loading',
  statusKind: 'info',
  model: null, // { name, info, scale, triangles }
  example: null, // { name, observed } or null
  shown: { sigma2: null, df: null, observedRms: null, positions: null },
  inFlight: 0,
  maxInFlight: 0,
  pendingSigma2: null,
  reconstructRequests: 0,
  session: 0, // bumped by cancel: replies of an older session are ignored
  idleWaiters: [],
};

function setStatus(text, kind = 'info') {
  page.statusKind = kind;
  ui.status.textContent = text;
  ui.status.classList.toggle('error', kind === 'error');
}

function showError(error) {
  setStatus(`Error: ${error?.message ?? error}`, 'error');
}

function setPhase(phase) {
  page.phase = phase;
  const working = phase === 'loading' || phase === 'busy';
  ui.progress.hidden = !working;
  document.body.dataset.phase = phase;
  const usable = phase === 'ready' && page.model !== null;
  ui.slider.disabled = !usable;
  ui.scanInput.disabled = !usable;
  ui.modelInput.disabled = !(phase === 'ready' || (phase === 'failed' && page.model !== null));
  ui.exportGlb.disabled = !(usable && page.example !== null);
  // Cancel stops work in progress; after a failed start it retries.
  ui.cancel.disabled = !(working || phase === 'failed');
  ui.cancel.textContent = phase === 'failed' ? 'Retry' : 'Cancel';
  checkIdle();
}

function checkIdle() {
  if (page.phase !== 'ready' || page.inFlight > 0 || page.pendingSigma2 !== null || client.busy) return;
  const waiters = page.idleWaiters.splice(0);
  for (const resolve of waiters) resolve();
}

// --- The viewer --------------------------------------------------------------------------------------

let viewerNote = null;
const viewer = new Viewer(ui.viewport, { onMessage: (text) => { viewerNote = text; setStatus(text, 'error'); } });
viewer.setView(ui.view.value);

ui.view.addEventListener('change', () => {
  viewer.setView(ui.view.value);
  viewer.frame('mean');
});
ui.resetView.addEventListener('click', () => viewer.resetView());

// --- Worker events -------------------------------------------------------------------------------------

function onEvent(event) {
  switch (event.type) {
    case EVENT.progress:
      if (event.fraction >= 0) ui.progress.value = event.fraction;
      else ui.progress.removeAttribute('value');
      if (page.phase !== 'ready') setStatus(event.message);
      break;
    case EVENT.model: onModel(event); break;
    case EVENT.example: onExample(event); break;
    case EVENT.reconstruction: onReconstruction(event); break;
    case EVENT.error: showError(new Error(event.message)); break;
    default: break;
  }
}

function onModel({ name, info, mean }) {
  const scale = new Sigma2Scale(info.sigma2Shape);
  page.model = { name, info, scale, triangles: mean.triangles };
  ui.slider.max = String(scale.max);
  ui.slider.value = String(scale.defaultPosition);
  ui.modelTick.value = String(scale.refPosition);
  ui.modelMark.style.setProperty('--at', `${(100 * scale.refPosition) / scale.max}%`);
  ui.slider.setAttribute('aria-valuetext', formatSigma2(scale.sigma2At(scale.defaultPosition), info.unit));
  ui.sigma2Text.textContent = formatSigma2(scale.sigma2At(scale.defaultPosition), info.unit);
  viewer.setMesh('mean', mean);
  viewer.frame('mean');
  ui.summary.textContent = `${name}: ${info.vertices} vertices, ${info.shapeComponents} shape and ` +
    `${info.textureComponents} texture components, model σ² = ${info.sigma2Shape.toExponential(2)} ${info.unit}², ` +
    `${info.examples} examples.`;
}

function onExample({ name, partial, observed }) {
  page.example = partial ? { name, observed } : null;
  viewer.setMesh('example', partial);
}

function onReconstruction({ sigma2, df, observedRms, positions, colors }) {
  page.shown = { sigma2, df, observedRms, positions };
  const unit = page.model.info.unit;
  ui.df.textContent = `df = ${df.toFixed(2)}`;
  ui.rms.textContent = observedRms === null ? 'no example' : `${(observedRms * mmPerUnit(unit)).toFixed(3)} mm`;
  if (!positions) viewer.setMesh('reconstruction', null);
  else if (!viewer.updateVertices('reconstruction', positions, colors)) {
    viewer.setMesh('reconstruction', { positions, colors, triangles: page.model.triangles });
  }
}

// --- Requests -------------------------------------------------------------------------------------------

const client = new WorkerClient(new URL('./worker.js', import.meta.url), onEvent);

function readyMessage() {
  const m = page.model;
  const ex = page.example
    ? `example ${page.example.name}: ${page.example.observed} of ${m.info.vertices} vertices observed`
    : 'no example: open a scan';
  return `Ready — ${m.name} (${m.info.shapeComponents} shape components); ${ex}.` + (viewerNote ? ` (${viewerNote})` : '');
}

/** Runs a load request (init, loadModel, loadScan) with the progress shown; resolves when settled. */
async function runLoad(type, payload, transfer, { failedPhase = 'ready' } = {}) {
  const session = page.session;
  setPhase(page.phase === 'loading' ? 'loading' : 'busy');
  ui.progress.value = 0;
  try {
    await client.call(type, payload, transfer);
    if (session !== page.session) return false;
    setPhase('ready');
    setStatus(readyMessage());
    return true;
  } catch (e) {
    if (e instanceof CancelledError || session !== page.session) return false;
    setPhase(failedPhase);
    showError(e);
    throw e;
  }
}

/** Asks for the reconstruction at σ²; while one is on its way, only the latest σ² waits (coalescing). */
function requestReconstruction(sigma2) {
  if (page.inFlight > 0) {
    page.pendingSigma2 = sigma2;
    return;
  }
  const session = page.session;
  page.inFlight += 1;
  page.maxInFlight = Math.max(page.maxInFlight, page.inFlight);
  page.reconstructRequests += 1;
  client.call(REQUEST.reconstruct, { sigma2 })
    .catch((e) => { if (!(e instanceof CancelledError) && session === page.session) showError(e); })
    .finally(() => {
      if (session !== page.session) return;
      page.inFlight -= 1;
      const next = page.pendingSigma2;
      page.pendingSigma2 = null;
      if (next !== null) requestReconstruction(next);
      else checkIdle();
    });
}

function currentSigma2() {
  return page.model ? page.model.scale.sigma2At(Number(ui.slider.value)) : 0;
}

ui.slider.addEventListener('input', () => {
  if (!page.model) return;
  const sigma2 = currentSigma2();
  const text = formatSigma2(sigma2, page.model.info.unit);
  ui.sigma2Text.textContent = text;
  ui.slider.setAttribute('aria-valuetext', text);
  requestReconstruction(sigma2);
});

async function openFile(input, type) {
  const file = input.files?.[0];
  if (!file) return;
  let bytes;
  try {
    bytes = await file.arrayBuffer();
  } catch (e) {
    showError(new Error(`${file.name}: could not be read (${e?.message ?? e})`));
    return;
  } finally {
    input.value = '';
  }
  const payload = type === REQUEST.loadModel
    ? { bytes, name: file.name, sigma2: null }
    : { bytes, name: file.name, sigma2: currentSigma2() };
  setStatus(`Reading ${file.name}…`);
  await runLoad(type, payload, [bytes]).catch(() => {});
}

ui.modelInput.addEventListener('change', () => openFile(ui.modelInput, REQUEST.loadModel));
ui.scanInput.addEventListener('change', () => openFile(ui.scanInput, REQUEST.loadScan));

ui.exportGlb.addEventListener('click', async () => {
  if (!page.model || page.shown.sigma2 === null) return;
  const session = page.session;
  try {
    const { bytes } = await client.call(REQUEST.exportGlb, { sigma2: page.shown.sigma2 });
    if (session !== page.session) return;
    const url = URL.createObjectURL(new Blob([bytes], { type: 'model/gltf-binary' }));
    const a = document.createElement('a');
    a.href = url;
    a.download = EXPORT_NAME;
    a.hidden = true;
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 60_000);
    setStatus(`Exported ${EXPORT_NAME} (${(bytes.byteLength / 1024).toFixed(0)} kB, ${formatSigma2(page.shown.sigma2, page.model.info.unit)}).`);
  } catch (e) {
    if (!(e instanceof CancelledError) && session === page.session) showError(e);
  }
});

// --- Start and cancel -----------------------------------------------------------------------------------

let resolveReady, rejectReady;
const ready = new Promise((res, rej) => { resolveReady = res; rejectReady = rej; });
ready.catch(() => {}); // a failed start is shown in the status; the promise is for tests

function start() {
  page.session += 1;
  page.inFlight = 0;
  page.pendingSigma2 = null;
  setPhase('loading');
  client.spawn();
  return runLoad(REQUEST.init, { ...DEFAULTS }, [], { failedPhase: 'failed' });
}

ui.cancel.addEventListener('click', () => {
  client.terminate();
  setStatus('Cancelled; reloading the default model…');
  start().then((ok) => { if (ok) resolveReady(); }, rejectReady);
});

start().then((ok) => { if (ok) resolveReady(); }, rejectReady);

// --- Test interface (see the top of this file) ------------------------------------------------------------

window.rmorphPage = Object.freeze({
  ready,
  whenIdle() {
    return new Promise((resolve) => {
      page.idleWaiters.push(resolve);
      checkIdle();
    });
  },
  state() {
    const m = page.model;
    return {
      phase: page.phase,
      status: ui.status.textContent,
      statusKind: page.statusKind,
      generation: client.generation,
      modelName: m?.name ?? null,
      vertices: m?.info.vertices ?? null,
      shapeComponents: m?.info.shapeComponents ?? null,
      sigma2Model: m?.info.sigma2Shape ?? null,
      unit: m?.info.unit ?? null,
      sliderPosition: Number(ui.slider.value),
      sliderMax: Number(ui.slider.max),
      sliderDefault: m?.scale.defaultPosition ?? null,
      sigma2: page.shown.sigma2,
      df: page.shown.df,
      observedRms: page.shown.observedRms,
      exampleName: page.example?.name ?? null,
      observedVertices: page.example?.observed ?? null,
      reconstructionPositions: page.shown.positions ? Float32Array.from(page.shown.positions) : null,
      reconstructRequests: page.reconstructRequests,
      maxInFlight: page.maxInFlight,
      webgl: viewer.available,
      frames: viewer.frames,
      view: viewer.view,
    };
  },
});
