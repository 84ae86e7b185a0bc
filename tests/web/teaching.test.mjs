// Browser test of the page's teaching tools (issue 20, items 1–3): brush a hole in the default
// example with noise added (its own points are the truth the brush hides), watch the hole error and its
// U-curve against σ², restore and reset; the plain (σ² = 0) panel beside the current σ² on demand; the
// colour σ² slider; the polymorph (eq. 1).
// Drives the controls by data-testid and a mouse drag on the canvas; reads window.rmorphPage.state().
// Writes a screenshot to build/web-test/brush.png.
//
//   bash tools/assemble-web.sh && node --test tests/web/teaching.test.mjs

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { artifactDir, gotoReady, launchChromium, requireAssembledPage, startServer, webRoot } from './helpers.mjs';

const T = (id) => `[data-testid="${id}"]`;
const MM_PER_M = 1000;
const NOISE_MM = 1.5;

/**
 * The page's default example (binary PLY in the model's topology: x y z float, red green blue valid
 * uchar) with Gaussian noise of NOISE_MM per coordinate on every vertex (a fixed seed): a scan noisier
 * than the model's σ² expects, so that plain PCA (σ² = 0) fits the noise and the hole shows it. Its own
 * noisy points are the truth the brush hides.
 */
function noisyDefaultExample() {
  const ply = fs.readFileSync(path.join(webRoot, 'default_example.ply'));
  const end = ply.indexOf('end_header\n') + 'end_header\n'.length;
  const header = ply.subarray(0, end).toString('latin1');
  assert.match(header, /format binary_little_endian 1\.0\n(comment [^\n]*\n)*element vertex \d+\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar valid\n/);
  const n = Number(header.match(/element vertex (\d+)/)[1]);
  const out = Buffer.from(ply);
  let state = 12345;
  const uniform = () => { state = (Math.imul(state, 1664525) + 1013904223) >>> 0; return (state + 0.5) / 2 ** 32; };
  const gaussian = () => Math.sqrt(-2 * Math.log(uniform())) * Math.cos(2 * Math.PI * uniform());
  for (let i = 0; i < n; ++i) {
    for (let c = 0; c < 3; ++c) {
      const at = end + 16 * i + 4 * c;
      out.writeFloatLE(out.readFloatLE(at) + (NOISE_MM / MM_PER_M) * gaussian(), at);
    }
  }
  return out;
}

describe('the brush and the U-curve', { timeout: 240_000 }, () => {
  let server, browser, page, origin;
  const requests = [];
  const errors = [];
  const state = () => page.evaluate(() => window.rmorphPage.state());
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());

  /** A drag of `dx` CSS pixels across the middle of the canvas (the scan panel fills it in view 'example'). */
  async function paint(dx = 60) {
    const box = await page.locator(T('canvas')).boundingBox();
    const x = box.x + box.width / 2, y = box.y + box.height * 0.45;
    await page.mouse.move(x - dx / 2, y);
    await page.mouse.down();
    await page.mouse.move(x + dx / 2, y, { steps: 6 });
    await page.mouse.up();
    await idle();
  }

  before(async () => {
    requireAssembledPage();
    server = await startServer();
    origin = new URL(server.url).origin;
    browser = await launchChromium();
    const context = await browser.newContext({ viewport: { width: 1400, height: 900 } });
    page = await context.newPage();
    page.on('request', (r) => requests.push(r.url()));
    page.on('pageerror', (e) => errors.push(e.message));
    page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
    await gotoReady(page, server.url);
    await idle();
    await page.locator(T('scan-input')).setInputFiles({ name: 'noisy_example.ply', mimeType: 'application/octet-stream',
                                                          buffer: noisyDefaultExample() });
    await page.waitForFunction(() => window.rmorphPage.state().exampleName === 'noisy_example.ply' ||
      window.rmorphPage.state().statusKind === 'error', null, { timeout: 60_000 });
    await idle();
    const s = await state();
    assert.equal(s.exampleName, 'noisy_example.ply');
    assert.equal(s.exampleKind, 'registered', 'a PLY in the model topology is taken as it is');
  });
  after(async () => {
    await browser?.close();
    await server?.stop();
  });

  it('brushing hides scan data; the hole error at the estimated σ² is no worse than plain and better than the mean face', async (t) => {
    const s0 = await state();
    assert.equal(s0.unit, 'm', 'the default model is in metres');
    assert.equal(s0.brushedVertices, 0);
    assert.equal(await page.locator(T('hole-error-value')).textContent(), 'no region brushed');
    assert.equal(await page.locator(T('brush-reset')).isDisabled(), true, 'nothing to reset yet');

    await page.locator(T('view-select')).selectOption('example');
    await page.locator(T('brush-radius')).fill('40');
    await page.locator(T('brush-toggle')).check();
    const turnsBefore = s0.frames;
    await paint(300); // a hole across most of the face: eq. 8 then rests on the rest, and σ² matters
    const s1 = await state();
    assert.ok(s1.brushStrokes >= 1, 'the drag reached the worker');
    assert.ok(s1.brushedVertices > 50, `a region was brushed (${s1.brushedVertices} vertices)`);
    assert.equal(s1.observedVertices, s0.observedVertices - s1.brushedVertices, 'brushed vertices are missing for eq. 8');
    assert.ok(s1.frames > turnsBefore, 'the view was redrawn');
    assert.equal(await page.locator(T('brush-reset')).isDisabled(), false);

    // The U-curve: one hole error per slider position, in the model unit.
    assert.equal(s1.holeCurve.length, s1.sliderMax + 1);
    assert.ok(s1.holeCurve.every((v) => Number.isFinite(v) && v >= 0));
    const est = s1.sliderDefault;
    assert.ok(Math.abs(s1.sigma2 / s1.sigma2Model - 1) < 1e-9, 'the slider is at the estimated σ²');
    const atEst = s1.holeCurve[est], plain = s1.holeCurve[0], last = s1.holeCurve[s1.sliderMax];
    assert.ok(atEst <= plain * (1 + 1e-9), `hole error at the estimated σ² (${atEst * MM_PER_M} mm) ≤ at σ² = 0 (${plain * MM_PER_M} mm)`);
    assert.ok(atEst < s1.holeOfMean, `… and < the mean face's (${s1.holeOfMean * MM_PER_M} mm)`);
    assert.ok(atEst < last, `… and < at σ² = 10⁴ × the estimate (${last * MM_PER_M} mm)`);
    assert.ok(Number.isInteger(s1.holeMinimum) && s1.holeCurve[s1.holeMinimum] <= atEst, 'the minimum is marked');
    t.diagnostic(`brushed ${s1.brushedVertices} of ${s0.observedVertices} observed vertices; hole error: σ² = 0 ` +
      `${(plain * MM_PER_M).toFixed(3)} mm, estimated σ² ${(atEst * MM_PER_M).toFixed(3)} mm, minimum ` +
      `${(s1.holeCurve[s1.holeMinimum] * MM_PER_M).toFixed(3)} mm at position ${s1.holeMinimum} (estimate at ${est}), ` +
      `σ² × 10⁴ ${(last * MM_PER_M).toFixed(3)} mm, mean face ${(s1.holeOfMean * MM_PER_M).toFixed(3)} mm`);
    await page.screenshot({ path: path.join(artifactDir, 'brush.png') });
    // The readout is the hole error of the reconstruction shown.
    assert.ok(Math.abs(s1.holeError - atEst) <= 1e-6 * atEst, `${s1.holeError} vs the curve's ${atEst}`);
    const text = await page.locator(T('hole-error-value')).textContent();
    assert.equal(text, `${(atEst * MM_PER_M).toFixed(3)} mm`);

    // The slider moves the readout along the curve (from the slider states, or the worker for big models).
    const slider = page.locator(T('sigma2-slider'));
    await slider.focus();
    await page.keyboard.press('Home');
    await idle();
    const s2 = await state();
    assert.equal(s2.sliderPosition, 0);
    assert.ok(Math.abs(s2.holeError - plain) <= 1e-6 * plain);
    assert.equal(await page.locator(T('hole-error-value')).textContent(), `${(plain * MM_PER_M).toFixed(3)} mm`);
  });

  it('restore paints scan data back; reset restores the whole scan', async () => {
    const s1 = await state();
    await page.locator(T('brush-mode')).selectOption('restore');
    await paint();
    const s2 = await state();
    assert.ok(s2.brushedVertices < s1.brushedVertices, `restored some (${s1.brushedVertices} → ${s2.brushedVertices})`);
    assert.equal(s2.observedVertices, s1.observedVertices + (s1.brushedVertices - s2.brushedVertices));

    await page.locator(T('brush-mode')).selectOption('remove');
    await paint(120);
    assert.ok((await state()).brushedVertices > 0);
    await page.locator(T('brush-reset')).click();
    await idle();
    const s3 = await state();
    assert.equal(s3.brushedVertices, 0);
    assert.equal(s3.holeCurve, null);
    assert.equal(s3.holeError, null);
    assert.equal(await page.locator(T('hole-error-value')).textContent(), 'no region brushed');
    await page.locator(T('brush-toggle')).uncheck();
  });

  it('compare-toggle shows the plain reconstruction (σ² = 0) beside the current σ²', async () => {
    await page.locator(T('view-select')).selectOption('all');
    await page.locator(T('sigma2-slider')).focus();
    await page.keyboard.press('End');
    await idle();
    assert.ok(!(await state()).panels.includes('plain'));
    await page.locator(T('compare-toggle')).check();
    await idle();
    const s = await state();
    assert.equal(s.comparing, true);
    assert.ok(s.shownPanels.includes('plain') && s.shownPanels.includes('reconstruction'), s.shownPanels.join(', '));
    const plainPositions = await page.evaluate(() => Array.from(window.rmorphPage.panelPositions('plain')));
    const current = Array.from(s.reconstructionPositions);
    assert.equal(plainPositions.length, current.length);
    const moved = plainPositions.reduce((m, v, i) => Math.max(m, Math.abs(v - current[i])), 0);
    assert.ok(moved > 1e-4, `plain and σ² = 10⁴ × the estimate differ (${moved} m)`);
    await page.locator(T('compare-toggle')).uncheck();
    assert.ok(!(await state()).panels.includes('plain'));
  });

  it('the colour σ² slider moves the reconstruction\'s colours: at 0 they follow the scan, at 10⁴ × the estimate the mean', async () => {
    const s0 = await state();
    assert.ok(s0.textureSliderPosition !== null, 'the default model has colour');
    const colourError = async () => {
      const [rec, scan] = await page.evaluate(() => [Array.from(window.rmorphPage.panelColors('reconstruction')),
        Array.from(window.rmorphPage.panelColors('example'))]);
      assert.equal(rec.length, scan.length);
      let sum = 0;
      for (let i = 0; i < rec.length; ++i) sum += (rec[i] - scan[i]) ** 2;
      return Math.sqrt(sum / rec.length);
    };
    const slider = page.locator(T('texture-sigma2-slider'));
    const at = async (key) => {
      await slider.focus();
      await page.keyboard.press(key);
      await slider.dispatchEvent('change');
      await idle();
      return { error: await colourError(), s: await state(), text: await page.locator(T('texture-sigma2-value')).textContent() };
    };
    const low = await at('Home'), high = await at('End');
    assert.equal(low.s.sigma2Texture, 0);
    assert.match(low.text, /σ²_c = 0/);
    assert.ok(Math.abs(high.s.sigma2Texture / (s0.sigma2Texture * 1e4) - 1) < 1e-9, 'the right end is 10⁴ × the estimate');
    assert.ok(low.error < high.error, `colours nearer the scan at σ²_c = 0 (${low.error.toFixed(4)}) than at 10⁴ × (${high.error.toFixed(4)})`);
    await slider.fill(String(s0.textureSliderPosition));
    await slider.dispatchEvent('change');
    await idle();
  });

  it('polymorph (eq. 1): weights over the reconstruction, the mean and pinned faces; their sum shown', async () => {
    await page.locator(T('view-select')).selectOption('all');
    await page.locator(T('sigma2-slider')).focus();
    await page.keyboard.press('Home'); // σ² = 0: the reconstruction furthest from the mean
    await idle();
    const s0 = await state();
    const rec = Array.from(s0.reconstructionPositions);
    const mean = await page.evaluate(() => Array.from(window.rmorphPage.panelPositions('mean')));
    const details = page.locator(T('polymorph'));
    await details.locator('summary').click();
    assert.deepEqual(s0.polymorph.map((w) => w.source), ['current', 'mean']);
    assert.match(await page.locator(T('polymorph-sum')).textContent(), /^Σ w = 1\.00$/);
    // ½ the reconstruction + ½ the mean: S = s̄ + C(α/2), so exactly the average of the two meshes.
    await page.locator(T('polymorph-weight-current')).fill('0.5');
    await page.locator(T('polymorph-weight-mean')).fill('0.5');
    await page.locator(T('polymorph-apply')).click();
    await idle();
    const s1 = await state();
    assert.equal(s1.exploreBase, 'polymorph');
    const blend = Array.from(s1.explorePositions);
    const d = blend.reduce((m, v, i) => Math.max(m, Math.abs(v - 0.5 * (rec[i] + mean[i]))), 0);
    assert.ok(d < 2e-6, `the blend is the average (max diff ${d} m)`);
    // Weights not summing to 1 are divided by their sum (and the sum says so); a sum of 0 is refused.
    await page.locator(T('polymorph-weight-current')).fill('1');
    await page.locator(T('polymorph-weight-mean')).fill('1');
    await idle();
    assert.match(await page.locator(T('polymorph-sum')).textContent(), /Σ w = 2\.00: each weight is divided by 2\.00/);
    const s2 = await state();
    const d2 = Array.from(s2.explorePositions).reduce((m, v, i) => Math.max(m, Math.abs(v - 0.5 * (rec[i] + mean[i]))), 0);
    assert.ok(d2 < 2e-6, `(1, 1) blends as (½, ½) (max diff ${d2} m)`);
    await page.locator(T('polymorph-weight-mean')).fill('-1');
    assert.match(await page.locator(T('polymorph-sum')).textContent(), /Σ w = 0\.00: no blend/);
    assert.equal(await page.locator(T('polymorph-apply')).isDisabled(), true);
    // A pinned face joins the choices: 2 × the pinned reconstruction − 1 × the mean = its caricature × 2.
    await page.locator(T('use-current')).click();
    await idle();
    await page.locator(T('pin-face')).click();
    await idle();
    assert.equal((await state()).pins, 1);
    await page.locator(T('polymorph-weight-current')).fill('0');
    await page.locator(T('polymorph-weight-mean')).fill('-1');
    await page.locator(T('polymorph-weight-pin-0')).fill('2');
    await page.locator(T('polymorph-apply')).click();
    await idle();
    const s3 = await state();
    const d3 = Array.from(s3.explorePositions).reduce((m, v, i) => Math.max(m, Math.abs(v - (2 * rec[i] - mean[i]))), 0);
    assert.ok(d3 < 4e-6, `2 · pinned − mean (max diff ${d3} m)`);
    await page.locator(T('use-current')).click();
    await idle();
  });

  it('nothing left the machine and nothing went wrong', () => {
    const outside = requests.filter((u) => !u.startsWith(origin) && !u.startsWith('data:') && !u.startsWith('blob:'));
    assert.deepEqual(outside, []);
    assert.deepEqual(errors, []);
  });
});
