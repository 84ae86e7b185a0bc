// The page's main thread: wires the controls (index.html), the viewer (viewer.js), the plots (plots.js) and
// the worker that owns the wasm module (worker.js, through worker-client.js). No wasm runs here: the main
// thread only shows what the worker sends and sends it what the user asks for.
//
// Test interface (read-only; browser tests rely on it, so change it with them):
//   window.rmorphPage.ready       Promise that resolves when the page first becomes ready (default model
//                                 loaded, first reconstruction shown) and rejects if that start fails.
//   window.rmorphPage.whenIdle()  Promise that resolves once the page is ready with no worker request in
//                                 flight or waiting and the slider states (if any) in (e.g. after moving
//                                 the slider: the reconstruction shown is the one of the slider's σ²).
//   window.rmorphPage.panelPositions(panel), panelColors(panel)  Copies of what a viewer panel shows, or null.
//   window.rmorphPage.state()     A snapshot (copies; changing it changes nothing):
//     phase              'loading' | 'ready' | 'busy' | 'failed'
//     status, statusKind the status line's text and 'info' | 'warning' (a poor fit) | 'error'
//     fitWarnings         the current fitted example's warnings (fit::FitResult::warnings)
//     generation         how many workers were started (cancel starts a new one)
//     modelName, vertices, shapeComponents, sigma2Model, unit
//     sliderPosition, sliderMax, sliderDefault
//     sigma2, df, observedRms   of the reconstruction shown (σ² in unit², RMS in unit; null without example)
//     holeError, holeCurve, holeOfMean, holeMinimum   with a brushed region: the mean |reconstruction − scan|
//                        over it (unit) shown now, at every slider position, of the mean face; the slider
//                        position of the curve's minimum (all null without a brush)
//     brushedVertices, brushStrokes   vertices the brush removed; brush requests answered
//     comparing          the plain (σ² = 0) panel is on (compare-toggle)
//     exploreBase, pins, polymorph   the explore face's base ('current', 'random', 'mean', 'polymorph'),
//                        the faces pinned, the polymorph's weights [{ source, weight }]
//     sigma2Texture, textureSliderPosition   the colour σ² in use and its slider's position (null: no colour)
//     exampleName, exampleKind ('registered' | 'fitted' | null), observedVertices
//     exampleColorMean    mean linear RGB of the scan panel's vertex colours, null when it has none
//     reconstructionPositions   Float32Array copy of the shown reconstruction's positions (or null)
//     explorePositions          Float32Array copy of the explore face's positions (or null)
//     reconstructRequests, maxInFlight  how many reconstructions were asked for; the most at once (≤ 1)
//     recycledArrays      how many of the worker's reconstruction arrays were given back and refilled
//     sliderStates, sliderStateMoves  slider positions precomputed for this example (0: none); σ² moves
//                         shown from them
//     webgl, frames, view, shownPanels, panels (the non-empty ones), coloursOn
//     fit                 the last fit's { ms, vertices, matchedFraction } or null
//     heatScaleMm         the heat map's top value (mm), null without
//     curves              { df: number[], rms: number[] | null } per slider position, or null
//     timings             { sliderToPositions, sliderWorkerMs, sliderQueueMs, sliderReturnMs, sliderToFrame:
//                         number[], readyAt, firstFrameAt } in ms (performance.now: slider input →
//                         reconstruction event; the worker's own time for it; request sent → worker
//                         starts it; worker posts → page receives; input → frame drawn; page start →
//                         ready; page start → that state first drawn)
//     progressLog         [{ phase, fraction, message, at (performance.now) }] of the latest load request
//     reviewEnabled, reviewNote, reviewThumbnails (thumbnails drawn in the review grid)

import { Viewer, PANELS } from './viewer.js';
import { WorkerClient, CancelledError } from './worker-client.js';
import { REQUEST, EVENT, MAX_SCAN_BYTES, MAX_MODEL_BYTES } from './messages.js';
import { Sigma2Scale, formatSigma2, mmPerUnit } from './sigma2-scale.js';
import { SliderPlot } from './plots.js';
import { heatColors, heatScale, provenanceColors } from './colormap.js';

// The query string may name another model and example of the same site (?model=M.glb&example=E.ply), a
// smaller scan size limit (?maxScanBytes=N, for tests) and turn the slider's precomputed states off
// (?sliderStates=0: every σ² move asks the worker, as for large models); nothing else is read from it.
const query = new URLSearchParams(location.search);
const sameSite = (v, fallback) => (v && !/^[a-z][a-z0-9+.-]*:|^\/\//i.test(v) ? v : fallback);
const DEFAULTS = Object.freeze({
  modelUrl: sameSite(query.get('model'), 'default_model.glb'),
  exampleUrl: sameSite(query.get('example'), 'default_example.ply'),
  wasmUrl: 'rmorph_web.wasm',
  sliderStates: query.get('sliderStates') !== '0',
});
const SCAN_LIMIT = Math.min(MAX_SCAN_BYTES, Number(query.get('maxScanBytes')) || MAX_SCAN_BYTES);
/** Shape and texture components that get their own slider. */
const SHAPE_SLIDERS = 3;
const TEXTURE_SLIDERS = 2;

const $ = (id) => document.getElementById(id);
const ui = {
  viewerArea: document.querySelector('.viewer-area'),
  viewport: $('viewport'),
  scanInput: $('scan-input'),
  modelInput: $('model-input'),
  slider: $('sigma2-slider'),
  sigma2Text: $('sigma2-text'),
  modelTick: $('sigma2-model-tick'),
  modelMark: $('sigma2-model-mark'),
  df: $('df-value'),
  rms: $('rms-value'),
  holeError: $('hole-error-value'),
  brushToggle: $('brush-toggle'),
  brushMode: $('brush-mode'),
  brushRadius: $('brush-radius'),
  brushRadiusText: $('brush-radius-text'),
  brushReset: $('brush-reset'),
  compare: $('compare-toggle'),
  textureSlider: $('texture-sigma2-slider'),
  textureText: $('texture-sigma2-text'),
  textureField: $('texture-sigma2-field'),
  view: $('view-select'),
  colours: $('colours'),
  resetView: $('reset-view'),
  exportWhat: $('export-what'),
  exportFrame: $('export-frame'),
  exportFormat: $('export-format'),
  exportDraco: $('export-draco'),
  exportGo: $('export-go'),
  exportCoefficients: $('export-coefficients'),
  progress: $('progress'),
  cancel: $('cancel'),
  status: $('status'),
  summary: $('model-summary'),
  legend: $('legend'),
  legendMid: $('legend-mid'),
  legendMax: $('legend-max'),
  provenance: $('provenance'),
  caricature: $('caricature-slider'),
  caricatureText: $('caricature-text'),
  components: $('component-sliders'),
  randomFace: $('random-face'),
  useCurrent: $('use-current'),
  morphTo: $('morph-to'),
  pinFace: $('pin-face'),
  morph: $('morph-slider'),
  morphText: $('morph-text'),
  polymorphRows: $('polymorph-rows'),
  polymorphSum: $('polymorph-sum'),
  polymorphApply: $('polymorph-apply'),
  reviewBox: $('review-box'),
  reviewNote: $('review-note'),
  reviewList: $('review-list'),
  reviewSave: $('review-save'),
};

const page = {
  phase: 'loading',
  statusKind: 'info',
  model: null, // { name, info, scale, triangles, training }
  example: null, // { name, kind, observed } or null
  shown: { sigma2: null, df: null, observedRms: null, positions: null },
  completion: null, // { mesh, observed }
  heat: null, // { maxMm, unitMm }
  curves: null,
  explore: { positions: null, seed: 1, touched: false, base: 'current', pins: 0 },
  fit: null,
  inFlight: 0,
  maxInFlight: 0,
  pendingSigma2: null,
  exploreInFlight: false,
  explorePending: null,
  reconstructRequests: 0,
  recycledArrays: 0, // the worker's count of reconstruction arrays refilled instead of allocated
  // The reconstruction at every slider position of the current example (small models: worker.js
  // postSliderStates), or null; a σ² move is then shown from it without asking the worker.
  sliderStates: null,
  sliderStateMoves: 0, // σ² moves shown from sliderStates
  sliderStatesPending: false, // the worker is computing them (whenIdle waits)
  // The brush: vertices brushed out, strokes waiting to be sent (model-frame points), one request at a time.
  brush: { brushed: 0, painting: false, points: [], inFlight: false, strokes: 0 },
  // The hole error (model unit) of the reconstruction shown, at every slider position, and the mean face's.
  hole: { error: null, curve: null, ofMean: null },
  comparing: false, // the plain (σ² = 0) panel is shown beside the reconstruction
  plainInFlight: 0,
  textureInFlight: 0,
  textureSigma2: null, // the colour σ² the worker uses (null: the model's)
  session: 0, // bumped by cancel: replies of an older session are ignored
  idleWaiters: [],
  inputAt: new Map(), // σ² → performance.now() of the slider input that asked for it
  frameWaitFrom: null,
  timings: { sliderToPositions: [], sliderWorkerMs: [], sliderQueueMs: [], sliderReturnMs: [], sliderToFrame: [], readyAt: null, firstFrameAt: null },
  progressLog: [], // the progress events of the latest load request
  completionTimer: null, // a completion waiting for the slider to rest
  review: { drawn: 0, filling: false, canvases: [] }, // the review grid: its thumbnails, how many are drawn
  modelFile: null, // the File of the model opened by the user (null: the embedded default); Cancel reopens it
  scanNotes: { name: null, notes: [] }, // the latest scan read's notes (loadScan's done.result), by its name
};

function setStatus(text, kind = 'info') {
  page.statusKind = kind;
  ui.status.textContent = text;
  ui.status.classList.toggle('error', kind === 'error');
  ui.status.classList.toggle('warning', kind === 'warning');
}

function showError(error) {
  setStatus(`Error: ${error?.message ?? error}`, 'error');
}

function setPhase(phase) {
  page.phase = phase;
  viewer.hold(phase === 'loading'); // the first load draws once, when everything is in
  const working = phase === 'loading' || phase === 'busy';
  ui.progress.hidden = !working;
  document.body.dataset.phase = phase;
  const usable = phase === 'ready' && page.model !== null;
  ui.slider.disabled = !usable;
  ui.scanInput.disabled = !usable;
  ui.modelInput.disabled = !(phase === 'ready' || (phase === 'failed' && page.model !== null));
  syncExportControls(usable);
  for (const el of [ui.brushToggle, ui.brushMode, ui.brushRadius, ui.compare]) el.disabled = !(usable && page.example !== null);
  ui.textureSlider.disabled = !(usable && page.model?.textureScale);
  ui.brushReset.disabled = !(usable && page.example !== null && page.brush.brushed > 0);
  for (const el of [ui.caricature, ui.randomFace, ui.useCurrent, ui.morphTo, ui.pinFace, ui.morph,
    ...ui.components.querySelectorAll('input'), ...ui.polymorphRows.querySelectorAll('input')]) el.disabled = !usable;
  ui.polymorphApply.disabled = !usable || !polymorphSumOk();
  // Cancel stops work in progress; after a failed start it retries.
  ui.cancel.disabled = !(working || phase === 'failed');
  ui.cancel.textContent = phase === 'failed' ? 'Retry' : 'Cancel';
  checkIdle();
}

function checkIdle() {
  if (page.phase !== 'ready' || page.inFlight > 0 || page.pendingSigma2 !== null || page.exploreInFlight ||
      page.explorePending !== null || page.completionTimer !== null || page.review.filling || page.sliderStatesPending ||
      page.brush.inFlight || page.brush.points.length > 0 || page.plainInFlight > 0 || page.textureInFlight > 0 ||
      client.busy) return;
  const waiters = page.idleWaiters.splice(0);
  for (const resolve of waiters) resolve();
}

// --- The viewer --------------------------------------------------------------------------------------

let viewerNote = null;
const viewer = new Viewer(ui.viewport, { onMessage: (text) => { viewerNote = text; setStatus(text, 'error'); } });
viewer.setView(ui.view.value);
viewer.onFrame = (shown) => {
  if (page.frameWaitFrom !== null && shown.includes('reconstruction')) {
    page.timings.sliderToFrame.push(viewer.lastFrameAt - page.frameWaitFrom);
    page.frameWaitFrom = null;
  }
  updateOverlays();
};

function updateOverlays() {
  const place = (el, panel, bottom) => {
    const cell = viewer.cellOf(panel);
    el.hidden = !cell || !viewer.meshes[panel];
    if (el.hidden) return;
    el.style.left = `calc(${100 * cell.left}% + 0.6rem)`;
    el.style.top = bottom ? `calc(${100 * (cell.top + cell.height)}% - 0.6rem)` : `${100 * cell.top}%`;
  };
  place(ui.legend, 'distance', true);
  place(ui.provenance, 'completion', true);
}

ui.view.addEventListener('change', () => {
  if (ui.view.value === 'plain' && !page.comparing) { // that view is the comparison's panel: turn it on
    ui.compare.checked = true;
    ui.compare.dispatchEvent(new Event('change'));
  }
  viewer.setView(ui.view.value);
  viewer.frame('mean');
  updateOverlays();
});
ui.resetView.addEventListener('click', () => viewer.resetView());
ui.colours.addEventListener('change', () => {
  viewer.setColoursEnabled(ui.colours.checked);
  showCompletion();
  redrawReviewThumbnails();
});

// --- Worker events -------------------------------------------------------------------------------------

function onEvent(event) {
  switch (event.type) {
    case EVENT.progress:
      page.progressLog.push({ phase: event.phase, fraction: event.fraction, message: event.message, at: performance.now() });
      if (page.progressLog.length > 400) page.progressLog.splice(0, 100);
      if (event.fraction >= 0) ui.progress.value = event.fraction;
      else ui.progress.removeAttribute('value');
      if (page.phase !== 'ready') setStatus(event.message);
      break;
    case EVENT.model: onModel(event); break;
    case EVENT.example: onExample(event); break;
    case EVENT.approximation: onApproximation(event); break;
    case EVENT.reconstruction: onReconstruction(event); break;
    case EVENT.completion: onCompletion(event); break;
    case EVENT.curves: onCurves(event); break;
    case EVENT.sliderStates:
      page.sliderStatesPending = event.pending;
      if (event.distance) page.sliderStates = { ...event, n: event.distance.length / event.sigma2.length };
      if (!event.pending && event.sigma2) onHoleCurve(event.holeCurve ?? null, event.holeOfMean ?? null);
      checkIdle();
      break;
    case EVENT.explore: onExplore(event); break;
    case EVENT.error: showError(new Error(event.message)); break;
    default: break;
  }
}

const plots = {
  df: new SliderPlot($('plot-df'), { yLabel: 'df', format: (v) => v.toFixed(1) }),
  rms: new SliderPlot($('plot-rms'), { yLabel: 'mm', format: (v) => (v < 0.1 ? v.toFixed(3) : v.toFixed(2)) }),
};

function onModel({ name, info, mean, training }) {
  const scale = new Sigma2Scale(info.sigma2Shape);
  page.model = { name, info, scale, triangles: mean.triangles, training };
  page.sliderStates = null;
  ui.slider.max = String(scale.max);
  ui.slider.value = String(scale.defaultPosition);
  ui.modelTick.value = String(scale.refPosition);
  ui.modelMark.style.setProperty('--at', `${(100 * scale.refPosition) / scale.max}%`);
  ui.slider.setAttribute('aria-valuetext', formatSigma2(scale.sigma2At(scale.defaultPosition), info.unit));
  ui.sigma2Text.textContent = formatSigma2(scale.sigma2At(scale.defaultPosition), info.unit);
  // The colour σ² slider, on the colour model's own scale (models with colour only).
  page.model.textureScale = info.textureComponents > 0 && info.sigma2Texture > 0 ? new Sigma2Scale(info.sigma2Texture) : null;
  ui.textureField.hidden = !page.model.textureScale;
  if (page.model.textureScale) {
    const ts = page.model.textureScale;
    ui.textureSlider.max = String(ts.max);
    ui.textureSlider.value = String(ts.defaultPosition);
    showTextureSigma2();
  }
  viewer.setMesh('mean', mean);
  viewer.setMesh('explore', null);
  page.explore = { positions: null, seed: 1, touched: false };
  viewer.frame('mean');
  buildComponentSliders(info);
  page.explore.pins = 0;
  buildPolymorphRows();
  ui.caricature.value = '1';
  ui.morph.value = '0';
  updateExploreTexts();
  ui.summary.textContent = `${name}: ${info.vertices.toLocaleString('en')} vertices, ${info.shapeComponents} shape and ` +
    `${info.textureComponents} texture components, estimated σ² = ${info.sigma2Shape.toExponential(2)} ${info.unit}², ` +
    `learnt from ${info.examples} examples.`;
  setupReview(training);
}

/** Mean linear RGB of 3·n colours, or null. */
function colorMean(colors) {
  if (!colors || colors.length === 0) return null;
  const sum = [0, 0, 0];
  for (let i = 0; i < colors.length; i++) sum[i % 3] += colors[i];
  return sum.map((v) => v / (colors.length / 3));
}

function onExample({ name, kind, partial, observed, brushed = 0 }) {
  page.example = partial ? { name, kind, observed, colorMean: colorMean(partial.colors) } : null;
  page.brush.brushed = partial ? brushed : 0;
  buildPolymorphRows(); // the reconstruction (and the fit) are faces to blend only with an example
  onHoleCurve(null, null); // of the example (or brush) before; the new one follows with the slider states
  ui.brushReset.disabled = !(page.phase === 'ready' && page.brush.brushed > 0);
  page.sliderStates = null; // of the example before
  viewer.setMesh('example', partial);
  page.heat = null;
  page.completion = null;
  viewer.setMesh('completion', null);
  if (!partial) {
    viewer.setMesh('plain', null);
    viewer.setMesh('distance', null);
    viewer.setMesh('approximation', null);
  }
}

function onApproximation({ mesh, distance }) {
  viewer.setMesh('approximation', mesh);
  page.fitDistance = distance;
}

function onCurves({ df, rms }) {
  const mm = mmPerUnit(page.model.info.unit);
  page.curves = { df: Array.from(df), rms: rms ? Array.from(rms, (v) => v * mm) : null };
  plots.df.setCurve(page.curves.df, page.model.scale.refPosition);
  plots.rms.setCurve(page.curves.rms, page.model.scale.refPosition);
  plots.df.setPosition(Number(ui.slider.value));
  plots.rms.setPosition(Number(ui.slider.value));
  if (page.comparing) showPlain(); // curves come with every new example or brush stroke
}

/** The U-curve: the hole error at every slider position (model unit; null: none) beside the observed error. */
function onHoleCurve(curve, ofMean) {
  const mm = page.model ? mmPerUnit(page.model.info.unit) : 1;
  page.hole.curve = curve ? Array.from(curve) : null;
  page.hole.ofMean = ofMean;
  plots.rms.setSecond(page.hole.curve ? page.hole.curve.map((v) => v * mm) : null);
}

// --- The colour σ² (σ²_texture) ----------------------------------------------------------------------------

function currentTextureSigma2() {
  const ts = page.model?.textureScale;
  return ts ? ts.sigma2At(Number(ui.textureSlider.value)) : null;
}

function showTextureSigma2() {
  const s2 = currentTextureSigma2();
  const text = s2 === null ? 'none' : `σ²_c = ${s2 === 0 ? '0' : s2.toExponential(2)} (linear RGB)²`;
  ui.textureText.textContent = text;
  ui.textureSlider.setAttribute('aria-valuetext', text);
}

ui.textureSlider.addEventListener('input', () => showTextureSigma2());
// The colours follow when the slider is let go (a reconstruction with colours, and the completion).
ui.textureSlider.addEventListener('change', () => {
  const s2 = currentTextureSigma2();
  if (s2 === null) return;
  const session = page.session;
  page.textureInFlight += 1;
  client.call(REQUEST.textureSigma2, { sigma2Texture: s2, sigma2: page.shown.sigma2 ?? currentSigma2() })
    .then(() => { page.textureSigma2 = s2; })
    .catch((e) => { if (!(e instanceof CancelledError) && session === page.session) showError(e); })
    .finally(() => { page.textureInFlight -= 1; checkIdle(); });
});

// --- The brush: paint on a face to hide part of the scan (REQUEST.brush) -----------------------------------

function brushRadiusMm() {
  return Number(ui.brushRadius.value);
}

ui.brushRadius.addEventListener('input', () => { ui.brushRadiusText.textContent = `${brushRadiusMm()} mm`; });

ui.brushToggle.addEventListener('change', () => {
  viewer.setTurning(!ui.brushToggle.checked);
  ui.viewport.classList.toggle('brushing', ui.brushToggle.checked);
});

/** Sends the points painted since the last request (one request at a time; the rest wait for it). */
function flushBrush() {
  if (page.brush.inFlight || page.brush.points.length === 0 || !page.model) return;
  const points = Float32Array.from(page.brush.points.flat());
  page.brush.points = [];
  page.brush.inFlight = true;
  const session = page.session;
  const radius = brushRadiusMm() / mmPerUnit(page.model.info.unit);
  client.call(REQUEST.brush, { points, radius, restore: ui.brushMode.value === 'restore', sigma2: currentSigma2() })
    .then(() => { page.brush.strokes += 1; })
    .catch((e) => { if (!(e instanceof CancelledError) && session === page.session) showError(e); })
    .finally(() => {
      page.brush.inFlight = false;
      if (session === page.session) flushBrush();
      setPhase(page.phase);
    });
}

function paintAt(event) {
  // Restoring paints over the hole: where the scan panel has none, the reconstruction's surface there.
  const hit = viewer.pick(event.clientX, event.clientY, { through: ui.brushMode.value === 'restore' ? 'reconstruction' : null });
  if (!hit) return;
  page.brush.points.push(hit.point);
  flushBrush();
}

ui.viewport.addEventListener('pointerdown', (event) => {
  if (!ui.brushToggle.checked || event.button !== 0 || page.phase !== 'ready' || !page.example) return;
  page.brush.painting = true;
  ui.viewport.setPointerCapture?.(event.pointerId);
  paintAt(event);
});
ui.viewport.addEventListener('pointermove', (event) => { if (page.brush.painting) paintAt(event); });
for (const type of ['pointerup', 'pointercancel']) {
  ui.viewport.addEventListener(type, () => { page.brush.painting = false; checkIdle(); });
}

ui.brushReset.addEventListener('click', () => {
  const session = page.session;
  page.brush.inFlight = true;
  client.call(REQUEST.brushReset, { sigma2: currentSigma2() })
    .catch((e) => { if (!(e instanceof CancelledError) && session === page.session) showError(e); })
    .finally(() => { page.brush.inFlight = false; setPhase(page.phase); });
});

// --- Plain beside the current σ²: the reconstruction at σ² = 0 in its own panel ---------------------------

async function showPlain() {
  if (!page.comparing || !page.model) return;
  const session = page.session;
  page.plainInFlight += 1; // (whenIdle waits for this panel too)
  try {
    const r = await client.call(REQUEST.plain, {});
    if (session !== page.session || !page.comparing) return;
    viewer.setMesh('plain', r ? { positions: r.positions, colors: r.colors, triangles: page.model.triangles } : null);
  } catch (e) {
    if (!(e instanceof CancelledError) && session === page.session) showError(e);
  } finally {
    page.plainInFlight -= 1;
    checkIdle();
  }
}

ui.compare.addEventListener('change', () => {
  page.comparing = ui.compare.checked;
  if (page.comparing) showPlain();
  else viewer.setMesh('plain', null);
});

/** Shows slider position `position` from page.sliderStates; false when there are none (or a request is out). */
function showSliderState(position) {
  const st = page.sliderStates;
  if (!st || page.inFlight > 0 || !(position >= 0 && position < st.sigma2.length)) return false;
  const n3 = 3 * st.n;
  page.sliderStateMoves += 1;
  onReconstruction({ sigma2: st.sigma2[position], df: st.df[position], observedRms: st.rms[position], colors: null,
                     holeError: page.hole.curve ? page.hole.curve[position] : null,
                     positions: st.positions.subarray(n3 * position, n3 * (position + 1)),
                     normals: st.normals.subarray(n3 * position, n3 * (position + 1)),
                     distance: st.distance.subarray(st.n * position, st.n * (position + 1)), fromStates: true });
  return true;
}

function onReconstruction({ sigma2, df, observedRms, holeError = null, positions, colors, normals, distance, workerMs, queueMs, postedAt,
                           recycledArrays, fromStates = false }) {
  // With slider states, the worker's answer to an older request must not replace what a move showed since.
  if (!fromStates && page.sliderStates && sigma2 !== currentSigma2()) return;
  page.recycledArrays = recycledArrays ?? page.recycledArrays;
  const asked = page.inputAt.get(sigma2);
  if (asked !== undefined) {
    page.timings.sliderToPositions.push(performance.now() - asked);
    if (!fromStates) {
      page.timings.sliderWorkerMs.push(workerMs);
      page.timings.sliderQueueMs.push(queueMs);
      page.timings.sliderReturnMs.push(performance.timeOrigin + performance.now() - postedAt);
    }
    page.inputAt.clear();
    page.frameWaitFrom = asked;
  }
  const unit = page.model.info.unit;
  const mm = mmPerUnit(unit);
  ui.df.textContent = `df = ${df.toFixed(2)}`;
  ui.rms.textContent = observedRms === null ? 'no example' : `${(observedRms * mm).toFixed(3)} mm`;
  page.hole.error = page.brush.brushed > 0 ? holeError : null;
  ui.holeError.textContent = page.hole.error === null ? 'no region brushed' : `${(page.hole.error * mm).toFixed(3)} mm`;
  const position = page.model.scale.positionOf(sigma2);
  plots.df.setPosition(sigma2 === 0 ? 0 : position);
  plots.rms.setPosition(sigma2 === 0 ? 0 : position);
  let copied = false; // whether the viewer copied `positions` into a mesh it already had
  if (!positions) {
    viewer.setMesh('reconstruction', null);
    viewer.setMesh('distance', null);
  } else {
    copied = viewer.updateVertices('reconstruction', positions, colors, normals);
    // (A slider state is a view into page.sliderStates: a new mesh gets a copy, never the view itself.)
    if (!copied) {
      viewer.setMesh('reconstruction', { positions: fromStates ? positions.slice() : positions, colors,
                                         triangles: page.model.triangles });
    }
    showDistance(positions, normals, distance);
  }
  page.shown = { sigma2, df, observedRms, positions: copied ? viewer.positionsOf('reconstruction') : positions };
  if (asked !== undefined) viewer.render(); // draw now, not at the next animation frame
  // The arrays the viewer copied go back to the worker, which refills them on the next move.
  const spare = fromStates ? [] : [copied ? positions : null, normals, distance].filter(Boolean).map((a) => a.buffer);
  if (spare.length) client.send(REQUEST.recycle, { buffers: spare }, spare);
}

function showDistance(positions, normals, distance) {
  if (!distance) return;
  const mm = mmPerUnit(page.model.info.unit);
  if (!page.heat) page.heat = { maxMm: heatScale(distance, mm) };
  const colors = heatColors(distance, mm, page.heat.maxMm);
  ui.legendMid.textContent = formatMm(page.heat.maxMm / 2);
  ui.legendMax.textContent = `≥ ${formatMm(page.heat.maxMm)}`;
  if (!viewer.updateVertices('distance', positions, null, normals)) {
    viewer.setMesh('distance', { positions: Float32Array.from(positions), colors, triangles: page.model.triangles });
  } else {
    viewer.setColors('distance', colors);
  }
}

function formatMm(v) {
  return v >= 10 ? v.toFixed(0) : v >= 1 ? v.toFixed(1) : v.toFixed(2);
}

function onCompletion({ mesh, observed }) {
  page.completion = mesh ? { mesh, observed } : null;
  showCompletion();
}

function showCompletion() {
  const c = page.completion;
  if (!c) {
    viewer.setMesh('completion', null);
    updateOverlays();
    return;
  }
  const colors = provenanceColors(c.mesh.colors, c.observed, ui.colours.checked);
  if (!viewer.updateVertices('completion', c.mesh.positions)) {
    viewer.setMesh('completion', { positions: c.mesh.positions, colors, triangles: c.mesh.triangles });
  }
  viewer.setColors('completion', colors);
  updateOverlays();
}

function onExplore({ positions, colors, base, pins = 0 }) {
  page.explore.positions = positions;
  page.explore.base = base;
  if (pins !== page.explore.pins) {
    page.explore.pins = pins;
    buildPolymorphRows();
  }
  if (!viewer.updateVertices('explore', positions, colors)) {
    viewer.setMesh('explore', { positions, colors, triangles: page.model.triangles });
    updateOverlays();
  }
}

// --- Requests -------------------------------------------------------------------------------------------

const client = new WorkerClient(new URL('./worker.js', import.meta.url), onEvent);

function readyMessage() {
  const m = page.model;
  let ex = 'no example: open a scan';
  if (page.example) {
    const how = page.example.kind === 'fitted' && page.fit
      ? `fitted in ${(page.fit.ms / 1000).toFixed(1)} s, ${page.example.observed.toLocaleString('en')} of ` +
        `${m.info.vertices.toLocaleString('en')} model vertices matched`
      : `${page.example.observed.toLocaleString('en')} of ${m.info.vertices.toLocaleString('en')} vertices observed`;
    ex = `example ${page.example.name}: ${how}`;
  }
  // Notes of the scan's reading (several mesh files given, a part it refers to not given).
  const notes = page.example && page.scanNotes.name === page.example.name ? page.scanNotes.notes : [];
  return `Ready — ${m.name} (${m.info.shapeComponents} shape components); ${ex}.` +
    fitWarnings().map((w) => ` Warning: ${w}.`).join('') +
    notes.map((n) => ` Note: ${n}.`).join('') + (viewerNote ? ` (${viewerNote})` : '');
}

/** The warnings of the fit that made the current example (fit::FitResult::warnings); [] otherwise. */
function fitWarnings() {
  return page.example?.kind === 'fitted' && page.fit?.name === page.example.name ? (page.fit.warnings ?? []) : [];
}

/** Runs a load request (init, loadModel, loadScan) with the progress shown; resolves when settled. */
async function runLoad(type, payload, transfer, { failedPhase = 'ready' } = {}) {
  const session = page.session;
  setPhase(page.phase === 'loading' ? 'loading' : 'busy');
  ui.progress.value = 0;
  page.progressLog = [];
  try {
    const result = await client.call(type, payload, transfer);
    if (session !== page.session) return false;
    if (type === REQUEST.loadScan) {
      page.fit = result?.kind === 'fitted' ? result : page.fit;
      page.scanNotes = { name: result?.name ?? null, notes: result?.notes ?? [] };
    }
    setPhase('ready');
    setStatus(readyMessage(), fitWarnings().length ? 'warning' : 'info');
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
  client.call(REQUEST.reconstruct, { sigma2, sentAt: performance.timeOrigin + performance.now() })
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
  page.inputAt.set(sigma2, performance.now());
  const text = formatSigma2(sigma2, page.model.info.unit);
  ui.sigma2Text.textContent = text;
  ui.slider.setAttribute('aria-valuetext', text);
  if (!showSliderState(Number(ui.slider.value))) requestReconstruction(sigma2);
  if (page.explore.touched) requestExplore();
});

// The completion (a graph blend over the whole mesh, ~10× a reconstruction) follows the slider when it is
// let go, and only once the slider has rested for a moment (holding an arrow key fires `change` per step).
const COMPLETION_DELAY_MS = 250;
ui.slider.addEventListener('change', () => {
  if (!page.model || !page.example) return;
  clearTimeout(page.completionTimer);
  page.completionTimer = setTimeout(() => {
    page.completionTimer = null;
    const session = page.session;
    client.call(REQUEST.complete, { sigma2: currentSigma2() })
      .catch((e) => { if (!(e instanceof CancelledError) && session === page.session) showError(e); })
      .finally(checkIdle);
  }, COMPLETION_DELAY_MS);
});
ui.slider.addEventListener('input', () => {
  if (page.completionTimer === null) return;
  clearTimeout(page.completionTimer);
  page.completionTimer = null;
  // the `change` that ends this move schedules it again
});

// --- Explore ----------------------------------------------------------------------------------------------

function buildComponentSliders(info) {
  ui.components.replaceChildren();
  const add = (kind, j) => {
    const id = `${kind}-component-${j}`;
    const field = document.createElement('div');
    field.className = 'field compact';
    const label = document.createElement('label');
    label.htmlFor = id;
    label.innerHTML = `${kind === 'shape' ? 'Shape' : 'Colour'} component ${j + 1} <span class="value">+0.0 σ</span>`;
    const input = document.createElement('input');
    Object.assign(input, { type: 'range', id, min: '-3', max: '3', step: '0.1', value: '0' });
    input.dataset.testid = id;
    input.dataset.kind = kind;
    input.dataset.index = String(j);
    input.disabled = page.phase !== 'ready';
    input.addEventListener('input', () => {
      label.querySelector('.value').textContent = `${Number(input.value) >= 0 ? '+' : '−'}${Math.abs(Number(input.value)).toFixed(1)} σ`;
      requestExplore();
    });
    field.append(label, input);
    ui.components.append(field);
  };
  for (let j = 0; j < Math.min(SHAPE_SLIDERS, info.shapeComponents); ++j) add('shape', j);
  for (let j = 0; j < Math.min(TEXTURE_SLIDERS, info.textureComponents); ++j) add('texture', j);
}

function exploreParams() {
  const offsets = (kind) => Array.from(ui.components.querySelectorAll(`input[data-kind="${kind}"]`), (el) => Number(el.value));
  return {
    sigma2: currentSigma2(),
    factor: Number(ui.caricature.value),
    shapeOffsets: offsets('shape'),
    textureOffsets: offsets('texture'),
    morphTo: ui.morphTo.value,
    t: Number(ui.morph.value),
  };
}

function updateExploreTexts() {
  ui.caricatureText.textContent = `×${Number(ui.caricature.value).toFixed(2)}`;
  ui.morphText.textContent = Number(ui.morph.value).toFixed(2);
}

/** Asks for the explore face (coalesced like the reconstruction); `extra` = { random, useCurrent, pin }. */
// --- Polymorph (eq. 1): weights over the faces the page knows --------------------------------------------

/** The faces a polymorph can blend now: [source, label] (sources as worker.js sourceCoefficients names them). */
function polymorphSources() {
  const out = [];
  if (page.example) out.push(['current', 'the reconstruction at σ²']);
  out.push(['mean', 'the mean face']);
  if (page.example?.kind === 'fitted') out.push(['fit', 'the fitted scan (SND)']);
  for (let i = 0; i < page.explore.pins; ++i) out.push([`pin-${i}`, `pinned face ${i + 1}`]);
  (page.model?.training?.names ?? []).forEach((name, i) => out.push([`training-${i}`, `training: ${name}`]));
  return out;
}

/** Rebuilds the weight rows (keeping weights already typed); the reconstruction starts at 1, others at 0. */
function buildPolymorphRows() {
  const before = Object.fromEntries(polymorphWeights().map((w) => [w.source, w.weight]));
  ui.polymorphRows.replaceChildren();
  for (const [source, label] of polymorphSources()) {
    const id = `polymorph-weight-${source}`;
    const l = document.createElement('label');
    l.htmlFor = id;
    l.textContent = label;
    const input = Object.assign(document.createElement('input'), { type: 'number', id, step: '0.05', min: '-3', max: '3' });
    input.value = String(before[source] ?? (source === 'current' ? 1 : 0));
    input.dataset.testid = id;
    input.dataset.source = source;
    input.disabled = page.phase !== 'ready';
    input.addEventListener('input', () => {
      showPolymorphSum();
      if (page.explore.base === 'polymorph' && polymorphSumOk()) requestExplore({ polymorph: polymorphWeights() });
    });
    ui.polymorphRows.append(l, input);
  }
  showPolymorphSum();
}

function polymorphWeights() {
  return Array.from(ui.polymorphRows.querySelectorAll('input'), (el) => ({ source: el.dataset.source, weight: Number(el.value) || 0 }));
}

const polymorphSumOk = () => Math.abs(polymorphWeights().reduce((a, w) => a + w.weight, 0)) > 1e-12;

function showPolymorphSum() {
  const sum = polymorphWeights().reduce((a, w) => a + w.weight, 0);
  const one = Math.abs(sum - 1) < 1e-9;
  ui.polymorphSum.textContent = `Σ w = ${sum.toFixed(2)}` +
    (one ? '' : Math.abs(sum) < 1e-12 ? ': no blend (eq. 1 needs a sum of 1)' : `: each weight is divided by ${sum.toFixed(2)}`);
  ui.polymorphSum.classList.toggle('off', !one);
  ui.polymorphApply.disabled = page.phase !== 'ready' || !polymorphSumOk();
}

ui.polymorphApply.addEventListener('click', () => {
  if (!polymorphSumOk()) return;
  if (ui.view.value !== 'all' && ui.view.value !== 'explore') { // show where the blend appears
    ui.view.value = 'explore';
    viewer.setView('explore');
  }
  requestExplore({ polymorph: polymorphWeights() });
});

function requestExplore(extra = {}) {
  if (!page.model) return;
  page.explore.touched = true;
  if (page.exploreInFlight) {
    page.explorePending = { ...(page.explorePending ?? {}), ...extra };
    return;
  }
  const session = page.session;
  page.exploreInFlight = true;
  client.call(REQUEST.explore, { ...exploreParams(), ...extra })
    .catch((e) => { if (!(e instanceof CancelledError) && session === page.session) showError(e); })
    .finally(() => {
      if (session !== page.session) return;
      page.exploreInFlight = false;
      const next = page.explorePending;
      page.explorePending = null;
      if (next !== null) requestExplore(next);
      else checkIdle();
    });
}

ui.caricature.addEventListener('input', () => { updateExploreTexts(); requestExplore(); });
ui.morph.addEventListener('input', () => { updateExploreTexts(); requestExplore(); });
ui.morphTo.addEventListener('change', () => requestExplore());
ui.randomFace.addEventListener('click', () => {
  page.explore.seed += 1;
  requestExplore({ random: page.explore.seed });
  setStatus(`Random face ${page.explore.seed - 1} (coefficients drawn from N(0, 1)).`);
});
ui.useCurrent.addEventListener('click', () => requestExplore({ useCurrent: true }));
ui.pinFace.addEventListener('click', () => {
  requestExplore({ pin: true });
  ui.morphTo.value = 'pinned';
  setStatus('Pinned this face: morph to it with the slider (then try a random face).');
});

// --- Files: picker and drag and drop -------------------------------------------------------------------

/** Whether a .glb/.gltf is an rmorph model (asset.extras.rmorph in its JSON) rather than a scan. */
function isRmorphModel(bytes) {
  const u8 = new Uint8Array(bytes);
  const view = new DataView(bytes);
  let json = '';
  if (u8.length >= 20 && view.getUint32(0, true) === 0x46546c67) {
    json = new TextDecoder().decode(u8.subarray(20, 20 + Math.min(view.getUint32(12, true), u8.length - 20)));
  } else if (u8[0] === 0x7b) {
    json = new TextDecoder().decode(u8.subarray(0, Math.min(u8.length, 1 << 22)));
  }
  return /"rmorph"\s*:\s*\{[^}]*"format"/.test(json);
}

async function openFile(file, type) {
  if (!file) return;
  const limit = type === REQUEST.loadModel ? MAX_MODEL_BYTES : SCAN_LIMIT;
  if (file.size > limit) {
    showError(new Error(`${file.name}: ${(file.size / 2 ** 20).toFixed(0)} MB is larger than this page opens ` +
      `(${(limit / 2 ** 20).toFixed(0)} MB); use the rmorph command line for it`));
    return;
  }
  let bytes;
  try {
    bytes = await file.arrayBuffer();
  } catch (e) {
    showError(new Error(`${file.name}: could not be read (${e?.message ?? e})`));
    return;
  }
  if (type === null) {
    const model = (/\.(glb|gltf)$/i.test(file.name) && isRmorphModel(bytes)) || /\.h5$/i.test(file.name);
    type = model ? REQUEST.loadModel : REQUEST.loadScan;
  }
  const payload = type === REQUEST.loadModel
    ? { bytes, name: file.name, sigma2: null }
    : { bytes, name: file.name, sigma2: currentSigma2() };
  setStatus(`Reading ${file.name}…`);
  const ok = await runLoad(type, payload, [bytes]).catch(() => false);
  if (ok && type === REQUEST.loadModel) page.modelFile = file;
}

/**
 * Opens a scan given as several files (an OBJ with its .mtl and images, a .gltf with its .bin and images)
 * or as a .zip: the worker picks the mesh file among them (messages.js LoadScanRequest) and reads it with
 * the others as the files it refers to. The files together may hold at most the scan size limit.
 */
async function openScanFiles(files) {
  const list = files.map((f) => f.name).join(', ');
  const total = files.reduce((sum, f) => sum + f.size, 0);
  if (total > SCAN_LIMIT) {
    showError(new Error(`${list}: ${(total / 2 ** 20).toFixed(0)} MB together is larger than this page opens ` +
      `(${(SCAN_LIMIT / 2 ** 20).toFixed(0)} MB); use the rmorph command line for it`));
    return;
  }
  let buffers;
  try {
    buffers = await Promise.all(files.map((f) => f.arrayBuffer()));
  } catch (e) {
    showError(new Error(`${list}: could not be read (${e?.message ?? e})`));
    return;
  }
  const [first, ...rest] = files;
  const related = rest.map((f, i) => ({ name: f.name, bytes: buffers[i + 1] }));
  setStatus(`Reading ${list}…`);
  await runLoad(REQUEST.loadScan, { bytes: buffers[0], name: first.name, related, sigma2: currentSigma2(), maxBytes: SCAN_LIMIT },
    buffers).catch(() => false);
}

/** One file opens as before (a scan, or a model dropped on the view); several, or a .zip, as a scan in parts. */
function openFiles(fileList, type) {
  const files = Array.from(fileList ?? []);
  if (files.length === 0) return undefined;
  if (files.length === 1 && !/\.zip$/i.test(files[0].name)) return openFile(files[0], type);
  return openScanFiles(files);
}

/** Reopens the user's model after a cancel (the respawned worker starts from the default). */
async function reopenModel(file) {
  let bytes;
  try {
    bytes = await file.arrayBuffer();
  } catch (e) {
    page.modelFile = null;
    showError(new Error(`${file.name}: could not be read again after the cancel (${e?.message ?? e}); the default model is loaded`));
    return false;
  }
  setStatus(`Cancelled; reopening ${file.name}…`);
  const session = page.session;
  const ok = await runLoad(REQUEST.loadModel, { bytes, name: file.name, sigma2: null }, [bytes]).catch(() => false);
  if (!ok && session === page.session) page.modelFile = null; // failed (shown): the default stays
  return ok;
}

function takeInput(input, type) {
  const files = Array.from(input.files ?? []);
  input.value = '';
  return type === REQUEST.loadScan ? openFiles(files, type) : openFile(files[0], type);
}

ui.modelInput.addEventListener('change', () => takeInput(ui.modelInput, REQUEST.loadModel));
ui.scanInput.addEventListener('change', () => takeInput(ui.scanInput, REQUEST.loadScan));

for (const name of ['dragenter', 'dragover']) {
  ui.viewerArea.addEventListener(name, (e) => {
    e.preventDefault();
    if (page.phase === 'ready') ui.viewerArea.classList.add('dropping');
  });
}
ui.viewerArea.addEventListener('dragleave', () => ui.viewerArea.classList.remove('dropping'));
// A file dropped anywhere else must not replace the page (the browser's default is to open it).
for (const name of ['dragover', 'drop']) {
  window.addEventListener(name, (e) => {
    if (!ui.viewerArea.contains(e.target)) e.preventDefault();
  });
}
ui.viewerArea.addEventListener('drop', (e) => {
  e.preventDefault();
  ui.viewerArea.classList.remove('dropping');
  const files = Array.from(e.dataTransfer?.files ?? []);
  if (files.length === 0) return;
  if (page.phase !== 'ready') {
    showError(new Error(`${files.map((f) => f.name).join(', ')}: the page is busy; drop ${files.length > 1 ? 'them' : 'it'} ` +
      'again when the current work is done'));
    return;
  }
  openFiles(files, null);
});

// --- Export -----------------------------------------------------------------------------------------------

const MIME = { glb: 'model/gltf-binary', ply: 'application/octet-stream', obj: 'model/obj', json: 'application/json', txt: 'text/plain' };

function download(bytes, name, type = MIME[name.split('.').pop()] ?? 'application/octet-stream') {
  const url = URL.createObjectURL(new Blob([bytes], { type }));
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  a.hidden = true;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}


/**
 * The export controls: what needs an example (reconstruction, completion, coefficients of the
 * reconstruction) waits for one; the model is a model GLB (no frame, no format choice); Draco is for GLB.
 */
function syncExportControls(usable = page.phase === 'ready' && page.model !== null) {
  const what = ui.exportWhat.value;
  const needsExample = what === 'reconstruction' || what === 'completion';
  ui.exportWhat.disabled = !usable;
  ui.exportFrame.disabled = !usable || what === 'model';
  ui.exportFormat.disabled = !usable || what === 'model';
  ui.exportDraco.disabled = !usable || what === 'model' || ui.exportFormat.value !== 'glb';
  ui.exportGo.disabled = !usable || (needsExample && page.example === null);
  ui.exportCoefficients.disabled = !usable || what === 'model' || (needsExample && page.example === null);
}
for (const el of [ui.exportWhat, ui.exportFormat]) el.addEventListener('change', () => syncExportControls());

ui.exportGo.addEventListener('click', async () => {
  if (!page.model) return;
  const what = ui.exportWhat.value;
  const sigma2 = what === 'explored' ? currentSigma2() : page.shown.sigma2 ?? currentSigma2();
  const draco = ui.exportDraco.checked && !ui.exportDraco.disabled;
  const payload = { what, frame: ui.exportFrame.value, format: what === 'model' ? 'glb' : ui.exportFormat.value,
                    draco, sigma2, explore: what === 'explored' ? exploreParams() : undefined };
  const session = page.session;
  try {
    const { bytes, name, frame } = await client.call(REQUEST.export, payload);
    if (session !== page.session) return;
    download(bytes, name);
    const describe = what === 'model' ? 'the model'
      : what === 'explored' ? `caricature ×${Number(ui.caricature.value).toFixed(2)}` : formatSigma2(sigma2, page.model.info.unit);
    const where = what === 'model' ? '' : frame === 'scan' ? ', in the scan\'s frame' :
      payload.frame === 'scan' ? ', in the model\'s frame (this example was not fitted: its frame is the model\'s)' : ', in the model\'s frame';
    setStatus(`Exported ${name} (${(bytes.byteLength / 1024).toFixed(0)} kB, ${describe}${where}${draco ? ', Draco' : ''}).`);
  } catch (e) {
    if (!(e instanceof CancelledError) && session === page.session) showError(e);
  } finally {
    checkIdle();
  }
});

ui.exportCoefficients.addEventListener('click', async () => {
  if (!page.model) return;
  const what = ui.exportWhat.value;
  const session = page.session;
  try {
    const { text, name } = await client.call(REQUEST.coefficients,
      { what, sigma2: what === 'explored' ? currentSigma2() : page.shown.sigma2 ?? currentSigma2(),
        explore: what === 'explored' ? exploreParams() : undefined });
    if (session !== page.session) return;
    const bytes = new TextEncoder().encode(text);
    download(bytes.buffer, name, 'application/json');
    setStatus(`Exported ${name} (the coefficients; \`rmorph export --coefficients ${name}\` rebuilds the face).`);
  } catch (e) {
    if (!(e instanceof CancelledError) && session === page.session) showError(e);
  } finally {
    checkIdle();
  }
});

// --- Review (the paper's supervisor) ---------------------------------------------------------------------

/** Thumbnail size of the review grid, CSS pixels (drawn at the device pixel ratio, up to 2). */
const THUMB_W = 62, THUMB_H = 74;

function setupReview(training) {
  ui.reviewList.replaceChildren();
  page.review = { drawn: 0, filling: false, canvases: [] };
  if (!training) {
    ui.reviewBox.disabled = true;
    ui.reviewNote.textContent = 'Unavailable for this model: its file does not carry the coefficients of the ' +
      'examples it was learnt from (models made by rmorph train carry them), so there is nothing to review.';
    return;
  }
  ui.reviewBox.disabled = false;
  ui.reviewNote.textContent = `${training.names.length} training examples, each as its caricature (×2) and ` +
    'anti-face (×−1), where correspondence errors show most. Click a face to see it large in the Explore ' +
    'panel; untick the ones that look wrong; save the list for rmorph train --accept.';
  const ratio = Math.min(window.devicePixelRatio || 1, 2);
  const canvases = [];
  training.names.forEach((name, i) => {
    const card = document.createElement('div');
    card.className = 'review-row';
    card.setAttribute('role', 'group');
    card.setAttribute('aria-label', name);
    const check = document.createElement('input');
    Object.assign(check, { type: 'checkbox', checked: true, id: `review-${i}` });
    check.dataset.name = name;
    check.addEventListener('change', () => card.classList.toggle('rejected', !check.checked));
    const label = document.createElement('label');
    label.htmlFor = check.id;
    label.textContent = name;
    label.title = name;
    const head = document.createElement('div');
    head.className = 'review-head';
    head.append(check, label);
    const faces = document.createElement('div');
    faces.className = 'review-faces';
    for (const [factor, text] of [[2, 'caricature'], [-1, 'anti-face']]) {
      const b = document.createElement('button');
      b.type = 'button';
      b.className = 'review-face';
      b.title = `${name}: show the ${text} in the Explore panel`;
      const canvas = document.createElement('canvas');
      canvas.width = Math.round(THUMB_W * ratio);
      canvas.height = Math.round(THUMB_H * ratio);
      canvas.style.width = `${THUMB_W}px`;
      canvas.style.height = `${THUMB_H}px`;
      canvas.dataset.factor = String(factor);
      const caption = document.createElement('span');
      caption.textContent = text;
      b.append(canvas, caption);
      b.addEventListener('click', () => showReviewFace(i, factor));
      faces.append(b);
      canvases.push({ index: i, factor, canvas });
    }
    card.append(head, faces);
    ui.reviewList.append(card);
  });
  page.review.canvases = canvases;
  fillReviewThumbnails(canvases);
}

/** Draws the review grid again (colours switched): a new fill; the one in progress, if any, stops. */
function redrawReviewThumbnails() {
  const canvases = page.review.canvases;
  if (!canvases?.length) return;
  page.review = { drawn: 0, filling: false, canvases };
  fillReviewThumbnails(canvases);
}

/**
 * Draws the review grid's thumbnails one face at a time (one worker request each, so the slider and the
 * other requests interleave); stops when the model changes or the page is cancelled.
 */
async function fillReviewThumbnails(canvases) {
  const review = page.review;
  const session = page.session;
  const triangles = page.model.triangles;
  if (!viewer.available) return;
  review.filling = true;
  try {
    for (const { index, factor, canvas } of canvases) {
      const face = await client.call(REQUEST.review, { index, factor });
      if (review !== page.review || session !== page.session) return;
      if (viewer.drawThumbnail(face, triangles, canvas)) review.drawn += 1;
      await new Promise((r) => setTimeout(r, 0)); // let input and other replies in between
    }
  } catch (e) {
    if (!(e instanceof CancelledError) && review === page.review && session === page.session) showError(e);
  } finally {
    review.filling = false;
    checkIdle();
  }
}

async function showReviewFace(i, factor) {
  const session = page.session;
  try {
    const face = await client.call(REQUEST.review, { index: i, factor });
    if (session !== page.session) return;
    onExplore({ positions: face.positions, colors: face.colors });
    setStatus(`${face.name}: ${factor < 0 ? 'anti-face' : 'caricature'}.`);
  } catch (e) {
    if (!(e instanceof CancelledError) && session === page.session) showError(e);
  }
}

ui.reviewSave.addEventListener('click', () => {
  const accepted = Array.from(ui.reviewList.querySelectorAll('input[type="checkbox"]'))
    .filter((c) => c.checked).map((c) => c.dataset.name);
  const blob = new Blob([accepted.join('\n') + '\n'], { type: 'text/plain' });
  const url = URL.createObjectURL(blob);
  const a = Object.assign(document.createElement('a'), { href: url, download: 'accepted.txt', hidden: true });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
  setStatus(`Saved accepted.txt (${accepted.length} examples): pass it to rmorph train --accept.`);
});

// --- Start and cancel -----------------------------------------------------------------------------------

let resolveReady, rejectReady;
const ready = new Promise((res, rej) => { resolveReady = res; rejectReady = rej; });
ready.catch(() => {}); // a failed start is shown in the status; the promise is for tests

function start() {
  page.session += 1;
  clearTimeout(page.completionTimer);
  page.completionTimer = null;
  page.inFlight = 0;
  page.pendingSigma2 = null;
  page.exploreInFlight = false;
  page.explorePending = null;
  page.sliderStatesPending = false;
  page.brush = { brushed: 0, painting: false, points: [], inFlight: false, strokes: 0 };
  page.plainInFlight = 0;
  page.textureInFlight = 0;
  page.textureSigma2 = null;
  page.fit = null;
  setPhase('loading');
  client.spawn();
  return runLoad(REQUEST.init, { ...DEFAULTS }, [], { failedPhase: 'failed' });
}

ui.cancel.addEventListener('click', () => {
  client.terminate();
  const file = page.modelFile;
  setStatus(file ? `Cancelled; restarting and reopening ${file.name}…` : 'Cancelled; reloading the default model…');
  start()
    .then(async (ok) => {
      // A cancel during this reopening is a new session: its start() takes over from here.
      if (ok && file && page.modelFile === file) ok = await reopenModel(file);
      if (ok) resolveReady();
    }, rejectReady);
});

start().then((ok) => {
  if (!ok) return;
  if (page.timings.readyAt === null) {
    page.timings.readyAt = performance.now();
    // …and when that state is first drawn (the next frame; null without WebGL).
    const frames = viewer.frames;
    const wait = () => {
      if (viewer.frames > frames) page.timings.firstFrameAt = viewer.lastFrameAt;
      else if (viewer.available) requestAnimationFrame(wait);
    };
    requestAnimationFrame(wait);
  }
  resolveReady();
}, rejectReady);

// --- Test interface (see the top of this file) ------------------------------------------------------------

window.rmorphPage = Object.freeze({
  ready,
  /** A copy of the vertex colours a panel shows (Float32Array, linear RGB), or null. */
  panelColors(panel) {
    return viewer.colorsOf(panel);
  },
  /** A copy of the positions a panel shows (Float32Array), or null. */
  panelPositions(panel) {
    const p = viewer.positionsOf(panel);
    return p ? Float32Array.from(p) : null;
  },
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
      fitWarnings: fitWarnings(),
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
      holeError: page.hole.error,
      holeCurve: page.hole.curve ? [...page.hole.curve] : null,
      holeOfMean: page.hole.ofMean,
      holeMinimum: plots.rms.secondMinimum,
      brushedVertices: page.brush.brushed,
      brushStrokes: page.brush.strokes,
      comparing: page.comparing,
      exploreBase: page.explore.base,
      pins: page.explore.pins,
      polymorph: polymorphWeights(),
      sigma2Texture: page.textureSigma2 ?? page.model?.info.sigma2Texture ?? null,
      textureSliderPosition: page.model?.textureScale ? Number(ui.textureSlider.value) : null,
      exampleName: page.example?.name ?? null,
      exampleKind: page.example?.kind ?? null,
      observedVertices: page.example?.observed ?? null,
      exampleColorMean: page.example?.colorMean ? [...page.example.colorMean] : null,
      reconstructionPositions: page.shown.positions ? Float32Array.from(page.shown.positions) : null,
      explorePositions: page.explore.positions ? Float32Array.from(page.explore.positions) : null,
      reconstructRequests: page.reconstructRequests,
      recycledArrays: page.recycledArrays,
      sliderStates: page.sliderStates ? page.sliderStates.sigma2.length : 0,
      sliderStateMoves: page.sliderStateMoves,
      maxInFlight: page.maxInFlight,
      webgl: viewer.available,
      frames: viewer.frames,
      view: viewer.view,
      shownPanels: viewer.shownPanels,
      panels: PANELS.filter((p) => viewer.meshes[p]),
      coloursOn: viewer.coloursOn,
      fit: page.fit ? { ...page.fit } : null,
      heatScaleMm: page.heat?.maxMm ?? null,
      curves: page.curves ? { df: [...page.curves.df], rms: page.curves.rms ? [...page.curves.rms] : null } : null,
      timings: structuredClone(page.timings),
      progressLog: page.progressLog.map((p) => ({ ...p })),
      reviewEnabled: !ui.reviewBox.disabled,
      reviewThumbnails: page.review.drawn,
      reviewNote: ui.reviewNote.textContent,
    };
  },
});
