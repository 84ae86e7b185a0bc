// Scans in several files on the assembled page (build/web) in headless Debian Chromium: several files set
// on the scan input at once (an OBJ + MTL + PNG texture written here; a .gltf + .bin; a Draco .gltf +
// .bin), a .zip of them, a drop of several files, and what a missing part, several mesh files or a zip
// the page does not read say. The scan's colours are compared with the CLI's reading of the same files
// (`rmorph convert`), the scan view's pixels for the texture's colours. Node-only checks of the page's
// zip reader (web/parts.js) come first.
//
//   bash tools/assemble-web.sh && node --test tests/web/parts.test.mjs
//
// Needs the native CLI (RMORPH_CLI, default build/native-release/tools/rmorph) and its assets
// (RMORPH_ASSETS). Screenshots go to build/web-test/parts-*.png.

import { describe, it, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { artifactDir, launchChromium, repoRoot, requireAssembledPage, startServer, gotoReady } from './helpers.mjs';
import { decodePng } from './png.mjs';
import { crc32, gatherScanParts, unzip } from '../../web/parts.js';

const T = (id) => `[data-testid="${id}"]`;
const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');
const assets = process.env.RMORPH_ASSETS ?? path.join(repoRoot, 'build', 'native-release', 'assets');

/** A zip of entries { name, bytes, method (0 stored, 8 deflate), flags }. */
function makeZip(entries) {
  const locals = [];
  const centrals = [];
  let offset = 0;
  for (const { name, bytes, method = 8, flags = 0 } of entries) {
    const n = Buffer.from(name);
    const data = method === 8 ? zlib.deflateRawSync(bytes) : Buffer.from(bytes);
    const crc = crc32(bytes);
    const local = Buffer.alloc(30);
    local.writeUInt32LE(0x04034b50, 0); local.writeUInt16LE(20, 4); local.writeUInt16LE(flags, 6);
    local.writeUInt16LE(method, 8); local.writeUInt32LE(crc, 14); local.writeUInt32LE(data.length, 18);
    local.writeUInt32LE(bytes.length, 22); local.writeUInt16LE(n.length, 26);
    const central = Buffer.alloc(46);
    central.writeUInt32LE(0x02014b50, 0); central.writeUInt16LE(20, 4); central.writeUInt16LE(20, 6);
    central.writeUInt16LE(flags, 8); central.writeUInt16LE(method, 10); central.writeUInt32LE(crc, 16);
    central.writeUInt32LE(data.length, 20); central.writeUInt32LE(bytes.length, 24); central.writeUInt16LE(n.length, 28);
    central.writeUInt32LE(offset, 42);
    locals.push(local, n, data);
    centrals.push(central, n);
    offset += 30 + n.length + data.length;
  }
  const cd = Buffer.concat(centrals);
  const end = Buffer.alloc(22);
  end.writeUInt32LE(0x06054b50, 0); end.writeUInt16LE(entries.length, 8); end.writeUInt16LE(entries.length, 10);
  end.writeUInt32LE(cd.length, 12); end.writeUInt32LE(offset, 16);
  return Buffer.concat([...locals, cd, end]);
}

/** An 8-bit RGB PNG of width × height from pixel(x, y) → [r, g, b]. */
function encodePng(width, height, pixel) {
  const raw = Buffer.alloc((3 * width + 1) * height);
  for (let y = 0; y < height; y++) {
    for (let x = 0; x < width; x++) raw.set(pixel(x, y), y * (3 * width + 1) + 1 + 3 * x);
  }
  const chunk = (type, data) => {
    const head = Buffer.alloc(8);
    head.writeUInt32BE(data.length, 0);
    head.write(type, 4, 'latin1');
    const crc = Buffer.alloc(4);
    crc.writeUInt32BE(crc32(Buffer.concat([head.subarray(4), data])), 0);
    return Buffer.concat([head, data, crc]);
  };
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(width, 0); ihdr.writeUInt32BE(height, 4); ihdr[8] = 8; ihdr[9] = 2;
  return Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), chunk('IHDR', ihdr),
                        chunk('IDAT', zlib.deflateSync(raw)), chunk('IEND', Buffer.alloc(0))]);
}

/** { json, bin } of a GLB; and the .gltf (buffer 0 = the file `uri`) with its .bin. */
function glbAsParts(glb, uri) {
  const jsonLength = glb.readUInt32LE(12);
  const json = JSON.parse(glb.subarray(20, 20 + jsonLength).toString('utf8'));
  const at = 20 + jsonLength;
  json.buffers[0].uri = uri;
  return { gltf: Buffer.from(JSON.stringify(json)), bin: glb.subarray(at + 8, at + 8 + json.buffers[0].byteLength) };
}

const srgbToLinear = (c) => (c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4);

/** Mean linear RGB of the vertices of an OBJ that `rmorph convert --vertex-colors` wrote (`v x y z r g b`, sRGB). */
function cliColorMean(input, dir) {
  const out = path.join(dir, `cli-${path.basename(input)}.obj`);
  execFileSync(cli, ['convert', input, out, '--vertex-colors']);
  const sum = [0, 0, 0];
  let n = 0;
  for (const line of fs.readFileSync(out, 'utf8').split('\n')) {
    if (!line.startsWith('v ')) continue;
    const w = line.split(/\s+/).map(Number);
    assert.equal(w.length, 7, 'the CLI wrote colours');
    for (let k = 0; k < 3; k++) sum[k] += srgbToLinear(w[4 + k]);
    n++;
  }
  return sum.map((v) => v / n);
}

describe('the page\'s zip reader (web/parts.js, in node)', () => {
  const a = new TextEncoder().encode('v 0 0 0\n'.repeat(50));
  const b = new Uint8Array([1, 2, 3, 4, 5]);

  it('reads stored and deflated entries, leaves folders and __MACOSX out, checks the CRC', async () => {
    const zip = makeZip([{ name: 'scan/', bytes: new Uint8Array(0), method: 0 }, { name: 'scan/a.obj', bytes: a },
                         { name: 'scan/b.bin', bytes: b, method: 0 }, { name: '__MACOSX/scan/._a.obj', bytes: b }]);
    const files = await unzip(new Uint8Array(zip), 'x.zip');
    assert.deepEqual(files.map((f) => f.name), ['scan/a.obj', 'scan/b.bin']);
    assert.deepEqual(files[0].bytes, a);
    assert.deepEqual(files[1].bytes, b);
    const bad = new Uint8Array(makeZip([{ name: 'b.bin', bytes: b, method: 0 }]));
    bad[30 + 5] ^= 0xff; // the stored data
    await assert.rejects(unzip(bad, 'x.zip'), /^Error: x\.zip: b\.bin: its CRC-32 does not match/);
  });

  it('refuses zip64, encrypted entries, other methods, too much data and non-zips with a message', async () => {
    await assert.rejects(unzip(new Uint8Array(makeZip([{ name: 'a.obj', bytes: a, flags: 1 }])), 'x.zip'),
                         /x\.zip: a\.obj is encrypted, which the page does not read/);
    await assert.rejects(unzip(new Uint8Array(makeZip([{ name: 'a.obj', bytes: a, method: 12 }])), 'x.zip'),
                         /x\.zip: a\.obj is compressed with method 12; the page reads stored \(0\) and deflated \(8\) entries only/);
    const z64 = makeZip([{ name: 'a.obj', bytes: a }]);
    z64.writeUInt32LE(0xffffffff, z64.length - 22 + 16);
    await assert.rejects(unzip(new Uint8Array(z64), 'x.zip'), /x\.zip: a zip64 archive, which the page does not read/);
    await assert.rejects(unzip(new Uint8Array(makeZip([{ name: 'a.obj', bytes: a }])), 'x.zip', { maxBytes: 100 }),
                         /x\.zip: its files hold more than 0 MB together/);
    await assert.rejects(unzip(new Uint8Array(100), 'x.zip'), /x\.zip: not a zip archive/);
    // An entry that inflates to more than it declares is stopped.
    const liar = makeZip([{ name: 'a.obj', bytes: a }]);
    const cd = liar.readUInt32LE(liar.length - 22 + 16);
    liar.writeUInt32LE(10, cd + 24);
    await assert.rejects(unzip(new Uint8Array(liar), 'x.zip'), /x\.zip: a\.obj: inflates to more than the 10 bytes/);
  });

  it('picks the one mesh file, the first by name of several, names the others relative to its folder', async () => {
    const zip = new Uint8Array(makeZip([{ name: 'scan/b.obj', bytes: a }, { name: 'scan/tex/t.png', bytes: b },
                                        { name: 'scan/A.ply', bytes: a }, { name: 'other/m.mtl', bytes: b }]));
    const parts = await gatherScanParts([{ name: 'scans.zip', bytes: zip }]);
    assert.equal(parts.main.name, 'A.ply');
    assert.deepEqual(parts.related.map(([n]) => n), ['b.obj', 'tex/t.png', 'other/m.mtl']);
    assert.match(parts.notes[0], /^2 mesh files were given \(scan\/A\.ply, scan\/b\.obj\); opened scan\/A\.ply, the first by name/);
    await assert.rejects(gatherScanParts([{ name: 'a.mtl', bytes: b }, { name: 't.png', bytes: b }]),
                         /a\.mtl, t\.png: no mesh file among them/);
  });
});

describe('rmorph page: scans in several files', { timeout: 600_000 }, () => {
  let server, browser, page, dir;
  const pageErrors = [];
  const files = {};
  const expected = {};

  const state = () => page.evaluate(() => window.rmorphPage.state());
  const idle = () => page.evaluate(() => window.rmorphPage.whenIdle());
  const file = (name, buffer = files[name]) => ({ name, mimeType: 'application/octet-stream', buffer });

  /** Waits until the worker has taken up a load request sent after `t0` and the page is ready again. */
  async function settledAfter(t0) {
    await page.waitForFunction((t) => {
      const s = window.rmorphPage.state();
      return s.phase === 'ready' && s.progressLog.length > 0 && s.progressLog[0].at > t;
    }, t0, { timeout: 180_000 });
    await idle();
    return state();
  }

  /** Sets `list` on the scan input and waits until the page is ready again (or shows an error). */
  async function openOnInput(list) {
    const t0 = await page.evaluate(() => performance.now());
    await page.locator(T('scan-input')).setInputFiles(list);
    return settledAfter(t0);
  }

  /** Drops `list` ({ name, buffer }) on the 3D view at once, as a browser does. */
  async function dropOnView(list) {
    const t0 = await page.evaluate(() => performance.now());
    await page.evaluate((items) => {
      const dt = new DataTransfer();
      for (const { name, b64 } of items) {
        const bin = atob(b64);
        const u8 = new Uint8Array(bin.length);
        for (let i = 0; i < bin.length; ++i) u8[i] = bin.charCodeAt(i);
        dt.items.add(new File([u8], name));
      }
      const target = document.querySelector('.viewer-area');
      target.dispatchEvent(new DragEvent('dragover', { dataTransfer: dt, bubbles: true, cancelable: true }));
      target.dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
    }, list.map((f) => ({ name: f.name, b64: Buffer.from(f.buffer).toString('base64') })));
    return settledAfter(t0);
  }

  function assertFittedWithColours(s, name, want) {
    assert.equal(s.statusKind, 'info', s.status);
    assert.equal(s.exampleName, name, s.status);
    assert.equal(s.exampleKind, 'fitted');
    assert.ok(s.panels.includes('example'));
    assert.ok(s.exampleColorMean !== null, `${name}: the scan shows without colours`);
    for (let k = 0; k < 3; k++) {
      assert.ok(Math.abs(s.exampleColorMean[k] - want[k]) < 2e-5,
        `${name}: mean colour ${s.exampleColorMean} in the page, ${want} from the CLI`);
    }
  }

  /** Fractions of the scan view's drawn pixels that are clearly red and clearly blue. */
  async function redAndBlue(shot) {
    await page.selectOption(T('view-select'), 'example');
    await idle();
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    const img = decodePng(await page.locator(`${T('viewport')} canvas`).screenshot({ path: path.join(artifactDir, shot) }));
    const bg = Array.from(img.data.subarray(0, 3));
    let red = 0, blue = 0, drawn = 0;
    for (let i = 0; i < img.data.length; i += img.channels) {
      const [r, g, b] = [img.data[i], img.data[i + 1], img.data[i + 2]];
      if (Math.abs(r - bg[0]) + Math.abs(g - bg[1]) + Math.abs(b - bg[2]) < 30) continue;
      drawn++;
      if (r > b + 40 && r > g + 40) red++;
      if (b > r + 40 && b > g + 40) blue++;
    }
    await page.selectOption(T('view-select'), 'all');
    return { red: red / drawn, blue: blue / drawn };
  }

  before(async () => {
    requireAssembledPage();
    assert.ok(fs.existsSync(cli), `${cli} is missing: build the native CLI or set RMORPH_CLI`);
    fs.mkdirSync(artifactDir, { recursive: true });
    dir = fs.mkdtempSync(path.join(os.tmpdir(), 'rmorph-parts-test-'));
    execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '11', '--vertices', '8000:8000', '--missing', '0.2']);
    const ply = path.join(dir, 'scan_0000.ply');
    // A textured OBJ of the scan: its vertices, texture coordinates by a planar projection (x, y), a
    // texture red on the left half and blue on the right, and an .mtl naming it.
    execFileSync(cli, ['convert', ply, path.join(dir, 'plain.obj')]);
    const v = [];
    const f = [];
    for (const line of fs.readFileSync(path.join(dir, 'plain.obj'), 'utf8').split('\n')) {
      if (line.startsWith('v ')) v.push(line.split(/\s+/).slice(1, 4).map(Number));
      else if (line.startsWith('f ')) f.push(line.split(/\s+/).slice(1, 4));
    }
    const lo = [0, 1].map((k) => Math.min(...v.map((p) => p[k])));
    const hi = [0, 1].map((k) => Math.max(...v.map((p) => p[k])));
    const obj = ['mtllib scan.mtl', ...v.map((p) => `v ${p.join(' ')}`),
                 ...v.map((p) => `vt ${((p[0] - lo[0]) / (hi[0] - lo[0])).toFixed(6)} ${((p[1] - lo[1]) / (hi[1] - lo[1])).toFixed(6)}`),
                 'usemtl skin', ...f.map((t) => `f ${t.map((i) => `${i}/${i}`).join(' ')}`)].join('\n') + '\n';
    files['scan.obj'] = Buffer.from(obj);
    files['scan.mtl'] = Buffer.from('newmtl skin\nKd 0.8 0.8 0.8\nmap_Kd skin_tex.png\n');
    files['skin_tex.png'] = encodePng(64, 64, (x, y) => (x < 32 ? [220, 40 + y, 40] : [40, 40 + y, 220]));
    for (const name of ['scan.obj', 'scan.mtl', 'skin_tex.png']) fs.writeFileSync(path.join(dir, name), files[name]);
    expected.obj = cliColorMean(path.join(dir, 'scan.obj'), dir);
    // The scan as a .gltf + .bin (its colours in COLOR_0).
    execFileSync(cli, ['convert', ply, path.join(dir, 'scan.glb')]);
    const parts = glbAsParts(fs.readFileSync(path.join(dir, 'scan.glb')), 'scan.bin');
    files['scan.gltf'] = parts.gltf;
    files['scan.bin'] = parts.bin;
    fs.writeFileSync(path.join(dir, 'scan.gltf'), parts.gltf);
    fs.writeFileSync(path.join(dir, 'scan.bin'), parts.bin);
    expected.gltf = cliColorMean(path.join(dir, 'scan.gltf'), dir);
    // The default example Draco-compressed, as a .gltf + .bin.
    const draco = glbAsParts(fs.readFileSync(path.join(assets, 'example_draco.glb')), 'example_draco.bin');
    files['example_draco.gltf'] = draco.gltf;
    files['example_draco.bin'] = draco.bin;

    server = await startServer();
    browser = await launchChromium();
    const context = await browser.newContext({ viewport: { width: 1200, height: 800 } });
    page = await context.newPage();
    page.on('pageerror', (err) => pageErrors.push(err.message));
    await gotoReady(page, server.url);
  });

  after(async () => {
    await browser?.close();
    await server?.stop();
    if (dir) fs.rmSync(dir, { recursive: true, force: true });
  });

  it('an OBJ with its .mtl and PNG set on the scan input at once: fitted, with the CLI\'s texture colours', async () => {
    assert.equal(await page.getAttribute(T('scan-input'), 'multiple'), '', 'the scan input takes several files');
    const s = await openOnInput([file('scan.obj'), file('scan.mtl'), file('skin_tex.png')]);
    assertFittedWithColours(s, 'scan.obj', expected.obj);
    const { red, blue } = await redAndBlue('parts-obj.png');
    assert.ok(red > 0.15 && blue > 0.15, `the scan view shows the texture: ${(100 * red).toFixed(0)} % red, ${(100 * blue).toFixed(0)} % blue pixels`);
  });

  it('a .zip of them (in a folder, deflated and stored entries): the same scan and colours', async () => {
    const zip = makeZip([{ name: 'scan/scan.obj', bytes: files['scan.obj'] }, { name: 'scan/scan.mtl', bytes: files['scan.mtl'], method: 0 },
                         { name: 'scan/skin_tex.png', bytes: files['skin_tex.png'] }, { name: '__MACOSX/scan/._scan.obj', bytes: Buffer.from('junk') }]);
    const s = await openOnInput([file('scan.zip', zip)]);
    assertFittedWithColours(s, 'scan.obj', expected.obj);
  });

  it('the OBJ alone: fitted without colours, and the status says the .mtl was not given', async () => {
    const s = await openOnInput([file('scan.obj')]);
    assert.equal(s.statusKind, 'info', s.status);
    assert.equal(s.exampleName, 'scan.obj');
    assert.equal(s.exampleColorMean, null);
    assert.match(s.status, /Note: scan\.obj refers to scan\.mtl, not given, so the scan has no texture colours/);
  });

  it('a .gltf and its .bin dropped on the view together: fitted, with the CLI\'s colours', async () => {
    const s = await dropOnView([file('scan.gltf'), file('scan.bin')]);
    assertFittedWithColours(s, 'scan.gltf', expected.gltf);
  });

  it('the .gltf alone: the error names the missing .bin and says how to give it', async () => {
    const s = await openOnInput([file('scan.gltf')]);
    assert.equal(s.statusKind, 'error');
    assert.match(s.status, /^Error: scan\.gltf: buffer 0 refers to scan\.bin, which was not found beside it \(open or drop the scan together with the files it refers to, or a \.zip of them\)$/);
    assert.equal(s.exampleName, 'scan.gltf', 'the scan shown before stays');
  });

  it('several mesh files: the first by name is opened, and the status says so', async () => {
    const s = await openOnInput([file('scan.obj'), file('scan.mtl'), file('skin_tex.png'), file('scan.gltf'), file('scan.bin')]);
    assertFittedWithColours(s, 'scan.gltf', expected.gltf);
    assert.match(s.status, /Note: 2 mesh files were given \(scan\.gltf, scan\.obj\); opened scan\.gltf, the first by name/);
  });

  it('a Draco .gltf with its .bin: decoded in the page, in the model\'s topology', async () => {
    const s = await openOnInput([file('example_draco.gltf'), file('example_draco.bin')]);
    assert.equal(s.statusKind, 'info', s.status);
    assert.equal(s.exampleName, 'example_draco.gltf');
    assert.ok(s.exampleColorMean !== null);
  });

  it('a zip the page does not read: the error says why', async () => {
    const s = await openOnInput([file('locked.zip', makeZip([{ name: 'scan.obj', bytes: files['scan.obj'], flags: 1 }]))]);
    assert.equal(s.statusKind, 'error');
    assert.match(s.status, /^Error: locked\.zip: scan\.obj is encrypted, which the page does not read/);
    assert.deepEqual(pageErrors, []);
  });
});
