// Makes a model of the size issue 8 times the page at: 50,176 vertices (a 224 × 224 grid) × 199 shape and
// 199 texture components, built by `rmorph build` from 200 generated examples in one topology, plus one
// partial example (a `valid` property with a hole) in that topology. Only for timing the page: the faces
// are a smooth dome with random bumps and colour blotches, not anatomy.
//
//   node tests/web/big-model.mjs OUT_DIR      (needs RMORPH_CLI or build/native-release/tools/rmorph)
//
// Writes OUT_DIR/big_model.glb and OUT_DIR/big_example.ply; does nothing when both exist.

import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { repoRoot } from './helpers.mjs';

const GRID = 224;
const EXAMPLES = 200;

/** A seeded uniform stream (xorshift32). */
function stream(seed) {
  let s = (seed >>> 0) || 1;
  return () => { s ^= s << 13; s >>>= 0; s ^= s >>> 17; s ^= s << 5; s >>>= 0; return s / 4294967296; };
}

function face(seed) {
  const rnd = stream(seed * 7919 + 13);
  const bumps = Array.from({ length: 14 }, () => ({
    u: 2 * rnd() - 1, v: 2 * rnd() - 1, r: 0.15 + 0.35 * rnd(), a: 0.004 * (2 * rnd() - 1),
  }));
  const blotches = Array.from({ length: 6 }, () => ({ u: 2 * rnd() - 1, v: 2 * rnd() - 1, r: 0.3 + 0.4 * rnd(), c: [0.08 * (2 * rnd() - 1), 0.06 * (2 * rnd() - 1), 0.05 * (2 * rnd() - 1)] }));
  const width = 0.07 * (1 + 0.08 * (2 * rnd() - 1)), height = 0.11 * (1 + 0.08 * (2 * rnd() - 1)), depth = 0.06 * (1 + 0.1 * (2 * rnd() - 1));
  const n = GRID * GRID;
  const pos = new Float32Array(3 * n), col = new Uint8Array(3 * n);
  for (let j = 0; j < GRID; ++j) {
    for (let i = 0; i < GRID; ++i) {
      const u = (2 * i) / (GRID - 1) - 1, v = (2 * j) / (GRID - 1) - 1;
      let z = depth * Math.sqrt(Math.max(0, 1 - 0.7 * u * u - 0.3 * v * v));
      for (const b of bumps) z += b.a * Math.exp(-((u - b.u) ** 2 + (v - b.v) ** 2) / (b.r * b.r));
      const k = j * GRID + i;
      pos[3 * k] = width * u; pos[3 * k + 1] = height * v; pos[3 * k + 2] = z;
      const c = [0.62, 0.42, 0.33];
      for (const b of blotches) {
        const w = Math.exp(-((u - b.u) ** 2 + (v - b.v) ** 2) / (b.r * b.r));
        for (let q = 0; q < 3; ++q) c[q] += w * b.c[q];
      }
      for (let q = 0; q < 3; ++q) col[3 * k + q] = Math.round(255 * Math.min(1, Math.max(0, c[q])));
    }
  }
  return { pos, col };
}

function writePly(file, { pos, col }, valid = null) {
  const n = GRID * GRID, f = 2 * (GRID - 1) * (GRID - 1);
  const header = ['ply', 'format binary_little_endian 1.0', `element vertex ${n}`, 'property float x', 'property float y',
    'property float z', 'property uchar red', 'property uchar green', 'property uchar blue',
    ...(valid ? ['property uchar valid'] : []), `element face ${f}`, 'property list uchar int vertex_indices', 'end_header', ''].join('\n');
  const vsize = 15 + (valid ? 1 : 0);
  const body = Buffer.alloc(n * vsize + f * 13);
  for (let k = 0; k < n; ++k) {
    const o = k * vsize;
    body.writeFloatLE(pos[3 * k], o); body.writeFloatLE(pos[3 * k + 1], o + 4); body.writeFloatLE(pos[3 * k + 2], o + 8);
    body[o + 12] = col[3 * k]; body[o + 13] = col[3 * k + 1]; body[o + 14] = col[3 * k + 2];
    if (valid) body[o + 15] = valid[k];
  }
  let o = n * vsize;
  const tri = (a, b, c) => { body[o] = 3; body.writeInt32LE(a, o + 1); body.writeInt32LE(b, o + 5); body.writeInt32LE(c, o + 9); o += 13; };
  for (let j = 0; j + 1 < GRID; ++j) {
    for (let i = 0; i + 1 < GRID; ++i) {
      const a = j * GRID + i, b = a + 1, c = a + GRID, d = c + 1;
      tri(a, b, d); tri(a, d, c); // counter-clockwise seen from +Z
    }
  }
  fs.writeFileSync(file, Buffer.concat([Buffer.from(header, 'latin1'), body]));
}

export function makeBigModel(out) {
  const model = path.join(out, 'big_model.glb'), example = path.join(out, 'big_example.ply');
  if (fs.existsSync(model) && fs.existsSync(example)) return { model, example };
  const cli = process.env.RMORPH_CLI ?? path.join(repoRoot, 'build', 'native-release', 'tools', 'rmorph');
  if (!fs.existsSync(cli)) throw new Error(`${cli} is missing: build the native CLI or set RMORPH_CLI`);
  const tmp = path.join(out, 'examples');
  fs.mkdirSync(tmp, { recursive: true });
  const files = [];
  for (let e = 0; e < EXAMPLES; ++e) {
    const file = path.join(tmp, `ex_${String(e).padStart(3, '0')}.ply`);
    writePly(file, face(e + 1));
    files.push(file);
  }
  execFileSync(cli, ['build', ...files, '--out', model, '--components', String(EXAMPLES - 1),
    '--sigma2', '1e-8', '--sigma2-texture', '1e-4'], { stdio: 'inherit' });
  // A held-out face with a round hole over a quarter of it.
  const held = face(EXAMPLES + 17);
  const valid = new Uint8Array(GRID * GRID);
  for (let j = 0; j < GRID; ++j) {
    for (let i = 0; i < GRID; ++i) {
      const u = (2 * i) / (GRID - 1) - 1, v = (2 * j) / (GRID - 1) - 1;
      valid[j * GRID + i] = (u - 0.3) ** 2 + (v - 0.2) ** 2 > 0.28 ? 1 : 0;
    }
  }
  writePly(example, held, valid);
  fs.rmSync(tmp, { recursive: true, force: true });
  return { model, example };
}

if (process.argv[1] && path.resolve(process.argv[1]) === path.resolve(new URL(import.meta.url).pathname)) {
  const out = process.argv[2];
  if (!out) { console.error('usage: node tests/web/big-model.mjs OUT_DIR'); process.exit(2); }
  fs.mkdirSync(out, { recursive: true });
  console.log(makeBigModel(out));
}
