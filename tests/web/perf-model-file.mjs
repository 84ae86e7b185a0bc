// The page's timing figures of issue 19 (performance.now in the page), reported, not asserted: load to
// interactive and σ² slider moves for big models stored with float32 and with compact targets
// (io::TargetStorage): 50,176 vertices × 199 shape + 199 colour components, and a BFM-2019-sized model
// (58,203 vertices × 199 shape + 199 colour + 100 expression), synthetic smooth content made by
// tools/bench/bench_model_file.cpp with a partial example each.
//
//   bash tools/assemble-web.sh && node --test tests/web/perf-model-file.mjs   (not in tools/test.sh)
//
// Makes the models once into build/web-test/models (about 800 MB; RMORPH_BENCH_MODEL_FILE names the
// benchmark binary) and writes build/web-test/timings-model-file.json.

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { artifactDir, launchChromium, repoRoot, requireAssembledPage, startServer } from './helpers.mjs';
import { linkedRoot, median, sliderTimings } from './perf-helpers.mjs';

const bench = process.env.RMORPH_BENCH_MODEL_FILE ??
  path.join(repoRoot, 'build', 'native-release', 'tools', 'bench', 'rmorph_bench_model_file');
const modelDir = path.join(artifactDir, 'models');
const LOADS = 3;

describe('big models in the page: float32 and compact targets', { timeout: 1_800_000 }, () => {
  let browser;
  const figures = { chromium: '/usr/bin/chromium --headless --disable-gpu (SwiftShader WebGL)', cpus: os.cpus().length };
  before(async () => {
    requireAssembledPage();
    fs.mkdirSync(modelDir, { recursive: true });
    if (!fs.existsSync(path.join(modelDir, 'model_bfm2019_compact.glb'))) {
      assert.ok(fs.existsSync(bench), `${bench} is missing: build native-release`);
      execFileSync(bench, ['both', modelDir, '5'], { stdio: 'inherit' });
    }
    browser = await launchChromium();
  });
  after(async () => {
    await browser?.close();
    fs.writeFileSync(path.join(artifactDir, 'timings-model-file.json'), JSON.stringify(figures, null, 2) + '\n');
  });

  for (const size of ['50k', 'bfm2019']) {
    for (const storage of ['float32', 'compact']) {
      it(`${size}, ${storage}: load to interactive and σ² moves`, async (t) => {
        const model = path.join(modelDir, `model_${size}_${storage}.glb`);
        const example = path.join(modelDir, `example_${size}.ply`);
        const root = linkedRoot(path.join(artifactDir, `root-${size}-${storage}`), [model, example]);
        const server = await startServer(root);
        try {
          const context = await browser.newContext({ viewport: { width: 1400, height: 860 } });
          const page = await context.newPage();
          const loads = [], drawn = [];
          for (let i = 0; i < LOADS; ++i) {
            await page.goto(`${server.url}?model=${path.basename(model)}&example=${path.basename(example)}`);
            await page.evaluate(() => window.rmorphPage.ready);
            loads.push(await page.evaluate(() => window.rmorphPage.state().timings.readyAt));
            await page.waitForFunction(() => window.rmorphPage.state().timings.firstFrameAt !== null, null, { timeout: 60_000 });
            drawn.push(await page.evaluate(() => window.rmorphPage.state().timings.firstFrameAt));
          }
          await page.evaluate(() => window.rmorphPage.whenIdle());
          const s = await page.evaluate(() => window.rmorphPage.state());
          assert.equal(s.statusKind, 'info', s.status);
          assert.ok(s.observedVertices > 0 && s.observedVertices < s.vertices, 'the partial example is set');
          figures[`${size}_${storage}`] = { bytes: fs.statSync(model).size, vertices: s.vertices, components: s.shapeComponents,
                                            loadToInteractiveMs: median(loads), loads,
                                            loadToFirstFrameMs: median(drawn), drawn, ...(await sliderTimings(page)) };
          t.diagnostic(JSON.stringify(figures[`${size}_${storage}`]));
          await context.close();
        } finally {
          await server.stop();
          fs.rmSync(root, { recursive: true, force: true });
        }
      });
    }
  }
});
