// Browser test of a statismo .h5 model in the page (issue 19): the default model exported by the native
// `rmorph export` (build/native-release/assets/default_model.h5) opened through the model input, read by
// h5wasm in the worker and converted by the core; then a generated scan fitted with it, the σ² slider
// moved and the reconstruction exported. A broken .h5 is one error naming the file, and the page keeps
// the model it had.
//
//   bash tools/assemble-web.sh && node --test tests/web/statismo.test.mjs

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import validator from 'gltf-validator';
import { artifactDir, launchChromium, repoRoot, requireAssembledPage, startServer, gotoReady } from './helpers.mjs';

const T = (id) => `[data-testid="${id}"]`;
const assets = path.join(repoRoot, 'build', 'native-release', 'assets');
const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');

describe('a statismo .h5 model in the page', { timeout: 240_000 }, () => {
  let server, browser, page, dir;
  const requests = [];
  const pageErrors = [];
  const state = () => page.evaluate(() => window.rmorphPage.state());
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());

  before(async () => {
    requireAssembledPage();
    assert.ok(fs.existsSync(path.join(assets, 'default_model.h5')), 'build/native-release/assets/default_model.h5 is missing');
    assert.ok(fs.existsSync(cli), `${cli} is missing: build the native CLI or set RMORPH_CLI`);
    fs.mkdirSync(artifactDir, { recursive: true });
    dir = fs.mkdtempSync(path.join(os.tmpdir(), 'rmorph-h5-test-'));
    execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '9', '--vertices', '15000:15000', '--missing', '0.3', '--source', 'ict']);
    server = await startServer();
    browser = await launchChromium();
    const context = await browser.newContext({ acceptDownloads: true, viewport: { width: 1280, height: 720 } });
    context.on('request', (r) => requests.push(r.url()));
    page = await context.newPage();
    page.on('pageerror', (err) => pageErrors.push(err.message));
    page.on('console', (msg) => { if (msg.type() === 'error') pageErrors.push(`console: ${msg.text()}`); });
    await gotoReady(page, server.url);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
    if (dir) fs.rmSync(dir, { recursive: true, force: true });
  });

  /** Fits the generated scan with the current model; the page's fit state. */
  async function fitScan(name) {
    const scan = fs.readFileSync(path.join(dir, 'scan_0000.ply'));
    await page.locator(T('scan-input')).setInputFiles({ name, mimeType: 'application/octet-stream', buffer: scan });
    await page.waitForFunction((n) => window.rmorphPage.state().exampleName === n && window.rmorphPage.state().exampleKind === 'fitted',
      name, { timeout: 120_000 });
    await idle();
    const f = await state();
    assert.equal(f.statusKind, 'info', f.status);
    return f;
  }

  it('opens the .h5, fits a scan with it as with the GLB, moves σ² and exports', async () => {
    // The same scan fitted with the default model's GLB first, for comparison.
    const glbFit = await fitScan('scan-glb.ply');
    await page.locator(T('scan-input')).setInputFiles(path.join(assets, 'default_example.ply'));
    await page.waitForFunction(() => window.rmorphPage.state().exampleName === 'default_example.ply');
    await idle();
    const s0 = await state();
    assert.ok(!requests.some((u) => u.includes('vendor/h5wasm')), 'h5wasm is loaded only for an .h5');
    await page.locator(T('model-input')).setInputFiles(path.join(assets, 'default_model.h5'));
    await page.waitForFunction(() => window.rmorphPage.state().modelName === 'default_model.h5', null, { timeout: 60_000 });
    await idle();
    const s1 = await state();
    assert.equal(s1.statusKind, 'info', s1.status);
    assert.equal(s1.vertices, s0.vertices);
    assert.equal(s1.shapeComponents, s0.shapeComponents);
    assert.ok(Math.abs(s1.sigma2Model - s0.sigma2Model) <= 1e-6 * s0.sigma2Model, `σ² ${s1.sigma2Model} vs ${s0.sigma2Model}`);
    assert.ok(requests.some((u) => u.endsWith('vendor/h5wasm/hdf5_util.js')), 'h5wasm was loaded');
    // The example stays (same topology) and is reconstructed as with the GLB model.
    assert.equal(s1.exampleName, s0.exampleName);
    let worst = 0;
    for (let i = 0; i < s0.reconstructionPositions.length; ++i) {
      worst = Math.max(worst, Math.abs(s1.reconstructionPositions[i] - s0.reconstructionPositions[i]));
    }
    assert.ok(worst < 1e-5, `the reconstruction moved by ${worst} m`);

    // Fit the generated scan with holes (its own tessellation) with the imported model: the same fit as
    // with the GLB (the same model to float32 precision, the same seed).
    const f = await fitScan('scan-h5.ply');
    assert.ok(Math.abs(f.fit.matchedFraction - glbFit.fit.matchedFraction) < 1e-3,
      `matched ${f.fit.matchedFraction} with the .h5, ${glbFit.fit.matchedFraction} with the GLB`);
    // the eq. 8 reconstruction at the same σ², its RMS on the matched part
    assert.ok(Math.abs(f.observedRms - glbFit.observedRms) <= 1e-3 * glbFit.observedRms,
      `observed RMS ${f.observedRms} with the .h5, ${glbFit.observedRms} with the GLB`);

    // The σ² slider.
    const slider = page.locator(T('sigma2-slider'));
    await slider.focus();
    await page.keyboard.press('ArrowRight');
    await idle();
    const g = await state();
    assert.ok(g.df < f.df, `df ${g.df} after ${f.df}`);
    assert.ok(Array.from(g.reconstructionPositions).some((v, i) => v !== f.reconstructionPositions[i]), 'the reconstruction moved');

    // Export.
    await page.selectOption(T('export-what'), 'reconstruction');
    const [download] = await Promise.all([page.waitForEvent('download'), page.click(T('export-go'))]);
    const file = path.join(artifactDir, 'rmorph-h5-reconstruction.glb');
    await download.saveAs(file);
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)));
    assert.equal(report.issues.numErrors, 0);
  });

  it('a broken .h5 is one error naming the file; the model stays', async () => {
    const bad = path.join(repoRoot, 'tests', 'data', 'statismo', 'bad_nan_mean.h5');
    await page.locator(T('model-input')).setInputFiles(bad);
    await page.waitForFunction(() => window.rmorphPage.state().statusKind === 'error', null, { timeout: 30_000 });
    await idle();
    const s = await state();
    assert.match(s.status, /bad_nan_mean\.h5: shape\/model\/mean\[7\] is not finite/);
    assert.equal(s.modelName, 'default_model.h5');
    assert.equal(s.phase, 'ready');
  });

  it('logged no page errors', () => {
    assert.deepEqual(pageErrors, []);
  });
});
