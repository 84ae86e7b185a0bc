// Node tests of readScan in the wasm module (wasm/scan_io.cpp through wasm/rmorph.js): every format from
// bytes, Draco GLB through the JS-side draco3d decode, and bad input turned into Errors that name the
// file and the problem. Files come from the native build's assets (tools/CMakeLists.txt) and from bytes
// made here.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import draco3d from 'draco3d';

import { createRmorph } from '../../wasm/rmorph.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmDir = process.env.RMORPH_WASM_BUILD ?? join(root, 'build', 'wasm-release', 'wasm');
const assets = process.env.RMORPH_ASSETS ?? join(root, 'build', 'native-release', 'assets');
const require = createRequire(import.meta.url);
const factory = require(join(wasmDir, 'rmorph_node.js'));
const wasmBinary = readFileSync(join(wasmDir, 'rmorph_node.wasm'));
const rm = await createRmorph(factory, { wasmBinary });

const text = (s) => new TextEncoder().encode(s);

function binaryStl(triangles) {
  const out = new Uint8Array(84 + 50 * triangles.length);
  const view = new DataView(out.buffer);
  view.setUint32(80, triangles.length, true);
  triangles.forEach((tri, t) => {
    tri.flat().forEach((v, k) => view.setFloat32(84 + 50 * t + 12 + 4 * k, v, true));
  });
  return out;
}

test('readScan reads OBJ, STL (ascii, binary, welded) and PLY from bytes', () => {
  const obj = rm.readScan(text('v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nv 0 1 0 1 1 1\n' +
                               'vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1 -1/4/1\n'),
                          'quad.obj');
  assert.equal(obj.triangles.length, 6, 'the quad as two triangles (ear clipping picks the diagonal)');
  assert.deepEqual([...new Set(obj.triangles)].sort(), [0, 1, 2, 3]);
  assert.equal(obj.positions.length, 12);
  assert.deepEqual([...obj.colors.slice(0, 3)], [1, 0, 0]);

  const quad = [[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]]];
  const bin = rm.readScan(binaryStl(quad), 'quad.stl');
  assert.equal(bin.positions.length, 12, 'six corners welded into four vertices');
  assert.deepEqual([...bin.triangles], [0, 1, 2, 0, 2, 3]);
  assert.equal(bin.colors, null);
  const ascii = quad.map((t) => `facet normal 0 0 1\nouter loop\n${t.map((v) => `vertex ${v.join(' ')}`).join('\n')}\nendloop\nendfacet\n`);
  const asc = rm.readScan(text(`solid q\n${ascii.join('')}endsolid q\n`), 'quad.stl');
  assert.deepEqual([...asc.positions], [...bin.positions]);

  const example = new Uint8Array(readFileSync(join(assets, 'default_example.ply')));
  const ply = rm.readScan(example, 'default_example.ply');
  const same = rm.readPly(example, 'default_example.ply');
  assert.deepEqual(ply.positions, same.positions);
});

test('readScan reads the mesh GLB rmorph writes, and the Draco one through draco3d', async () => {
  const plain = rm.readScan(new Uint8Array(readFileSync(join(assets, 'example_colors.glb'))), 'example_colors.glb');
  const dracoBytes = new Uint8Array(readFileSync(join(assets, 'example_draco.glb')));
  assert.throws(() => rm.readScan(dracoBytes, 'example_draco.glb'),
                /example_draco\.glb: the mesh is Draco-compressed .*setDracoDecoder/);
  rm.setDracoDecoder(await draco3d.createDecoderModule({}));
  const draco = rm.readScan(dracoBytes, 'example_draco.glb');
  assert.equal(draco.positions.length, plain.positions.length);
  assert.equal(draco.triangles.length, plain.triangles.length);
  assert.ok(draco.colors !== null && plain.colors !== null);
  // Edgebreaker reorders the vertices: compare the bounding boxes (within 14-bit quantization) and the
  // mean colour (within 10-bit quantization).
  const box = (p) => {
    const lo = [Infinity, Infinity, Infinity];
    const hi = [-Infinity, -Infinity, -Infinity];
    for (let i = 0; i < p.length; i++) { lo[i % 3] = Math.min(lo[i % 3], p[i]); hi[i % 3] = Math.max(hi[i % 3], p[i]); }
    return { lo, hi };
  };
  const a = box(plain.positions);
  const b = box(draco.positions);
  const extent = Math.max(...a.hi.map((h, k) => h - a.lo[k]));
  for (let k = 0; k < 3; k++) {
    assert.ok(Math.abs(a.lo[k] - b.lo[k]) <= extent / 16383 && Math.abs(a.hi[k] - b.hi[k]) <= extent / 16383);
  }
  const mean = (c) => c.reduce((s, v) => s + v, 0) / c.length;
  assert.ok(Math.abs(mean(plain.colors) - mean(draco.colors)) <= 1 / 1023);
});

test('readScan turns bad input into Errors naming the file, element and problem', () => {
  const cases = [
    [text('v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n'), 'bad.obj', /^bad\.obj: line 4: face refers to vertex 4 but there are 3$/],
    [text('v nan 0 0\n'), 'nan.obj', /^nan\.obj: line 1: vertex 0 has a NaN coordinate$/],
    [binaryStl([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]]).slice(0, 100), 'cut.stl', /^cut\.stl: truncated binary STL/],
    [text('solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n'), 'cut.stl', /^cut\.stl: line 4: truncated/],
    [text('glTF\u0002\u0000\u0000\u0000\u00ff\u0000\u0000\u0000'), 'bad.glb', /^bad\.glb: truncated GLB/],
    [text('{"asset":{"version":"2.0"}}'), 'empty.gltf', /^empty\.gltf: no triangle mesh in the scene$/],
    [new Uint8Array([1, 2, 3, 0, 255, 7]), 'noise.bin', /^noise\.bin: not a mesh file rmorph can read/],
    [new Uint8Array(0), 'empty.ply', /^empty\.ply: empty file$/],
  ];
  for (const [bytes, name, pattern] of cases) {
    assert.throws(() => rm.readScan(bytes, name), (e) => e instanceof Error && pattern.test(e.message), name);
  }
  assert.throws(() => rm.readScan('not bytes', 'x.obj'), TypeError);
});

test('readScan survives random and mutated bytes without crashing the module', () => {
  let seed = 12345;
  const rand = () => { seed = (seed * 1103515245 + 12345) % 2147483648; return seed; };
  const base = text('v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n');
  for (let i = 0; i < 300; i++) {
    const bytes = i % 2 === 0 ? base.slice(0, rand() % base.length) : new Uint8Array(rand() % 512).map(() => rand() & 255);
    if (i % 3 === 0 && bytes.length > 0) bytes[rand() % bytes.length] ^= 1 << (rand() % 8);
    for (const name of ['f.obj', 'f.stl', 'f.glb', 'f.ply']) {
      try {
        rm.readScan(bytes, name);
      } catch (e) {
        assert.ok(e instanceof Error && e.message.startsWith(`${name}: `), e.message);
      }
    }
  }
  // Still usable afterwards.
  assert.equal(rm.readScan(base, 'ok.obj').triangles.length, 3);
});
