// Browser test of the page's export choices (issue 20, item 4): what (reconstruction, completion,
// explored, model), in which frame (a fitted scan's, or the model's), as GLB, PLY or OBJ, Draco on demand,
// and the coefficients as the JSON `rmorph export --coefficients` reads, which rebuilds the page's face.
// A generated scan (rmorph synth: mm, own tessellation, turned) is fitted in the page first.
//
//   bash tools/assemble-web.sh && node --test tests/web/export.test.mjs

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import validator from 'gltf-validator';
import { artifactDir, gotoReady, launchChromium, repoRoot, requireAssembledPage, startServer } from './helpers.mjs';

const T = (id) => `[data-testid="${id}"]`;
const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');
const assets = process.env.RMORPH_ASSETS ?? path.join(repoRoot, 'build', 'native-release', 'assets');

/** The vertex positions of a binary little-endian or ascii PLY with float x y z first (3·n floats). */
function plyPositions(bytes) {
  const end = bytes.indexOf('end_header\n') + 'end_header\n'.length;
  const header = bytes.subarray(0, end).toString('latin1');
  const n = Number(header.match(/element vertex (\d+)/)[1]);
  const props = header.slice(header.indexOf('element vertex'), header.indexOf('element face')).match(/property (\w+) \w+/g);
  const size = { float: 4, uchar: 1, int: 4, double: 8 };
  const stride = props.map((p) => size[p.split(' ')[1]]).reduce((a, b) => a + b, 0);
  const out = new Float32Array(3 * n);
  if (header.includes('format ascii')) {
    const lines = bytes.subarray(end).toString('latin1').split('\n');
    for (let i = 0; i < n; ++i) lines[i].trim().split(/\s+/).slice(0, 3).forEach((v, c) => { out[3 * i + c] = Number(v); });
  } else {
    for (let i = 0; i < n; ++i) for (let c = 0; c < 3; ++c) out[3 * i + c] = bytes.readFloatLE(end + stride * i + 4 * c);
  }
  return out;
}

describe('export: what, frame, format, Draco, coefficients', { timeout: 300_000 }, () => {
  let server, browser, page, origin, dir;
  const requests = [];
  const state = () => page.evaluate(() => window.rmorphPage.state());
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());

  /** Sets the export controls and clicks `button`; returns { name, bytes } of the download. */
  async function exportVia({ what, frame = 'model', format = 'glb', draco = false }, button = 'export-go') {
    await page.selectOption(T('export-what'), what);
    if (what !== 'model') {
      await page.selectOption(T('export-frame'), frame);
      await page.selectOption(T('export-format'), format);
      if (format === 'glb') await page.locator(T('export-draco')).setChecked(draco);
    }
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click(T(button))]);
    const file = path.join(artifactDir, `export-${dl.suggestedFilename()}`);
    await dl.saveAs(file);
    await idle();
    return { name: dl.suggestedFilename(), bytes: fs.readFileSync(file), status: (await state()).status };
  }

  before(async () => {
    requireAssembledPage();
    assert.ok(fs.existsSync(cli), `${cli} is missing: build native-release`);
    dir = fs.mkdtempSync(path.join(os.tmpdir(), 'rmorph-web-export-'));
    execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '5', '--vertices', '15000:15000',
      '--missing', '0.25', '--unit', 'mm', '--source', 'ict', '--rotate', '10']);
    server = await startServer();
    origin = new URL(server.url).origin;
    browser = await launchChromium();
    const context = await browser.newContext({ viewport: { width: 1400, height: 900 }, acceptDownloads: true });
    page = await context.newPage();
    page.on('request', (r) => requests.push(r.url()));
    await gotoReady(page, server.url);
    await idle();
    await page.locator(T('scan-input')).setInputFiles(path.join(dir, 'scan_0000.ply'));
    await page.waitForFunction(() => window.rmorphPage.state().exampleKind === 'fitted' ||
      window.rmorphPage.state().statusKind === 'error', null, { timeout: 120_000 });
    await idle();
    assert.equal((await state()).exampleKind, 'fitted');
  });
  after(async () => {
    await browser?.close();
    await server?.stop();
    if (dir) fs.rmSync(dir, { recursive: true, force: true });
  });

  it('the completion in the scan frame overlays the scan (mm, turned); in the model frame it is in metres', async () => {
    const scan = plyPositions(fs.readFileSync(path.join(dir, 'scan_0000.ply')));
    const a = await exportVia({ what: 'completion', frame: 'scan', format: 'ply' });
    assert.equal(a.name, 'rmorph-completion.ply');
    assert.match(a.status, /in the scan's frame/);
    const inScan = plyPositions(a.bytes);
    const b = await exportVia({ what: 'completion', frame: 'model', format: 'ply' });
    const inModel = plyPositions(b.bytes);
    const box = (p) => {
      const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
      for (let i = 0; i < p.length; ++i) { lo[i % 3] = Math.min(lo[i % 3], p[i]); hi[i % 3] = Math.max(hi[i % 3], p[i]); }
      return { lo, hi, centre: lo.map((v, c) => (v + hi[c]) / 2), size: Math.max(...hi.map((v, c) => v - lo[c])) };
    };
    const s = box(scan), c = box(inScan), m = box(inModel);
    // Same place and size as the scan (the completion covers the whole model face, the scan a part).
    assert.ok(Math.abs(c.size / s.size - 1) < 0.35, `size ${c.size} mm against the scan's ${s.size} mm`);
    const offset = Math.hypot(...c.centre.map((v, i) => v - s.centre[i]));
    assert.ok(offset < 0.25 * s.size, `centres ${offset.toFixed(1)} mm apart`);
    assert.ok(m.size < 1, `the model-frame export is in metres (${m.size})`);
  });

  it('GLB, PLY and OBJ of the reconstruction; Draco GLB validates and is smaller', async () => {
    const glb = await exportVia({ what: 'reconstruction', frame: 'scan', format: 'glb' });
    const draco = await exportVia({ what: 'reconstruction', frame: 'scan', format: 'glb', draco: true });
    const obj = await exportVia({ what: 'reconstruction', frame: 'scan', format: 'obj' });
    assert.equal(obj.name, 'rmorph-reconstruction.obj');
    assert.match(obj.bytes.toString('latin1', 0, 4000), /^v [-0-9.e]+ [-0-9.e]+ [-0-9.e]+/m);
    for (const f of [glb, draco]) {
      const report = await validator.validateBytes(new Uint8Array(f.bytes));
      assert.equal(report.issues.numErrors, 0, `${f.name}: ${JSON.stringify(report.issues.messages.filter((x) => x.severity === 0).slice(0, 3))}`);
    }
    assert.match(draco.bytes.toString('latin1', 20, 4000), /KHR_draco_mesh_compression/);
    assert.ok(draco.bytes.length < 0.6 * glb.bytes.length, `${draco.bytes.length} B Draco vs ${glb.bytes.length} B`);
    assert.match(draco.status, /Draco/);
    assert.ok(requests.some((u) => u.endsWith('/vendor/draco/draco_encoder.wasm')), 'the encoder was loaded');
    // The model is one choice too; its frame and format controls are off.
    await page.selectOption(T('export-what'), 'model');
    assert.equal(await page.locator(T('export-format')).isDisabled(), true);
    const model = await exportVia({ what: 'model' });
    assert.equal(model.name, 'default_model-model.glb');
  });

  it('the coefficients JSON rebuilds the page’s reconstruction with `rmorph export --coefficients`', async () => {
    const json = await exportVia({ what: 'reconstruction' }, 'export-coefficients');
    assert.equal(json.name, 'rmorph-reconstruction-coefficients.json');
    const c = JSON.parse(json.bytes.toString('utf8'));
    const s = await state();
    assert.equal(c.alpha.length, s.shapeComponents);
    assert.equal(c.sigma2_shape, s.sigma2);
    const fromPage = await exportVia({ what: 'reconstruction', frame: 'model', format: 'ply' });
    const jsonFile = path.join(dir, 'c.json'), out = path.join(dir, 'cli.ply');
    fs.writeFileSync(jsonFile, json.bytes);
    execFileSync(cli, ['export', '--model', path.join(assets, 'default_model.glb'), '--coefficients', jsonFile, '--out', out]);
    const a = plyPositions(fromPage.bytes), b = plyPositions(fs.readFileSync(out));
    assert.equal(a.length, b.length);
    let d = 0;
    for (let i = 0; i < a.length; ++i) d = Math.max(d, Math.abs(a[i] - b[i]));
    assert.ok(d < 1e-6, `the CLI's face is the page's to float32 precision (max ${d} m)`);
  });

  it('nothing left the machine', () => {
    assert.deepEqual(requests.filter((u) => !u.startsWith(origin) && !u.startsWith('data:') && !u.startsWith('blob:')), []);
  });
});
