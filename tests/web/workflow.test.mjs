// Browser walk-through of issue 8's "Done when" on the assembled page (build/web) in headless Debian
// Chromium: drop a generated scan with holes (`rmorph synth`: its own tessellation, mm, turned), see the
// progress, cancel once, fit again, switch every view, drag the σ² slider (df, plots, mesh), explore
// (caricature, components, random, morph), export and re-open the GLBs, a Draco scan, a broken file, the
// size limit, keyboard labels, the review panel, and no request beyond the page's own files.
//
//   bash tools/assemble-web.sh && node --test tests/web/
//
// Needs the native CLI (RMORPH_CLI, default build/native-release/tools/rmorph) for `rmorph synth`, and
// the assets (RMORPH_ASSETS) for the Draco example. Screenshots go to build/web-test/.

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import validator from 'gltf-validator';
import { artifactDir, launchChromium, repoRoot, requireAssembledPage, startServer, gotoReady } from './helpers.mjs';
import { decodePng, regionStats } from './png.mjs';

const T = (id) => `[data-testid="${id}"]`;
const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');
const assets = process.env.RMORPH_ASSETS ?? path.join(repoRoot, 'build', 'native-release', 'assets');

/** Mean absolute difference of two decoded screenshots of the same size (0..255). */
function imageDifference(a, b) {
  assert.equal(a.width, b.width);
  assert.equal(a.height, b.height);
  let sum = 0;
  const ch = a.channels;
  for (let i = 0; i < a.data.length; i += ch) {
    sum += Math.abs(a.data[i] - b.data[i]) + Math.abs(a.data[i + 1] - b.data[i + 1]) + Math.abs(a.data[i + 2] - b.data[i + 2]);
  }
  return sum / (3 * a.width * a.height);
}

/** The centroid of the pixels that differ from the background, as fractions of width and height. */
function foregroundCentroid(img, bg) {
  let sx = 0, sy = 0, k = 0;
  for (let y = 0; y < img.height; y += 2) {
    for (let x = 0; x < img.width; x += 2) {
      const i = img.channels * (y * img.width + x);
      const d = Math.abs(img.data[i] - bg[0]) + Math.abs(img.data[i + 1] - bg[1]) + Math.abs(img.data[i + 2] - bg[2]);
      if (d > 30) { sx += x; sy += y; ++k; }
    }
  }
  return { x: sx / k / img.width, y: sy / k / img.height, fraction: (4 * k) / (img.width * img.height) };
}

const median = (xs) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2;
};

describe('rmorph page: the whole workflow', { timeout: 600_000 }, () => {
  let server, browser, context, page, origin, dir;
  const requests = [];
  const pageErrors = [];
  let scanBytes;

  const state = () => page.evaluate(() => window.rmorphPage.state());
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());
  const frames = () => page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));

  /** Drops a file on the 3D view the way a browser does (a drop event carrying a DataTransfer). */
  async function drop(name, bytes) {
    await page.evaluate(({ name, b64 }) => {
      const bin = atob(b64);
      const u8 = new Uint8Array(bin.length);
      for (let i = 0; i < bin.length; ++i) u8[i] = bin.charCodeAt(i);
      const dt = new DataTransfer();
      dt.items.add(new File([u8], name));
      const target = document.querySelector('.viewer-area');
      target.dispatchEvent(new DragEvent('dragover', { dataTransfer: dt, bubbles: true, cancelable: true }));
      target.dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
    }, { name, b64: Buffer.from(bytes).toString('base64') });
  }

  async function waitForError(pattern) {
    await page.waitForFunction((src) => {
      const s = window.rmorphPage.state();
      return s.statusKind === 'error' && new RegExp(src).test(s.status);
    }, pattern.source, { timeout: 30_000 });
    await idle();
    return (await state()).status;
  }

  async function canvasShot(name) {
    await frames();
    const buf = await page.locator(`${T('viewport')} canvas`).screenshot({ path: path.join(artifactDir, name) });
    return decodePng(buf);
  }

  before(async () => {
    requireAssembledPage();
    assert.ok(fs.existsSync(cli), `${cli} is missing: build the native CLI or set RMORPH_CLI`);
    fs.mkdirSync(artifactDir, { recursive: true });
    dir = fs.mkdtempSync(path.join(os.tmpdir(), 'rmorph-page-test-'));
    execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '5', '--vertices', '20000:20000', '--missing', '0.3', '--source', 'ict']);
    scanBytes = fs.readFileSync(path.join(dir, 'scan_0000.ply'));
    server = await startServer();
    origin = new URL(server.url).origin;
    browser = await launchChromium();
    context = await browser.newContext({ acceptDownloads: true, viewport: { width: 1400, height: 860 } });
    context.on('request', (r) => requests.push(r.url()));
    page = await context.newPage();
    page.on('pageerror', (err) => pageErrors.push(err.message));
    await gotoReady(page, server.url);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
    if (dir) fs.rmSync(dir, { recursive: true, force: true });
  });

  it('drop a scan with holes: progress, cancel once, fit again', async () => {
    const g0 = (await state()).generation;
    await drop('scan_0000.ply', scanBytes);
    // The fit reports its steps; cancel while it runs.
    await page.waitForFunction(() => window.rmorphPage.state().progressLog.some((p) => p.phase === 'align' || p.phase === 'fit'),
      null, { timeout: 30_000 });
    assert.equal((await state()).phase, 'busy');
    assert.ok(await page.locator(T('progress')).isVisible(), 'the progress bar is shown');
    await page.click(T('cancel'));
    await page.waitForFunction(() => window.rmorphPage.state().phase === 'ready', null, { timeout: 60_000 });
    await idle();
    const c = await state();
    assert.equal(c.generation, g0 + 1, 'cancel started a new worker');
    assert.equal(c.exampleName, 'default_example.ply', 'after cancel the page is back at its start');

    await drop('scan_0000.ply', scanBytes);
    await page.waitForFunction(() => window.rmorphPage.state().exampleKind === 'fitted', null, { timeout: 120_000 });
    await idle();
    const s = await state();
    assert.equal(s.statusKind, 'info', s.status);
    assert.match(s.status, /^Ready.*scan_0000\.ply: fitted in/);
    const steps = s.progressLog.filter((p) => p.phase === 'fit' && /step \d+ of \d+/.test(p.message));
    assert.ok(steps.length >= 10, `${steps.length} fit steps reported`);
    for (let i = 1; i < s.progressLog.length; ++i) {
      assert.ok(s.progressLog[i].fraction >= s.progressLog[i - 1].fraction - 1e-12, 'progress never goes back');
    }
    assert.ok(s.fit.matchedFraction > 0.5, `matched ${s.fit.matchedFraction}`);
    assert.ok(s.observedVertices > 0.5 * s.vertices && s.observedVertices < s.vertices, 'holes: a part is missing');
    assert.deepEqual([...s.panels].sort(), ['approximation', 'completion', 'distance', 'example', 'mean', 'reconstruction'].sort());
    assert.ok(s.heatScaleMm > 0 && s.heatScaleMm < 20, `heat map scale ${s.heatScaleMm} mm`);
    assert.ok(s.observedRms * 1000 < 2, `observed RMS ${s.observedRms * 1000} mm`);
  });

  it('every view: drawn, centred, and different from the others; legend and key where they belong', async () => {
    const options = await page.$$eval(`${T('view-select')} option`, (os) => os.map((o) => o.value));
    assert.deepEqual(options, ['all', 'example', 'approximation', 'plain', 'reconstruction', 'completion', 'distance', 'mean', 'explore']);
    const shots = {};
    for (const view of options.filter((v) => v !== 'explore')) {
      await page.selectOption(T('view-select'), view);
      await idle();
      const img = await canvasShot(`view-${view}.png`);
      const bg = Array.from(img.data.subarray(0, 3));
      const stats = regionStats(img, { background: bg });
      assert.ok(stats.distinctColors > 50, `${view}: ${stats.distinctColors} colours`);
      if (view !== 'all') {
        const c = foregroundCentroid(img, bg);
        assert.ok(c.fraction > 0.08, `${view}: the face covers ${(100 * c.fraction).toFixed(1)} %`);
        assert.ok(Math.abs(c.x - 0.5) < 0.12 && Math.abs(c.y - 0.5) < 0.15, `${view}: centred at (${c.x.toFixed(2)}, ${c.y.toFixed(2)})`);
      }
      const legend = await page.locator(T('legend')).isVisible();
      assert.equal(legend, view === 'all' || view === 'distance', `${view}: legend shown ${legend}`);
      assert.equal(await page.locator(T('provenance')).isVisible(), view === 'all' || view === 'completion');
      shots[view] = img;
    }
    assert.match(await page.textContent(T('legend')), /Distance, mm.*0.*not observed/s);
    const names = Object.keys(shots);
    for (let i = 0; i < names.length; ++i) {
      for (let j = i + 1; j < names.length; ++j) {
        // The fit and the reconstruction at the model's σ² are two estimates of the same face (the fit's
        // data weight is that σ²): alike on purpose; they part as σ² moves (checked below).
        if (names[i] === 'approximation' && names[j] === 'reconstruction') continue;
        // So are the plain reconstruction (σ² = 0) and these two while σ² is the model's small estimate;
        // tests/web/teaching.test.mjs checks that plain and a large σ² part.
        const other = names[i] === 'plain' ? names[j] : names[j] === 'plain' ? names[i] : null;
        if (['approximation', 'reconstruction'].includes(other)) continue;
        const d = imageDifference(shots[names[i]], shots[names[j]]);
        assert.ok(d > 1, `views ${names[i]} and ${names[j]} differ by only ${d.toFixed(2)}`);
      }
    }
    await page.selectOption(T('view-select'), 'reconstruction');
    await page.locator(T('sigma2-slider')).fill(String((await state()).sliderMax));
    await idle();
    const far = await canvasShot('reconstruction-large-sigma2.png');
    const dFar = imageDifference(far, shots.approximation);
    assert.ok(dFar > 4 * imageDifference(shots.reconstruction, shots.approximation),
      `at σ² ×10⁴ the reconstruction parts from the fit (${dFar.toFixed(3)} vs ${imageDifference(shots.reconstruction, shots.approximation).toFixed(3)})`);
    await page.locator(T('sigma2-slider')).fill(String((await state()).sliderDefault));
    await idle();
    // Vertex colours off: the reconstruction turns to clay; the heat map keeps its colours.
    await page.selectOption(T('view-select'), 'reconstruction');
    const on = await canvasShot('colours-on.png');
    await page.uncheck(T('colours'));
    const off = await canvasShot('colours-off.png');
    assert.ok(imageDifference(on, off) > 1, 'colours off changes the picture');
    await page.selectOption(T('view-select'), 'distance');
    const heatOff = await canvasShot('heat-colours-off.png');
    assert.ok(imageDifference(heatOff, shots.distance) < 0.5, 'the heat map does not depend on the colour switch');
    await page.check(T('colours'));
    // Reset view after turning: back to the first picture.
    await page.selectOption(T('view-select'), 'reconstruction');
    const home = await canvasShot('home.png');
    const box = await page.locator(`${T('viewport')} canvas`).boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width / 2 + 150, box.y + box.height / 2, { steps: 5 });
    await page.mouse.up();
    const turned = await canvasShot('turned.png');
    assert.ok(imageDifference(home, turned) > 1, 'dragging turns the face');
    await page.click(T('reset-view'));
    const back = await canvasShot('reset.png');
    assert.ok(imageDifference(home, back) < 0.2, `reset view returns (${imageDifference(home, back).toFixed(3)})`);
    await page.selectOption(T('view-select'), 'all');
    await idle();
    await page.screenshot({ path: path.join(artifactDir, 'workflow-fitted.png') });
  });

  it('σ² slider: dragging updates the mesh and df while the button is down; the plots follow', async () => {
    const s0 = await state();
    assert.equal(s0.curves.df.length, s0.sliderMax + 1);
    assert.ok(Math.abs(s0.curves.df[0] - s0.shapeComponents) < 1e-9);
    for (let p = 1; p < s0.curves.df.length; ++p) assert.ok(s0.curves.df[p] < s0.curves.df[p - 1], 'df falls along the slider');
    for (let p = 1; p < s0.curves.rms.length; ++p) assert.ok(s0.curves.rms[p] >= s0.curves.rms[p - 1] - 1e-9, 'the observed error grows');
    const plotBefore = await page.locator(T('plot-df')).screenshot();

    await page.locator(T('sigma2-slider')).scrollIntoViewIfNeeded();
    const box = await page.locator(T('sigma2-slider')).boundingBox();
    const y = box.y + box.height / 2;
    const at = (f) => box.x + 8 + f * (box.width - 16);
    await page.mouse.move(at(s0.sliderPosition / s0.sliderMax), y);
    await page.mouse.down();
    const seen = [];
    for (let i = 1; i <= 8; ++i) {
      await page.mouse.move(at(s0.sliderPosition / s0.sliderMax + (0.45 * i) / 8), y);
      // Each move is shown from the worker (a request) or from the precomputed slider states.
      const shown = (s) => s.reconstructRequests + s.sliderStateMoves;
      await page.waitForFunction((n) => {
        const s = window.rmorphPage.state();
        return s.reconstructRequests + s.sliderStateMoves > n;
      }, shown(seen.at(-1) ?? s0));
      await idle();
      seen.push(await state());
    }
    const during = seen.at(-1);
    assert.ok(during.sliderPosition > s0.sliderPosition + 20, `the slider moved to ${during.sliderPosition}`);
    assert.ok(during.df < s0.df - 1, `df fell while dragging: ${s0.df} → ${during.df}`);
    assert.match(await page.textContent(T('df-value')), new RegExp(`df = ${during.df.toFixed(2)}`));
    const moved = Array.from(during.reconstructionPositions).reduce((m, v, i) => Math.max(m, Math.abs(v - s0.reconstructionPositions[i])), 0);
    assert.ok(moved > 1e-4, `the reconstruction moved by ${moved} m before the button was let go`);
    await page.mouse.up();
    await idle();
    const plotAfter = await page.locator(T('plot-df')).screenshot();
    assert.ok(!plotBefore.equals(plotAfter), 'the df plot marker moved');
    await page.locator(T('sigma2-slider')).fill(String(s0.sliderDefault));
    await idle();
  });

  it('explore: caricature, components, random face, morph; keyboard arrows on the sliders', async () => {
    const mean = await page.evaluate(() => window.rmorphPage.state());
    await page.locator(T('caricature-slider')).fill('1');
    await idle();
    const one = Array.from((await state()).explorePositions);
    // At factor 1 the explore face is the reconstruction itself.
    const rec = Array.from(mean.reconstructionPositions);
    assert.ok(one.reduce((m, v, i) => Math.max(m, Math.abs(v - rec[i])), 0) < 1e-6, 'caricature ×1 is the reconstruction');
    await page.locator(T('morph-slider')).fill('1'); // morph all the way to the mean face
    await idle();
    const meanFace = Array.from((await state()).explorePositions);
    await page.locator(T('morph-slider')).fill('0.5');
    await idle();
    const half = Array.from((await state()).explorePositions);
    // Eq. 1 through eq. 10: half-way is the average of the two faces.
    assert.ok(half.reduce((m, v, i) => Math.max(m, Math.abs(v - (one[i] + meanFace[i]) / 2)), 0) < 1e-6, 'morph ½ is the average');
    await page.locator(T('morph-slider')).fill('0');
    await page.locator(T('caricature-slider')).fill('2');
    await idle();
    const two = Array.from((await state()).explorePositions);
    assert.ok(two.reduce((m, v, i) => Math.max(m, Math.abs((v - meanFace[i]) - 2 * (one[i] - meanFace[i]))), 0) < 1e-6,
      'caricature ×2 doubles the difference from the mean');
    await page.locator(T('caricature-slider')).fill('-1');
    await idle();
    const anti = Array.from((await state()).explorePositions);
    assert.ok(anti.reduce((m, v, i) => Math.max(m, Math.abs((v - meanFace[i]) + (one[i] - meanFace[i]))), 0) < 1e-6, 'the anti-face');
    // Keyboard: arrows step the caricature slider by 0.05.
    await page.locator(T('caricature-slider')).focus();
    await page.keyboard.press('ArrowRight');
    await idle();
    assert.equal(await page.locator(T('caricature-slider')).inputValue(), '-0.95');
    assert.match(await page.textContent('#caricature-text'), /×-0\.95/);
    await page.locator(T('caricature-slider')).fill('1');
    // The first shape component moves the face.
    await page.locator(T('shape-component-0')).fill('2');
    await idle();
    const comp = Array.from((await state()).explorePositions);
    assert.ok(comp.some((v, i) => Math.abs(v - one[i]) > 1e-4), 'component 1 changes the shape');
    await page.locator(T('shape-component-0')).fill('0');
    await page.click(T('random-face'));
    await idle();
    const r1 = Array.from((await state()).explorePositions);
    await page.click(T('random-face'));
    await idle();
    const r2 = Array.from((await state()).explorePositions);
    assert.ok(r1.some((v, i) => Math.abs(v - r2[i]) > 1e-4), 'two random faces differ');
    assert.ok(r1.some((v, i) => Math.abs(v - one[i]) > 1e-4), 'a random face is not the reconstruction');
    // Morph to the fitted scan.
    await page.selectOption(T('morph-to'), 'fit');
    await page.locator(T('morph-slider')).fill('1');
    await idle();
    await page.selectOption(T('view-select'), 'explore');
    await idle();
    await page.screenshot({ path: path.join(artifactDir, 'workflow-explore.png') });
    const img = await canvasShot('view-explore.png');
    const bg = Array.from(img.data.subarray(0, 3));
    assert.ok(foregroundCentroid(img, bg).fraction > 0.08, 'the explore face is drawn');
    await page.locator(T('morph-slider')).fill('0');
    await page.click(T('use-current'));
    await page.selectOption(T('view-select'), 'all');
    await idle();
  });

  it('exports the faces and the model as valid GLB, and the exported face re-opens', async () => {
    const s = await state();
    const files = {};
    // In the model's frame as GLB (tests/web/export.test.mjs: the scan's frame, PLY, OBJ, Draco, coefficients).
    await page.selectOption(T('export-frame'), 'model');
    await page.selectOption(T('export-format'), 'glb');
    for (const [what, name] of [['reconstruction', 'rmorph-reconstruction.glb'], ['completion', 'rmorph-completion.glb'],
      ['explored', 'rmorph-face.glb'], ['model', 'default_model-model.glb']]) {
      await page.selectOption(T('export-what'), what);
      const [dl] = await Promise.all([page.waitForEvent('download'), page.click(T('export-go'))]);
      assert.equal(dl.suggestedFilename(), name);
      const file = path.join(artifactDir, name);
      await dl.saveAs(file);
      const bytes = new Uint8Array(fs.readFileSync(file));
      const report = await validator.validateBytes(bytes);
      assert.equal(report.issues.numErrors, 0, `${name}: ${JSON.stringify(report.issues.messages.filter((m) => m.severity === 0).slice(0, 3))}`);
      const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
      const gltf = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + view.getUint32(12, true))));
      assert.equal(gltf.accessors[gltf.meshes[0].primitives[0].attributes.POSITION].count, s.vertices, name);
      files[name] = bytes;
      await idle();
    }
    // The exported model is an rmorph model with the same size; the page opens it.
    const mj = new DataView(files['default_model-model.glb'].buffer);
    const model = JSON.parse(new TextDecoder().decode(files['default_model-model.glb'].subarray(20, 20 + mj.getUint32(12, true))));
    assert.equal(model.asset.extras.rmorph.vertices, s.vertices);
    assert.ok(model.meshes[0].primitives[0].targets.length >= s.shapeComponents, 'one morph target per component');

    // Re-open the exported face: a GLB in the model's topology becomes the example as it is.
    await page.locator(T('scan-input')).setInputFiles({ name: 'rmorph-face.glb', mimeType: 'model/gltf-binary', buffer: Buffer.from(files['rmorph-face.glb']) });
    await page.waitForFunction(() => window.rmorphPage.state().exampleName === 'rmorph-face.glb', null, { timeout: 60_000 });
    await idle();
    const r = await state();
    assert.equal(r.exampleKind, 'registered');
    assert.equal(r.observedVertices, r.vertices);
    assert.equal(r.statusKind, 'info', r.status);
    // The model opened by dropping it: the drop tells a model from a scan by its metadata.
    await drop('default_model-model.glb', files['default_model-model.glb']);
    await page.waitForFunction(() => window.rmorphPage.state().modelName === 'default_model-model.glb', null, { timeout: 60_000 });
    await idle();
    assert.equal((await state()).vertices, s.vertices);
  });

  it('a Draco scan fits; broken files and the size limit give messages in words', async () => {
    const draco = path.join(assets, 'example_draco.glb');
    assert.ok(fs.existsSync(draco), `${draco} is missing (the native build makes it)`);
    await drop('example_draco.glb', fs.readFileSync(draco));
    await page.waitForFunction(() => window.rmorphPage.state().exampleName === 'example_draco.glb' ||
      window.rmorphPage.state().statusKind === 'error', null, { timeout: 120_000 });
    await idle();
    const d = await state();
    assert.equal(d.statusKind, 'info', d.status);
    assert.ok(requests.some((u) => u.endsWith('/vendor/draco/draco_decoder.wasm')), 'the Draco decoder was loaded');

    await drop('broken.stl', Buffer.from('solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n'));
    const e1 = await waitForError(/broken\.stl/);
    assert.ok(e1.length > 'Error: broken.stl: '.length + 8, e1);
    await drop('noise.obj', Buffer.from('v 1 2 3\nf 1 2 9\n'));
    assert.match(await waitForError(/noise\.obj/), /noise\.obj/);
    await drop('empty.ply', Buffer.alloc(0));
    assert.match(await waitForError(/empty\.ply/), /empty\.ply/);
    assert.equal((await state()).phase, 'ready', 'the page keeps working');

    // The size limit (lowered through the query string so the test need not make a 256 MB file).
    await page.goto(`${server.url}?maxScanBytes=100000`);
    await page.evaluate(() => window.rmorphPage.ready);
    await idle();
    await drop('scan_0000.ply', scanBytes);
    assert.match(await waitForError(/scan_0000\.ply/), /larger than this page opens/);
  });

  it('keyboard: every control has a label; the review panel says why it is off; only own files requested', async () => {
    const unlabelled = await page.evaluate(() => Array.from(document.querySelectorAll('input, select, button'))
      .filter((el) => !el.hidden && el.type !== 'hidden')
      .filter((el) => !(el.labels?.length || el.getAttribute('aria-label') || (el.tagName === 'BUTTON' && el.textContent.trim())))
      .map((el) => el.id || el.outerHTML.slice(0, 60)));
    assert.deepEqual(unlabelled, []);
    // Tab reaches the σ² slider and arrows move it.
    const s0 = await state();
    await page.locator(T('sigma2-slider')).focus();
    await page.keyboard.press('ArrowLeft');
    await idle();
    assert.equal((await state()).sliderPosition, s0.sliderPosition - 1);
    const s = await state();
    assert.equal(s.reviewEnabled, false);
    assert.match(s.reviewNote, /does not carry the coefficients/);
    const foreign = requests.filter((u) => !u.startsWith(origin + '/') && !u.startsWith('blob:' + origin) && !u.startsWith('data:'));
    assert.deepEqual(foreign, []);
    assert.deepEqual(pageErrors, []);
  });
});
