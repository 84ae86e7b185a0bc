// The page's timing figures of issue 8 (performance.now in the page), reported, not asserted (machine
// noise; STYLE.md: no timing asserts in tests): page load to interactive; a σ² slider move to new vertex
// positions and to the drawn frame, median of 30 moves, at the default model's size and at 50,176
// vertices × 199 components (tests/web/big-model.mjs); fitting a 50,000-vertex generated scan.
//
//   bash tools/assemble-web.sh && node --test tests/web/perf.mjs   (not in tools/test.sh: about 5 minutes)
//
// Writes build/web-test/timings.json. The big model (240 MB) is made once into build/web-test/big/.

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { artifactDir, launchChromium, repoRoot, requireAssembledPage, startServer, webRoot } from './helpers.mjs';
import { makeBigModel } from './big-model.mjs';
import { linkedRoot, median, sliderTimings } from './perf-helpers.mjs';

const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');
const T = (id) => `[data-testid="${id}"]`;
describe('rmorph page timings', { timeout: 900_000 }, () => {
  let browser;
  const figures = { chromium: '/usr/bin/chromium --headless --disable-gpu (SwiftShader WebGL)', cpus: os.cpus().length };
  before(async () => {
    requireAssembledPage();
    fs.mkdirSync(artifactDir, { recursive: true });
    browser = await launchChromium();
  });
  after(async () => {
    await browser?.close();
    fs.writeFileSync(path.join(artifactDir, 'timings.json'), JSON.stringify(figures, null, 2) + '\n');
  });

  it('default model: load to interactive, σ² moves, fitting a 50,000-vertex scan', async (t) => {
    assert.ok(fs.existsSync(cli), `${cli} is missing: build the native CLI or set RMORPH_CLI`);
    const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'rmorph-perf-'));
    execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '21', '--vertices', '50000:50000', '--source', 'ict']);
    const scan = fs.readFileSync(path.join(dir, 'scan_0000.ply'));
    const server = await startServer();
    try {
      const context = await browser.newContext({ viewport: { width: 1400, height: 860 } });
      const page = await context.newPage();
      const loads = [], drawn = [];
      for (let i = 0; i < 3; ++i) {
        await page.goto(server.url);
        await page.evaluate(() => window.rmorphPage.ready);
        loads.push(await page.evaluate(() => window.rmorphPage.state().timings.readyAt));
        await page.waitForFunction(() => window.rmorphPage.state().timings.firstFrameAt !== null, null, { timeout: 60_000 });
        drawn.push(await page.evaluate(() => window.rmorphPage.state().timings.firstFrameAt));
      }
      await page.evaluate(() => window.rmorphPage.whenIdle());
      const s = await page.evaluate(() => window.rmorphPage.state());
      figures.default = { vertices: s.vertices, components: s.shapeComponents, loadToInteractiveMs: median(loads), loads,
                          loadToFirstFrameMs: median(drawn), drawn, ...(await sliderTimings(page)) };
      // Fitting: the page's own measure (request → done, reading and alignment included), three runs.
      const fits = [];
      for (let i = 0; i < 3; ++i) {
        await page.locator(T('scan-input')).setInputFiles({ name: `scan50k-${i}.ply`, mimeType: 'application/octet-stream', buffer: scan });
        await page.waitForFunction((n) => window.rmorphPage.state().exampleName === n || window.rmorphPage.state().statusKind === 'error',
          `scan50k-${i}.ply`, { timeout: 120_000 });
        await page.evaluate(() => window.rmorphPage.whenIdle());
        const f = await page.evaluate(() => window.rmorphPage.state());
        assert.equal(f.statusKind, 'info', f.status);
        assert.equal(f.exampleKind, 'fitted');
        fits.push(f.fit.ms);
      }
      figures.fit50k = { scanVertices: 50000, fitMs: median(fits), runs: fits };
      figures.fitted = await sliderTimings(page);
      t.diagnostic(JSON.stringify({ default: figures.default, fit50k: figures.fit50k }));
      await context.close();
    } finally {
      await server.stop();
      fs.rmSync(dir, { recursive: true, force: true });
    }
  });

  it('50,176 vertices × 199 components: σ² moves', async (t) => {
    const big = makeBigModel(path.join(artifactDir, 'big'));
    const root = linkedRoot(path.join(artifactDir, 'big-root'), [big.model, big.example]);
    const server = await startServer(root);
    try {
      const context = await browser.newContext({ viewport: { width: 1400, height: 860 } });
      const page = await context.newPage();
      await page.goto(`${server.url}?model=big_model.glb&example=big_example.ply`);
      await page.evaluate(() => window.rmorphPage.ready);
      await page.evaluate(() => window.rmorphPage.whenIdle());
      const s = await page.evaluate(() => window.rmorphPage.state());
      assert.equal(s.vertices, 224 * 224);
      assert.equal(s.shapeComponents, 199);
      figures.big = { vertices: s.vertices, components: s.shapeComponents, loadToInteractiveMs: s.timings.readyAt,
                      ...(await sliderTimings(page)) };
      await page.selectOption(T('view-select'), 'reconstruction');
      await page.evaluate(() => window.rmorphPage.whenIdle());
      figures.bigSingleView = await sliderTimings(page);
      await page.screenshot({ path: path.join(artifactDir, 'big-model.png') });
      t.diagnostic(JSON.stringify({ big: figures.big, bigSingleView: figures.bigSingleView }));
      await context.close();
    } finally {
      await server.stop();
    }
  });
});
