// Browser test of the review panel (issue 8 item 7, the paper's supervisor). The test adds the object the
// page reads — asset.extras.rmorph.training = { names, alpha: [[k_s]], beta: [[k_t]] }, what
// `rmorph train` writes — to the default model's JSON chunk, opens that model, shows a caricature and an
// anti-face, rejects one example and saves the list `rmorph train --accept` reads (one scan file name per
// line). It also checks that the default model leaves the panel disabled with a sentence saying why, and
// that cancelling a fit keeps the model the user opened.

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { artifactDir, launchChromium, repoRoot, requireAssembledPage, startServer, webRoot, gotoReady } from './helpers.mjs';

const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');

const T = (id) => `[data-testid="${id}"]`;

/** The GLB with its JSON chunk replaced by `edit(json)` (padded with spaces to 4 bytes). */
function editGlbJson(glb, edit) {
  const view = new DataView(glb.buffer, glb.byteOffset, glb.byteLength);
  const jsonLength = view.getUint32(12, true);
  const json = JSON.parse(Buffer.from(glb.subarray(20, 20 + jsonLength)).toString('utf8').trimEnd());
  edit(json);
  let text = Buffer.from(JSON.stringify(json), 'utf8');
  if (text.length % 4) text = Buffer.concat([text, Buffer.alloc(4 - (text.length % 4), 0x20)]);
  const rest = glb.subarray(20 + jsonLength);
  const header = Buffer.alloc(20);
  header.writeUInt32LE(0x46546c67, 0);
  header.writeUInt32LE(2, 4);
  header.writeUInt32LE(20 + text.length + rest.length, 8);
  header.writeUInt32LE(text.length, 12);
  header.writeUInt32LE(0x4e4f534a, 16);
  return Buffer.concat([header, text, rest]);
}

describe('rmorph page: review panel', { timeout: 180_000 }, () => {
  let server, browser, page;
  const state = () => page.evaluate(() => window.rmorphPage.state());
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());

  before(async () => {
    requireAssembledPage();
    server = await startServer();
    browser = await launchChromium();
    const context = await browser.newContext({ acceptDownloads: true, viewport: { width: 1400, height: 860 } });
    page = await context.newPage();
    await gotoReady(page, server.url);
  });
  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  it('is disabled with a reason for a model without training coefficients', async () => {
    const s = await state();
    assert.equal(s.reviewEnabled, false);
    assert.match(s.reviewNote, /does not carry the coefficients/);
    assert.equal(await page.locator(T('review-save')).isDisabled(), true);
  });

  it('shows caricature and anti-face of each example and saves the accepted list', async () => {
    const s = await state();
    const ks = s.shapeComponents;
    const kt = await page.evaluate(() => Number(/(\d+) texture/.exec(document.querySelector('[data-testid="model-summary"]').textContent)[1]));
    const names = ['scan_a.ply', 'scan_b.ply', 'scan_c.ply'];
    const alpha = names.map((_, e) => Array.from({ length: ks }, (_, j) => (j === e ? 1.5 : 0)));
    const beta = names.map(() => new Array(kt).fill(0));
    const glb = editGlbJson(fs.readFileSync(path.join(webRoot, 'default_model.glb')), (json) => {
      json.asset.extras.rmorph.training = { names, alpha, beta };
    });
    await page.locator(T('model-input')).setInputFiles({ name: 'reviewed.glb', mimeType: 'model/gltf-binary', buffer: glb });
    await page.waitForFunction(() => window.rmorphPage.state().modelName === 'reviewed.glb' || window.rmorphPage.state().statusKind === 'error');
    await idle();
    const r = await state();
    assert.equal(r.statusKind, 'info', r.status);
    assert.equal(r.reviewEnabled, true);
    assert.equal(await page.locator('#review-list .review-row').count(), 3);
    // The grid: every example's caricature and anti-face drawn as a thumbnail; each shows a face (not only
    // background), and example 0's two differ (its α₀ is 1.5 along component 1).
    assert.equal(r.reviewThumbnails, 6);
    const thumbs = await page.evaluate(() => Array.from(document.querySelectorAll('#review-list canvas'), (c) => {
      const { data } = c.getContext('2d').getImageData(0, 0, c.width, c.height);
      const bg = [data[0], data[1], data[2]]; // a corner is background
      let face = 0;
      for (let i = 0; i < data.length; i += 4) {
        if (Math.abs(data[i] - bg[0]) + Math.abs(data[i + 1] - bg[1]) + Math.abs(data[i + 2] - bg[2]) > 30) face += 1;
      }
      return { face: face / (c.width * c.height), pixels: Array.from(data) };
    }));
    assert.equal(thumbs.length, 6);
    for (const [i, t] of thumbs.entries()) assert.ok(t.face > 0.1 && t.face < 0.9, `thumbnail ${i} shows a face (${t.face.toFixed(3)} of it)`);
    const diff = thumbs[0].pixels.reduce((n, v, i) => n + (Math.abs(v - thumbs[1].pixels[i]) > 24 ? 1 : 0), 0) / thumbs[0].pixels.length;
    assert.ok(diff > 0.01, `example 0's caricature and anti-face thumbnails differ (${diff.toFixed(4)})`);
    await page.locator(T('review')).screenshot({ path: path.join(artifactDir, 'review-grid.png') });
    // Colours off: the thumbnails are drawn again in clay (they change), and back on.
    const firstPixels = () => page.evaluate(() => {
      const c = document.querySelector('#review-list canvas');
      return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data);
    });
    await page.locator(T('colours')).uncheck();
    await idle();
    assert.equal((await state()).reviewThumbnails, 6, 'redrawn after the colour switch');
    const clay = await firstPixels();
    // A channel off by more than 8 levels: the default model's skin tone is close to the clay colour (with
    // 24 levels 0.7 % of the channels differed).
    const changed = clay.reduce((n, v, i) => n + (Math.abs(v - thumbs[0].pixels[i]) > 8 ? 1 : 0), 0) / clay.length;
    assert.ok(changed > 0.01, `the clay thumbnail differs from the coloured one (${changed.toFixed(4)})`);
    await page.locator(T('colours')).check();
    await idle();

    // The caricature (×2) of example 0 minus its anti-face (×−1) is 3·α₀ along component 1: compare with
    // the explore panel's own caricature slider at the same coefficients through the mean.
    await page.locator('#review-list .review-row').nth(0).getByRole('button', { name: 'caricature' }).click();
    await page.waitForFunction(() => /scan_a\.ply: caricature/.test(window.rmorphPage.state().status));
    const car = Array.from((await state()).explorePositions);
    await page.locator('#review-list .review-row').nth(0).getByRole('button', { name: 'anti-face' }).click();
    await page.waitForFunction(() => /scan_a\.ply: anti-face/.test(window.rmorphPage.state().status));
    const anti = Array.from((await state()).explorePositions);
    assert.equal(car.length, 3 * s.vertices);
    // Eq. 10 is linear: (car − mean) = −2 (anti − mean), so car + 2·anti = 3·mean.
    await page.locator(T('morph-to')).selectOption('mean');
    await page.locator(T('morph-slider')).fill('1');
    await idle();
    const mean = Array.from((await state()).explorePositions);
    const err = car.reduce((m, v, i) => Math.max(m, Math.abs(v + 2 * anti[i] - 3 * mean[i])), 0);
    assert.ok(err < 1e-5, `caricature and anti-face are ×2 and ×−1 of one face (${err})`);
    assert.ok(car.some((v, i) => Math.abs(v - anti[i]) > 1e-4), 'caricature and anti-face differ');

    await page.locator('#review-b, #review-1').first().uncheck();
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click(T('review-save'))]);
    assert.equal(dl.suggestedFilename(), 'accepted.txt');
    const file = path.join(artifactDir, 'accepted.txt');
    fs.mkdirSync(artifactDir, { recursive: true });
    await dl.saveAs(file);
    assert.equal(fs.readFileSync(file, 'utf8'), 'scan_a.ply\nscan_c.ply\n');
  });

  it('cancelling a fit keeps the model the user opened', async () => {
    assert.ok(fs.existsSync(cli), `${cli} is missing: build the native CLI or set RMORPH_CLI`);
    const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'rmorph-review-test-'));
    try {
      execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '9', '--vertices', '20000:20000', '--missing', '0.3', '--source', 'ict']);
      const scan = fs.readFileSync(path.join(dir, 'scan_0000.ply'));
      const g0 = (await state()).generation;
      await page.locator(T('scan-input')).setInputFiles({ name: 'scan_0000.ply', mimeType: 'application/octet-stream', buffer: scan });
      await page.waitForFunction(() => window.rmorphPage.state().progressLog.some((p) => p.phase === 'align' || p.phase === 'fit'),
        null, { timeout: 30_000 });
      await page.click(T('cancel'));
      // The respawned worker starts on the default model, then the page reopens the user's file.
      await page.waitForFunction(() => window.rmorphPage.state().modelName === 'reviewed.glb' &&
        window.rmorphPage.state().phase === 'ready', null, { timeout: 60_000 });
      await idle();
      const c = await state();
      assert.equal(c.generation, g0 + 1, 'cancel started a new worker');
      assert.equal(c.statusKind, 'info', c.status);
      assert.equal(c.reviewEnabled, true, 'the reopened model still carries its training examples');
      assert.equal(await page.locator('#review-list .review-row').count(), 3);
    } finally {
      fs.rmSync(dir, { recursive: true, force: true });
    }
  });
});
