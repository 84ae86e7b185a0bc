// Helpers of the page timing programs (tests/web/perf.mjs, tests/web/perf-model-file.mjs): medians, a
// served folder of hard links, and the σ² slider's own timing samples.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { webRoot } from './helpers.mjs';

const T = (id) => `[data-testid="${id}"]`;
export const MOVES = 30;

export const median = (xs) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2;
};

/** A folder of hard links to the assembled page plus `extra` files (serve.mjs refuses symlinks out of its root). */
export function linkedRoot(dir, extra) {
  fs.rmSync(dir, { recursive: true, force: true });
  const walk = (from, to) => {
    fs.mkdirSync(to, { recursive: true });
    for (const e of fs.readdirSync(from, { withFileTypes: true })) {
      if (e.isDirectory()) walk(path.join(from, e.name), path.join(to, e.name));
      else fs.linkSync(path.join(from, e.name), path.join(to, e.name));
    }
  };
  walk(webRoot, dir);
  for (const f of extra) fs.linkSync(f, path.join(dir, path.basename(f)));
  return dir;
}

/** 30 σ² moves by the arrow keys (alternating, one at a time): the page's own timing samples. */
export async function sliderTimings(page) {
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());
  const start = await page.evaluate(() => window.rmorphPage.state());
  const before = start.timings;
  await page.locator(T('sigma2-slider')).focus();
  for (let i = 0; i < MOVES; ++i) {
    await page.keyboard.press(i % 2 ? 'ArrowLeft' : 'ArrowRight');
    await idle();
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  }
  const after = await page.evaluate(() => window.rmorphPage.state());
  const t = after.timings;
  const positions = t.sliderToPositions.slice(before.sliderToPositions.length);
  const frame = t.sliderToFrame.slice(before.sliderToFrame.length);
  const worker = t.sliderWorkerMs.slice(before.sliderWorkerMs.length);
  const queue = t.sliderQueueMs.slice(before.sliderQueueMs.length);
  const back = t.sliderReturnMs.slice(before.sliderReturnMs.length);
  assert.equal(positions.length, MOVES, 'one timing per move');
  assert.equal(frame.length, MOVES, 'one frame timing per move');
  return { toPositionsMs: median(positions), workerMs: median(worker), toWorkerMs: median(queue), backMs: median(back),
           toFrameMs: median(frame),
           maxToFrameMs: Math.max(...frame), samples: MOVES,
           // moves shown from the page's precomputed slider states (small models; no worker figures then)
           fromStates: after.sliderStateMoves - start.sliderStateMoves };
}

