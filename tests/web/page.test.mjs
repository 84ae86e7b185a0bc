// Browser test of the assembled page (build/web, made by tools/assemble-web.sh) in headless Debian
// Chromium: start, rendering, the σ² slider, glTF export, bad input and cancel. Drives the real page
// through its controls (data-testid, DESIGN.md §7) and reads its state through window.rmorphPage (app.js).
//
//   bash tools/assemble-web.sh && node --test tests/web/
//
// Writes a screenshot to build/web-test/page.png.

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import validator from 'gltf-validator';
import { artifactDir, delay, launchChromium, requireAssembledPage, startServer, webRoot, gotoReady } from './helpers.mjs';
import { decodePng, regionStats } from './png.mjs';

/**
 * A binary little-endian PLY whose vertices are x y z (float) red green blue valid (uchar), rewritten
 * without the `valid` property (what a scan in the model's topology without a mask looks like).
 */
function withoutValid(ply) {
  const end = ply.indexOf('end_header\n') + 'end_header\n'.length;
  const header = ply.subarray(0, end).toString('latin1');
  assert.match(header, /property float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar valid\n/);
  assert.match(header, /format binary_little_endian/);
  const n = Number(header.match(/element vertex (\d+)/)[1]);
  const body = ply.subarray(end);
  const vertices = Buffer.alloc(15 * n);
  for (let i = 0; i < n; ++i) body.copy(vertices, 15 * i, 16 * i, 16 * i + 15);
  return Buffer.concat([Buffer.from(header.replace('property uchar valid\n', ''), 'latin1'), vertices, body.subarray(16 * n)]);
}

const T = (id) => `[data-testid="${id}"]`;

describe('rmorph page', { timeout: 240_000 }, () => {
  let server, browser, context, page, origin;
  const requests = [];
  const consoleErrors = [];

  const state = () => page.evaluate(() => window.rmorphPage.state());
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());
  const positionsOf = (s) => Array.from(s.reconstructionPositions);

  function watch(p) {
    p.on('console', (msg) => { if (msg.type() === 'error') consoleErrors.push(`console: ${msg.text()}`); });
    p.on('pageerror', (err) => consoleErrors.push(`pageerror: ${err.message}`));
    p.on('worker', (w) => w.on('console', (msg) => { if (msg.type() === 'error') consoleErrors.push(`worker console: ${msg.text()}`); }));
  }

  /** 40 σ² input events in one task, from position 80 down to 41 (the model's σ²). */
  const sweep = (p) => p.evaluate(() => {
    const el = document.querySelector('[data-testid="sigma2-slider"]');
    for (let pos = 80; pos >= 41; --pos) {
      el.value = String(pos);
      el.dispatchEvent(new Event('input', { bubbles: true }));
    }
  });

  /** Waits for the status line to show an error and returns its text. */
  async function waitForError() {
    await page.waitForFunction(() => window.rmorphPage.state().statusKind === 'error', null, { timeout: 20_000 });
    await idle();
    return (await state()).status;
  }

  before(async () => {
    requireAssembledPage();
    fs.mkdirSync(artifactDir, { recursive: true });
    server = await startServer();
    origin = new URL(server.url).origin;
    browser = await launchChromium();
    context = await browser.newContext({ acceptDownloads: true, viewport: { width: 1280, height: 720 } });
    context.on('request', (r) => requests.push(r.url()));
    page = await context.newPage();
    watch(page);
    await gotoReady(page, server.url);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  it('starts ready, renders the faces, and asks only its own origin', async () => {
    const s = await state();
    assert.equal(s.phase, 'ready');
    assert.match(s.status, /^Ready/);
    assert.equal(s.statusKind, 'info');
    assert.equal(s.webgl, true, 'WebGL (SwiftShader) should be available');
    assert.ok(s.frames > 0, 'the viewer drew frames');
    assert.ok(s.shapeComponents > 0 && s.vertices > 0);
    assert.ok(s.sigma2Model > 0);
    assert.equal(s.sliderPosition, s.sliderDefault);
    assert.equal(s.sigma2, s.sigma2Model, 'the first reconstruction is at the model σ²');
    assert.ok(s.observedVertices > 0 && s.observedVertices < s.vertices, 'the default example is partial');
    assert.equal(s.reconstructionPositions.length, 3 * s.vertices);
    assert.match(await page.textContent(T('df-value')), /^df = \d+\.\d{2}$/);

    // Every request went to the page's own origin, including the worker's (wasm, model, example).
    const foreign = requests.filter((u) => !u.startsWith(origin + '/') && !u.startsWith('blob:' + origin) && !u.startsWith('data:'));
    assert.deepEqual(foreign, []);
    for (const f of ['app.js', 'worker.js', 'rmorph_web.wasm', 'default_model.glb', 'default_example.ply', 'vendor/three/three.module.js']) {
      assert.ok(requests.some((u) => u === `${origin}/${f}`), `${f} was requested`);
    }

    // The screenshot shows three shaded faces on the background, not a flat colour.
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    const canvas = page.locator(`${T('viewport')} canvas`);
    assert.equal(await canvas.count(), 1);
    const file = path.join(artifactDir, 'page.png');
    await page.screenshot({ path: file });
    const shot = decodePng(await canvas.screenshot({ path: path.join(artifactDir, 'canvas.png') }));
    const bg = Array.from(shot.data.subarray(0, 3)); // top-left corner
    const all = regionStats(shot, { background: bg });
    assert.ok(all.distinctColors > 50, `the canvas has ${all.distinctColors} colours`);
    for (let i = 0; i < 3; ++i) {
      const x0 = Math.floor((i * shot.width) / 3), x1 = Math.floor(((i + 1) * shot.width) / 3);
      const panel = regionStats(shot, { x0, x1, background: bg });
      assert.ok(panel.foregroundFraction > 0.05, `panel ${i}: a face covers ${(100 * panel.foregroundFraction).toFixed(1)} % of it`);
      assert.ok(panel.luminanceStd > 8, `panel ${i}: shading varies (luminance std ${panel.luminanceStd.toFixed(1)})`);
    }
  });

  it('explains σ², df (eq. 7) and the completion (eq. 8) on demand, one short paragraph each', async () => {
    for (const [id, must] of [['explain-sigma2', /eq\. 9/], ['explain-df', /eq\. 7/], ['explain-completion', /eq\. 8/]]) {
      const box = page.locator(T(id));
      assert.equal(await box.count(), 1, id);
      assert.equal(await box.evaluate((d) => d.open), false, `${id} is closed until asked for`);
      const paragraph = box.locator('p');
      assert.equal(await paragraph.isVisible(), false, `${id}: its text is hidden while closed`);
      await box.locator('summary').click();
      assert.equal(await box.evaluate((d) => d.open), true, `${id} opens on a click`);
      assert.equal(await paragraph.isVisible(), true);
      const text = (await paragraph.textContent()).replace(/\s+/g, ' ').trim();
      assert.match(text, must, `${id}: ${text}`);
      assert.ok(text.length > 150 && text.length < 700, `${id}: ${text.length} characters, a short paragraph`);
      await box.locator('summary').click();
      assert.equal(await box.evaluate((d) => d.open), false, `${id} closes again`);
    }
  });

  it('σ² slider: keyboard and fill change the reconstruction; df falls as σ² grows; 0 gives df = k', async () => {
    const s0 = await state();
    const slider = page.locator(T('sigma2-slider'));
    await slider.focus();
    for (let i = 0; i < 3; ++i) await page.keyboard.press('ArrowRight');
    await idle();
    const s1 = await state();
    assert.equal(s1.sliderPosition, s0.sliderPosition + 3);
    assert.ok(s1.sigma2 > s0.sigma2, 'σ² grew');
    assert.ok(s1.df < s0.df, `df fell: ${s0.df} → ${s1.df}`);
    const moved = positionsOf(s1).reduce((m, v, i) => Math.max(m, Math.abs(v - s0.reconstructionPositions[i])), 0);
    assert.ok(moved > 0, 'the reconstruction moved');
    // The default model is small: every position was precomputed for the example, and moves ask nothing.
    assert.equal(s1.sliderStates, s1.sliderMax + 1);
    assert.ok(s1.sliderStateMoves - s0.sliderStateMoves >= 1, 'the moves were shown from the slider states');
    assert.equal(s1.reconstructRequests, s0.reconstructRequests);

    for (let i = 0; i < 6; ++i) await page.keyboard.press('ArrowLeft');
    await idle();
    const s2 = await state();
    assert.equal(s2.sliderPosition, s0.sliderPosition - 3);
    assert.ok(s2.sigma2 < s0.sigma2);
    assert.ok(s2.df > s0.df, `df rose: ${s0.df} → ${s2.df}`);

    // A sweep with fill(): df strictly decreasing in σ²; the text shows the same df with 2 decimals.
    let previous = null;
    for (const pos of [0, 1, 11, 21, 31, 41, 51, 61, 71, 81]) {
      await slider.fill(String(pos));
      await idle();
      const s = await state();
      assert.equal(s.sliderPosition, pos);
      assert.equal((await page.textContent(T('df-value'))), `df = ${s.df.toFixed(2)}`);
      if (pos === 0) {
        assert.equal(s.sigma2, 0);
        assert.ok(Math.abs(s.df - s.shapeComponents) < 1e-6, `df(0) = ${s.df}, k = ${s.shapeComponents}`);
        assert.match(await page.textContent(T('sigma2-value')), /σ² = 0 \(plain\)/);
      } else {
        assert.ok(s.df < previous.df, `df(${s.sigma2}) = ${s.df} < df(${previous.sigma2}) = ${previous.df}`);
        assert.ok(s.observedRms >= previous.observedRms - 1e-12, 'the observed RMS grows with σ²');
      }
      previous = s;
    }
    const ends = await state();
    assert.ok(Math.abs(ends.sigma2 / (ends.sigma2Model * 1e4) - 1) < 1e-9, 'the right end is σ²_model · 1e4');

    // 40 input events in one task: each shown from the states, none asks the worker; the last one stays.
    const before = await state();
    await sweep(page);
    await idle();
    const after = await state();
    assert.equal(after.reconstructRequests, before.reconstructRequests);
    assert.equal(after.sliderStateMoves - before.sliderStateMoves, 40);
    assert.equal(after.sliderPosition, 41);
    assert.equal(after.sigma2, after.sigma2Model);
  });

  it('σ² slider without precomputed states (as for large models): the same faces from the worker', async () => {
    // A second page with ?sliderStates=0 asks the worker on every move; at the same slider positions it
    // must show exactly what the first page shows from its states (both run reconstructArrays).
    const other = await context.newPage();
    watch(other);
    try {
      await other.goto(`${server.url}?sliderStates=0`);
      await other.evaluate(() => window.rmorphPage.ready);
      await other.evaluate(() => window.rmorphPage.whenIdle());
      const stateOf = (p) => p.evaluate(() => window.rmorphPage.state());
      assert.equal((await stateOf(other)).sliderStates, 0);
      for (const pos of [0, 23, 41, 64]) {
        for (const p of [page, other]) {
          await p.locator(T('sigma2-slider')).fill(String(pos));
          await p.evaluate(() => window.rmorphPage.whenIdle());
        }
        const a = await state(), b = await stateOf(other);
        assert.equal(b.sigma2, a.sigma2);
        assert.equal(b.df, a.df);
        assert.equal(b.observedRms, a.observedRms);
        assert.deepEqual(Array.from(b.reconstructionPositions), Array.from(a.reconstructionPositions), `position ${pos}`);
      }
      // The page gives each move's arrays back and the worker refills them: two moves, one at a time, each
      // get their positions, normals and distance from the arrays of the move before.
      await other.locator(T('sigma2-slider')).focus();
      const r0 = (await stateOf(other)).recycledArrays;
      for (const key of ['ArrowLeft', 'ArrowRight']) {
        await other.keyboard.press(key);
        await other.evaluate(() => window.rmorphPage.whenIdle());
      }
      const recycled = (await stateOf(other)).recycledArrays - r0;
      assert.ok(recycled >= 6, `${recycled} arrays recycled over 2 moves`);
      // Coalescing: 40 input events in one task give at most 2 requests, and the last σ² is the one shown.
      const before = await stateOf(other);
      await sweep(other);
      await other.evaluate(() => window.rmorphPage.whenIdle());
      const after = await stateOf(other);
      assert.ok(after.reconstructRequests - before.reconstructRequests <= 2,
        `${after.reconstructRequests - before.reconstructRequests} requests for 40 inputs`);
      assert.equal(after.maxInFlight, 1);
      assert.equal(after.sliderStateMoves, 0);
      assert.equal(after.sliderPosition, 41);
      assert.equal(after.sigma2, after.sigma2Model);
    } finally {
      await other.close();
    }
  });

  it('exports a valid GLB of the reconstruction', async () => {
    const s = await state();
    await page.selectOption(T('export-what'), 'reconstruction');
    await page.selectOption(T('export-format'), 'glb');
    const [download] = await Promise.all([page.waitForEvent('download'), page.click(T('export-go'))]);
    assert.equal(download.suggestedFilename(), 'rmorph-reconstruction.glb');
    const file = path.join(artifactDir, 'rmorph-reconstruction.glb');
    await download.saveAs(file);
    const bytes = new Uint8Array(fs.readFileSync(file));
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    assert.equal(view.getUint32(0, true), 0x46546c67, 'GLB magic "glTF"');
    assert.equal(view.getUint32(4, true), 2, 'GLB version 2');
    assert.equal(view.getUint32(8, true), bytes.length, 'GLB length');
    const report = await validator.validateBytes(bytes);
    const errors = report.issues.messages.filter((m) => m.severity === 0);
    assert.equal(report.issues.numErrors, 0, JSON.stringify(errors.slice(0, 5)));
    // Its POSITION accessor has one vertex per model vertex.
    const jsonLength = view.getUint32(12, true);
    const gltf = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
    const position = gltf.accessors[gltf.meshes[0].primitives[0].attributes.POSITION];
    assert.equal(position.count, s.vertices);
    assert.match((await state()).status, /Exported rmorph-reconstruction\.glb/);
  });

  it('bad input shows the error in the status and leaves the page working', async () => {
    const modelInput = page.locator(T('model-input'));
    await modelInput.setInputFiles({ name: 'notes.txt', mimeType: 'text/plain', buffer: Buffer.from('just some text\n') });
    const textError = await waitForError();
    assert.match(textError, /notes\.txt/);
    assert.ok(textError.length > 'Error: notes.txt: '.length + 5, textError);

    await modelInput.setInputFiles({ name: 'empty.glb', mimeType: 'model/gltf-binary', buffer: Buffer.alloc(0) });
    await page.waitForFunction(() => /empty\.glb/.test(window.rmorphPage.state().status));
    const emptyError = await waitForError();
    assert.match(emptyError, /empty\.glb: .*empty/);

    // A valid GLB that is not an rmorph model: the page's own export.
    const plainGlb = fs.readFileSync(path.join(artifactDir, 'rmorph-reconstruction.glb'));
    await modelInput.setInputFiles({ name: 'plain.glb', mimeType: 'model/gltf-binary', buffer: plainGlb });
    await page.waitForFunction(() => /plain\.glb/.test(window.rmorphPage.state().status));
    assert.match(await waitForError(), /plain\.glb: not an rmorph model/);

    const ply = fs.readFileSync(path.join(webRoot, 'default_example.ply'));
    const scanInput = page.locator(T('scan-input'));
    await scanInput.setInputFiles({ name: 'truncated.ply', mimeType: 'application/octet-stream', buffer: ply.subarray(0, Math.floor(ply.length / 2)) });
    await page.waitForFunction(() => /truncated\.ply/.test(window.rmorphPage.state().status));
    assert.match(await waitForError(), /truncated\.ply/);

    // Still the default model and example, and the slider still works.
    const s0 = await state();
    assert.equal(s0.modelName, 'default_model.glb');
    assert.equal(s0.exampleName, 'default_example.ply');
    assert.equal(s0.phase, 'ready');
    const slider = page.locator(T('sigma2-slider'));
    await slider.focus();
    await page.keyboard.press('ArrowRight');
    await idle();
    const s1 = await state();
    assert.ok(s1.df < s0.df);
    assert.ok(positionsOf(s1).some((v, i) => v !== s0.reconstructionPositions[i]), 'the reconstruction moved');

    // A good scan in the model's topology is taken as the example.
    await scanInput.setInputFiles({ name: 'scan.ply', mimeType: 'application/octet-stream', buffer: ply });
    await page.waitForFunction(() => window.rmorphPage.state().exampleName === 'scan.ply');
    await idle();
    const s2 = await state();
    assert.equal(s2.statusKind, 'info');
    assert.match(s2.status, /^Ready.*scan\.ply/);
    assert.equal(s2.sigma2, s1.sigma2, 'reconstructed at the slider σ²');
    assert.equal(s2.observedVertices, s0.observedVertices);

    // The same scan without its `valid` property: every vertex observed.
    await scanInput.setInputFiles({ name: 'full.ply', mimeType: 'application/octet-stream', buffer: withoutValid(ply) });
    await page.waitForFunction(() => window.rmorphPage.state().exampleName === 'full.ply');
    await idle();
    const s3 = await state();
    assert.equal(s3.statusKind, 'info', s3.status);
    assert.equal(s3.observedVertices, s3.vertices);
  });

  it('cancel during loading respawns the worker and the page becomes ready again', async () => {
    // Hold the default model's download so that the click surely lands while loading.
    let held = 0;
    await context.route('**/default_model.glb', async (route) => {
      if (held++ === 0) await delay(2500);
      await route.continue().catch(() => {}); // the cancelled worker is gone by then
    });
    await page.reload();
    await page.waitForFunction(() => window.rmorphPage?.state().phase === 'loading');
    const g0 = (await state()).generation;
    await page.waitForFunction(() => /model/.test(window.rmorphPage.state().status));
    assert.equal((await state()).phase, 'loading');
    assert.ok(await page.locator(T('progress')).isVisible(), 'progress is shown while loading');
    await page.click(T('cancel'));
    await page.waitForFunction(() => window.rmorphPage.state().phase === 'ready', null, { timeout: 30_000 });
    await page.evaluate(() => window.rmorphPage.ready);
    await idle();
    const s = await state();
    assert.equal(s.generation, g0 + 1, 'a new worker');
    assert.match(s.status, /^Ready/);
    assert.equal(s.modelName, 'default_model.glb');
    assert.equal(held, 2, 'the model was requested again by the new worker');
    await context.unroute('**/default_model.glb');

    await page.locator(T('sigma2-slider')).fill('0');
    await idle();
    const z = await state();
    assert.ok(Math.abs(z.df - z.shapeComponents) < 1e-6);
  });

  it('logged no console errors', () => {
    assert.deepEqual(consoleErrors, []);
  });
});

describe('rmorph page without WebGL', { timeout: 120_000 }, () => {
  let server, browser;
  before(async () => {
    requireAssembledPage();
    server = await startServer();
    browser = await launchChromium(['--disable-webgl', '--disable-3d-apis']);
  });
  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  it('says so in the status and keeps the rest working', async () => {
    const page = await browser.newPage();
    const pageErrors = [];
    page.on('pageerror', (err) => pageErrors.push(err.message));
    await page.goto(server.url);
    await page.evaluate(() => window.rmorphPage.ready);
    await page.evaluate(() => window.rmorphPage.whenIdle());
    const s0 = await page.evaluate(() => window.rmorphPage.state());
    assert.equal(s0.webgl, false);
    assert.match(s0.status, /^Ready.*WebGL/);
    await page.locator(T('sigma2-slider')).fill('0');
    await page.evaluate(() => window.rmorphPage.whenIdle());
    const s1 = await page.evaluate(() => window.rmorphPage.state());
    assert.ok(Math.abs(s1.df - s1.shapeComponents) < 1e-6);
    assert.ok(s1.reconstructionPositions.some((v, i) => v !== s0.reconstructionPositions[i]));
    assert.deepEqual(pageErrors, []);
  });
});
