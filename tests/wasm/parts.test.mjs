// Node tests of scans in several files through readScan's related files (wasm/scan_io.cpp, wasm/rmorph.js
// findRelated, wasm/draco_gltf.js packGltf): an OBJ with its .mtl and texture, a .gltf with its .bin and
// texture (plain and Draco), found by name or by base name ignoring case; without them, the message
// naming the missing part. With ../shared/data/scans and the native CLI, the colours are compared with
// `rmorph convert`'s (the same core code reads both).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, readdirSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import draco3d from 'draco3d';

import { createRmorph, findRelated } from '../../wasm/rmorph.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmDir = process.env.RMORPH_WASM_BUILD ?? join(root, 'build', 'wasm-release', 'wasm');
const nativeDir = process.env.RMORPH_NATIVE_BUILD ?? join(root, 'build', 'native-release');
const assets = process.env.RMORPH_ASSETS ?? join(nativeDir, 'assets');
const scans = join(root, '..', 'shared', 'data', 'scans');
const require = createRequire(import.meta.url);
const factory = require(join(wasmDir, 'rmorph_node.js'));
const rm = await createRmorph(factory, { wasmBinary: readFileSync(join(wasmDir, 'rmorph_node.wasm')) },
                              { dracoDecoder: await draco3d.createDecoderModule({}) });

const text = (s) => new TextEncoder().encode(s);
const data = (name) => new Uint8Array(readFileSync(join(root, 'tests', 'data', name)));

/** { json, bin } of a GLB. */
function splitGlb(bytes) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const jsonLength = view.getUint32(12, true);
  const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  const at = 20 + jsonLength;
  return { json, bin: bytes.slice(at + 8, at + 8 + view.getUint32(at, true)) };
}

/** A GLB of `json` and `bin`. */
function glbOf(json, bin) {
  const t = text(JSON.stringify(json));
  const jl = (t.length + 3) & ~3;
  const bl = (bin.length + 3) & ~3;
  const out = new Uint8Array(28 + jl + bl);
  const v = new DataView(out.buffer);
  v.setUint32(0, 0x46546c67, true); v.setUint32(4, 2, true); v.setUint32(8, out.length, true);
  v.setUint32(12, jl, true); v.setUint32(16, 0x4e4f534a, true);
  out.fill(0x20, 20, 20 + jl); out.set(t, 20);
  v.setUint32(20 + jl, bl, true); v.setUint32(24 + jl, 0x004e4942, true); out.set(bin, 28 + jl);
  return out;
}

/** A GLB as a .gltf whose buffer 0 is the file `binName` (URI `uri`): [gltf bytes, bin bytes]. */
function asParts(glb, uri) {
  const { json, bin } = splitGlb(glb);
  json.buffers[0].uri = uri;
  return [text(JSON.stringify(json)), bin.slice(0, json.buffers[0].byteLength)];
}

/** A textured triangle: positions and uv in a .bin, the 2×2 PNG as a file (or in the GLB). */
function texturedTriangle() {
  const f = new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0, 0.25, 0.25, 0.75, 0.25, 0.25, 0.75]);
  const bin = new Uint8Array(f.buffer);
  const png = data('tex_2x2.png');
  const json = (image, buffer) => ({
    asset: { version: '2.0' }, scene: 0, scenes: [{ nodes: [0] }], nodes: [{ mesh: 0 }],
    meshes: [{ primitives: [{ attributes: { POSITION: 0, TEXCOORD_0: 1 }, material: 0 }] }],
    materials: [{ pbrMetallicRoughness: { baseColorTexture: { index: 0 } } }],
    textures: [{ source: 0 }], images: [image],
    accessors: [{ bufferView: 0, componentType: 5126, count: 3, type: 'VEC3' },
                { bufferView: 1, componentType: 5126, count: 3, type: 'VEC2' }],
    bufferViews: [{ buffer: 0, byteOffset: 0, byteLength: 36 }, { buffer: 0, byteOffset: 36, byteLength: 24 },
                  { buffer: 0, byteOffset: 60, byteLength: png.length }],
    buffers: [buffer],
  });
  const parts = json({ uri: 'textures/tex%202x2.png' }, { byteLength: 60, uri: 'tri.bin' });
  parts.bufferViews.pop();
  const glbBin = new Uint8Array(60 + png.length);
  glbBin.set(bin); glbBin.set(png, 60);
  const glb = glbOf(json({ bufferView: 2, mimeType: 'image/png' }, { byteLength: glbBin.length }), glbBin);
  return { gltf: text(JSON.stringify(parts)), bin, png, glb };
}

test('findRelated: the name as written, else the base name ignoring case', () => {
  const a = new Uint8Array([1]);
  const b = new Uint8Array([2]);
  assert.equal(findRelated({ 'tex/a.png': a, 'A.PNG': b }, 'tex/a.png')[1], a);
  assert.equal(findRelated({ 'tex/a.png': a, 'A.PNG': b }, './tex\\a.png')[1], a);
  assert.equal(findRelated(new Map([['A.PNG', b]]), 'textures/a.png')[1], b);
  assert.equal(findRelated({ 'b.png': a }, 'a.png'), null);
  assert.throws(() => rm.readScan(text('v 0 0 0\n'), 'a.obj', { 'a.mtl': 'not bytes' }), TypeError);
});

test('readScan: an OBJ with its .mtl and texture has the texture colours; without them none, and says so', () => {
  const obj = data('textured_quad.obj');
  const related = { 'textured_quad.mtl': data('textured_quad.mtl'), 'tex_2x2.png': data('tex_2x2.png') };
  const m = rm.readScan(obj, 'textured_quad.obj', related);
  assert.ok(m.colors !== null);
  // Corner texels of tex_2x2.png (OBJ v = 0 at the bottom): blue, white, green, red; the fifth vertex
  // is only in the "grey" face but also in the textured one, so it takes the texture too.
  const close = (i, rgb) => rgb.every((c, k) => Math.abs(m.colors[3 * i + k] - c) < 1e-6);
  assert.ok(close(0, [0, 0, 1]), `vertex 0 ${m.colors.slice(0, 3)}`);
  assert.ok(close(2, [0, 1, 0]), `vertex 2 ${m.colors.slice(6, 9)}`);
  assert.ok(close(3, [1, 0, 0]), `vertex 3 ${m.colors.slice(9, 12)}`);
  assert.deepEqual(m.related, { used: ['textured_quad.mtl', 'tex_2x2.png'], missing: [] });
  // Base names in another case, as a zip or a browser may give them.
  const upper = rm.readScan(obj, 'textured_quad.obj', { 'scan/TEXTURED_QUAD.MTL': related['textured_quad.mtl'],
                                                        'Tex_2x2.PNG': related['tex_2x2.png'] });
  assert.deepEqual(upper.colors, m.colors);
  const alone = rm.readScan(obj, 'textured_quad.obj');
  assert.equal(alone.colors, null);
  assert.deepEqual(alone.related.missing, ['textured_quad.mtl']);
});

test('readScan: a .gltf with its .bin and texture reads as the same GLB; a missing part is named', () => {
  const t = texturedTriangle();
  const want = rm.readScan(t.glb, 'tri.glb');
  assert.ok(want.colors !== null);
  const got = rm.readScan(t.gltf, 'tri.gltf', { 'tri.bin': t.bin, 'tex 2x2.png': t.png });
  assert.deepEqual(got.positions, want.positions);
  assert.deepEqual(got.colors, want.colors);
  assert.deepEqual(got.related, { used: ['tri.bin', 'tex 2x2.png'], missing: [] });
  assert.ok(Math.abs(got.colors[0] - 1) < 1e-6 && got.colors[1] < 1e-6, 'vertex 0 samples the red texel');

  assert.throws(() => rm.readScan(t.gltf, 'tri.gltf'),
                (e) => e.message === 'tri.gltf: buffer 0 refers to tri.bin, which was not found beside it');
  assert.throws(() => rm.readScan(t.gltf, 'tri.gltf', { 'tri.bin': t.bin }),
                (e) => e.message === 'tri.gltf: mesh 0 primitive 0: image 0 refers to textures/tex 2x2.png, ' +
                                     'which was not found beside it');
  assert.throws(() => rm.readScan(t.gltf, 'tri.gltf', { 'tri.bin': t.bin.subarray(0, 50), 'tex 2x2.png': t.png }),
                (e) => e.message === "tri.gltf: buffer 0: tri.bin has 50 bytes, fewer than the buffer's byteLength of 60");
  const escaping = text(new TextDecoder().decode(t.gltf).replace('"tri.bin"', '"../tri.bin"'));
  assert.throws(() => rm.readScan(escaping, 'tri.gltf', { 'tri.bin': t.bin, 'tex 2x2.png': t.png }),
                (e) => /^tri\.gltf: buffer 0 refers to "\.\.\/tri\.bin", which is outside the glTF's folder/.test(e.message));
});

test('readScan: a Draco .gltf with an external .bin is packed and decoded as its GLB', () => {
  const glb = new Uint8Array(readFileSync(join(assets, 'example_draco.glb')));
  const want = rm.readScan(glb, 'example_draco.glb');
  const [gltf, bin] = asParts(glb, 'parts/example%20draco.bin');
  const got = rm.readScan(gltf, 'example_draco.gltf', new Map([['example draco.bin', bin]]));
  assert.deepEqual(got.positions, want.positions);
  assert.deepEqual(got.triangles, want.triangles);
  assert.deepEqual(got.colors, want.colors);
  assert.deepEqual(got.related.used, ['example draco.bin']);
  assert.throws(() => rm.readScan(gltf, 'example_draco.gltf'),
                (e) => e.message === 'example_draco.gltf: buffer 0 refers to parts/example draco.bin, which was not found beside it');
  assert.throws(() => rm.readScan(gltf, 'example_draco.gltf', { 'example draco.bin': bin.subarray(0, 10) }),
                (e) => /^example_draco\.gltf: buffer 0: parts\/example draco\.bin has 10 bytes, fewer than/.test(e.message));
  // The plain (not Draco) mesh as parts too: the wasm reader's own path.
  const plainGlb = new Uint8Array(readFileSync(join(assets, 'example_colors.glb')));
  const [plainGltf, plainBin] = asParts(plainGlb, 'example_colors.bin');
  const plain = rm.readScan(plainGltf, 'example_colors.gltf', { 'example_colors.bin': plainBin });
  assert.deepEqual(plain.colors, rm.readScan(plainGlb, 'example_colors.glb').colors);
});

/** Every file of a folder (recursively) as name relative to it → bytes. */
function folderFiles(dir, prefix = '') {
  const out = {};
  for (const e of readdirSync(join(dir, prefix), { withFileTypes: true })) {
    const rel = prefix ? `${prefix}/${e.name}` : e.name;
    if (e.isDirectory()) Object.assign(out, folderFiles(dir, rel));
    else out[rel] = new Uint8Array(readFileSync(join(dir, rel)));
  }
  return out;
}

for (const [folder, file] of [['marble-bust', 'marble_bust_01_1k.gltf'], ['james', 'james.obj'], ['fran', 'fran_cut.obj']]) {
  const rmorphCli = join(nativeDir, 'tools', 'rmorph');
  const path = join(scans, folder, file);
  const absent = !existsSync(path) ? `skipped: ${path} is not there` : !existsSync(rmorphCli) ? `skipped: no ${rmorphCli}` : false;
  test(`readScan of the real ${folder} scan with its parts has the CLI's colours`, { skip: absent }, () => {
    const files = folderFiles(join(scans, folder));
    const main = files[file];
    delete files[file];
    // Base names only, as a browser gives them.
    const related = Object.fromEntries(Object.entries(files).map(([name, bytes]) => [name.split('/').pop(), bytes]));
    const got = rm.readScan(main, file, related);
    assert.ok(got.colors !== null);
    assert.deepEqual(got.related.missing, []);
    // The CLI's reading of the folder, written as OBJ: a textured scan as OBJ + MTL + PNG (texture
    // coordinates with 9 significant digits, the texels lossless), read back here with those parts.
    const tmp = mkdtempSync(join(tmpdir(), 'rmorph-parts-'));
    try {
      execFileSync(rmorphCli, ['convert', path, join(tmp, 'cli.obj')]);
      const written = Object.fromEntries(readdirSync(tmp).filter((n) => n !== 'cli.obj')
        .map((n) => [n, new Uint8Array(readFileSync(join(tmp, n)))]));
      assert.ok('cli.mtl' in written && 'cli_0.png' in written, `the texture is written beside: ${Object.keys(written)}`);
      const cli = rm.readScan(new Uint8Array(readFileSync(join(tmp, 'cli.obj'))), 'cli.obj', written);
      assert.equal(cli.colors.length, got.colors.length);
      let worst = 0;
      for (let i = 0; i < got.colors.length; i++) worst = Math.max(worst, Math.abs(cli.colors[i] - got.colors[i]));
      // OBJ's v is written as 1 − v and read back as 1 − that, which may differ from v by an ulp: the
      // bilinear read then moves by up to about 1e-7 of the image's size in texels.
      assert.ok(worst < 1e-4, `largest colour difference from the CLI's ${worst}`);
    } finally {
      rmSync(tmp, { recursive: true, force: true });
    }
  });
}
