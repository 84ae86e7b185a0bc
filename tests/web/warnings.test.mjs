// A poor fit says so in the page (issue 17: "never a silent bad result"), in headless Debian Chromium on
// the assembled page (build/web): a generated face of the default model's class (ICT) cut to its top
// 35 % (forehead and eyes) fits badly (it is placed at several times its size) and the status line shows
// the fit's warnings, marked as a warning; a box is refused with the core's "does not look like a face"
// error; a whole face fits without a warning.
//
//   bash tools/assemble-web.sh && node --test tests/web/warnings.test.mjs
//
// Needs the native CLI (RMORPH_CLI, default build/native-release/tools/rmorph).

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { gotoReady, launchChromium, repoRoot, requireAssembledPage, startServer } from './helpers.mjs';
import { boxObj, topPart } from '../wasm/shapes.mjs';

const T = (id) => `[data-testid="${id}"]`;
const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');

describe('the page says when a fit is poor', () => {
  let server, browser, page, dir;
  const files = {};
  const state = () => page.evaluate(() => window.rmorphPage.state());
  const open = async (name) => {
    const t0 = await page.evaluate(() => performance.now());
    await page.locator(T('scan-input')).setInputFiles({ name, mimeType: 'application/octet-stream', buffer: files[name] });
    await page.waitForFunction((t) => {
      const s = window.rmorphPage.state();
      return s.phase === 'ready' && s.progressLog.length > 0 && s.progressLog[0].at > t;
    }, t0, { timeout: 180_000 });
    await page.evaluate(() => window.rmorphPage.whenIdle());
    return state();
  };

  before(async () => {
    requireAssembledPage();
    assert.ok(fs.existsSync(cli), `${cli} is missing: build the native CLI or set RMORPH_CLI`);
    dir = fs.mkdtempSync(path.join(os.tmpdir(), 'rmorph-warnings-test-'));
    execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '11', '--vertices', '8000:8000', '--missing', '0.2',
                       '--rotate', '5', '--source', 'ict']);
    execFileSync(cli, ['convert', path.join(dir, 'scan_0000.ply'), path.join(dir, 'face.obj')]);
    const face = fs.readFileSync(path.join(dir, 'face.obj'), 'utf8');
    files['face.obj'] = Buffer.from(face);
    files['forehead.obj'] = Buffer.from(topPart(face, 0.35));
    files['box.obj'] = Buffer.from(boxObj());
    server = await startServer();
    browser = await launchChromium();
    page = await (await browser.newContext({ viewport: { width: 1200, height: 800 } })).newPage();
    await gotoReady(page, server.url);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
    if (dir) fs.rmSync(dir, { recursive: true, force: true });
  });

  it('a whole face: fitted, no warning', async () => {
    const s = await open('face.obj');
    assert.equal(s.exampleKind, 'fitted', s.status);
    assert.deepEqual(s.fitWarnings, []);
    assert.equal(s.statusKind, 'info', s.status);
    assert.doesNotMatch(s.status, /Warning/);
  });

  it('the top of a face only: fitted, and the status line shows the warnings, marked', async () => {
    const s = await open('forehead.obj');
    assert.equal(s.exampleKind, 'fitted', s.status);
    assert.ok(s.fitWarnings.length > 0, `no warning for a poor fit: ${s.status}`);
    assert.equal(s.statusKind, 'warning', s.status);
    assert.match(s.status, /Warning: (little overlap|large residual|the alignment's scale|the fitted scale)/);
    assert.equal(await page.locator(`${T('status')}.warning`).count(), 1, 'the status line is styled as a warning');
  });

  it('a box: refused, "does not look like a face"', async () => {
    const s = await open('box.obj');
    assert.equal(s.statusKind, 'error', s.status);
    assert.match(s.status, /box\.obj.*does not look like a face|does not look like a face/);
  });
});
