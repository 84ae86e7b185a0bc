// Node tests of the page's exports (issue 20, item 4) through the wasm module: exportMesh in the model's
// frame and in a fitted scan's frame (GLB, PLY, OBJ), the completion in the scan's frame lying on the
// scan, and compressDracoGlb (wasm/draco_gltf.js, npm draco3d's encoder) giving a GLB the Khronos
// validator accepts and rmorph reads back within Draco's quantization.
//
// Needs the native CLI for `rmorph synth` (RMORPH_CLI) and the assets (RMORPH_ASSETS), as fit.test.mjs.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import validator from 'gltf-validator';
import draco3d from 'draco3d';

import { createRmorph } from '../../wasm/rmorph.js';
import { compressDracoGlb } from '../../wasm/draco_gltf.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmDir = process.env.RMORPH_WASM_BUILD ?? join(root, 'build', 'wasm-release', 'wasm');
const assets = process.env.RMORPH_ASSETS ?? join(root, 'build', 'native-release', 'assets');
const cli = process.env.RMORPH_CLI ?? join(root, 'build', 'native-release', 'tools', 'rmorph');
const require = createRequire(import.meta.url);
const factory = require(join(wasmDir, 'rmorph_node.js'));
const rm = await createRmorph(factory, { wasmBinary: readFileSync(join(wasmDir, 'rmorph_node.wasm')) });
rm.setDracoDecoder(await draco3d.createDecoderModule({}));
const encoder = await draco3d.createEncoderModule({});

assert.ok(existsSync(cli), `${cli} is missing: build the native CLI (target rmorph) or set RMORPH_CLI`);
const dir = mkdtempSync(join(tmpdir(), 'rmorph-export-test-'));
process.on('exit', () => rmSync(dir, { recursive: true, force: true }));
// A generated scan in mm, in its own tessellation and pose (turned up to 10°), with 0.2 mm of noise.
execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '5', '--vertices', '15000:15000',
  '--missing', '0.25', '--unit', 'mm', '--source', 'ict', '--rotate', '10']);
const scanBytes = new Uint8Array(readFileSync(join(dir, 'scan_0000.ply')));
const modelBytes = new Uint8Array(readFileSync(join(assets, 'default_model.glb')));

function fitScan(model, scan) {
  const { iterations } = model.fitBegin(scan, 'scan_0000.ply', {}, () => {});
  for (let i = 0; i < iterations; ++i) if (model.fitStep().done) break;
  return model.fitFinish();
}

/** Distance of each of `points` (3·p) to its nearest vertex of `positions` (3·m), by a uniform grid of `cell`. */
function nearestDistances(points, positions, cell) {
  const grid = new Map();
  const key = (x, y, z) => `${Math.floor(x / cell)},${Math.floor(y / cell)},${Math.floor(z / cell)}`;
  for (let i = 0; i < positions.length; i += 3) {
    const k = key(positions[i], positions[i + 1], positions[i + 2]);
    if (!grid.has(k)) grid.set(k, []);
    grid.get(k).push(i);
  }
  const out = [];
  for (let j = 0; j < points.length; j += 3) {
    const [x, y, z] = [points[j], points[j + 1], points[j + 2]];
    const [cx, cy, cz] = [Math.floor(x / cell), Math.floor(y / cell), Math.floor(z / cell)];
    let best = Infinity;
    for (let dx = -1; dx <= 1; ++dx) for (let dy = -1; dy <= 1; ++dy) for (let dz = -1; dz <= 1; ++dz) {
      for (const i of grid.get(`${cx + dx},${cy + dy},${cz + dz}`) ?? []) {
        const d = Math.hypot(positions[i] - x, positions[i + 1] - y, positions[i + 2] - z);
        if (d < best) best = d;
      }
    }
    out.push(best);
  }
  return out;
}

/** Distance from p to triangle (a, b, c) (Ericson, Real-Time Collision Detection 5.1.5). */
function pointTriangle(p, a, b, c) {
  const sub = (u, v) => [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
  const dot = (u, v) => u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
  const at = (u, s, v, t2) => [a[0] + s * u[0] + t2 * v[0], a[1] + s * u[1] + t2 * v[1], a[2] + s * u[2] + t2 * v[2]];
  const ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const d1 = dot(ab, ap), d2 = dot(ac, ap);
  let q;
  if (d1 <= 0 && d2 <= 0) q = a;
  else {
    const bp = sub(p, b), d3 = dot(ab, bp), d4 = dot(ac, bp);
    const cp = sub(p, c), d5 = dot(ab, cp), d6 = dot(ac, cp);
    const vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
    if (d3 >= 0 && d4 <= d3) q = b;
    else if (d6 >= 0 && d5 <= d6) q = c;
    else if (vc <= 0 && d1 >= 0 && d3 <= 0) q = at(ab, d1 / (d1 - d3), ac, 0);
    else if (vb <= 0 && d2 >= 0 && d6 <= 0) q = at(ab, 0, ac, d2 / (d2 - d6));
    else if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
      const w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
      q = [b[0] + w * (c[0] - b[0]), b[1] + w * (c[1] - b[1]), b[2] + w * (c[2] - b[2])];
    } else {
      const den = 1 / (va + vb + vc);
      q = at(ab, vb * den, ac, vc * den);
    }
  }
  return Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]);
}

/**
 * Distance of each of `points` to the surface of `mesh`: the nearest of the triangles around the scan
 * vertices within `cell` of the point (a uniform grid of vertices; `cell` well above an edge length).
 */
function surfaceDistances(points, mesh, cell) {
  const p = mesh.positions, t = mesh.triangles;
  const around = Array.from({ length: p.length / 3 }, () => []);
  for (let f = 0; f < t.length; f += 3) for (let e = 0; e < 3; ++e) around[t[f + e]].push(f);
  const grid = new Map();
  const key = (x, y, z) => `${Math.floor(x / cell)},${Math.floor(y / cell)},${Math.floor(z / cell)}`;
  for (let i = 0; i < p.length; i += 3) {
    const k = key(p[i], p[i + 1], p[i + 2]);
    if (!grid.has(k)) grid.set(k, []);
    grid.get(k).push(i / 3);
  }
  const vtx = (i) => [p[3 * i], p[3 * i + 1], p[3 * i + 2]];
  const out = [];
  for (let j = 0; j < points.length; j += 3) {
    const q = [points[j], points[j + 1], points[j + 2]];
    const [cx, cy, cz] = q.map((v) => Math.floor(v / cell));
    const faces = new Set();
    for (let dx = -1; dx <= 1; ++dx) for (let dy = -1; dy <= 1; ++dy) for (let dz = -1; dz <= 1; ++dz) {
      for (const i of grid.get(`${cx + dx},${cy + dy},${cz + dz}`) ?? []) for (const f of around[i]) faces.add(f);
    }
    let best = Infinity;
    for (const f of faces) best = Math.min(best, pointTriangle(q, vtx(t[f]), vtx(t[f + 1]), vtx(t[f + 2])));
    out.push(best);
  }
  return out;
}

const quantile = (xs, q) => { const s = [...xs].sort((a, b) => a - b); return s[Math.min(s.length - 1, Math.floor(q * s.length))]; };

/** The scan's mean edge length (its own unit). */
function meanEdge(mesh) {
  const p = mesh.positions, t = mesh.triangles;
  let sum = 0;
  for (let f = 0; f < t.length; f += 3) {
    for (let e = 0; e < 3; ++e) {
      const a = 3 * t[f + e], b = 3 * t[f + ((e + 1) % 3)];
      sum += Math.hypot(p[a] - p[b], p[a + 1] - p[b + 1], p[a + 2] - p[b + 2]);
    }
  }
  return sum / t.length;
}

test('a completion exported in the scan frame lies on the scan, in GLB, PLY and OBJ alike', (t) => {
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const scan = rm.readScan(scanBytes, 'scan_0000.ply');
  const out = fitScan(model, scan);
  assert.ok(out.pose && out.pose.rotation.length === 9 && out.pose.translation.length === 3, 'fitFinish gives the pose');
  const sigma2 = model.info.sigma2Shape;
  const { mesh, observed } = model.complete(sigma2);
  const edge = meanEdge(scan);

  const observedPoints = (positions) => {
    const pts = [];
    for (let i = 0; i < observed.length; ++i) if (observed[i]) pts.push(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]);
    return pts;
  };
  const ply = rm.readScan(model.exportMesh(mesh, 'ply', out.pose), 'completion.ply');
  const d = surfaceDistances(observedPoints(ply.positions), scan, 2 * edge);
  // The observed part is the scan's own surface (the warped example is made of closest points on its
  // triangles, carried back by the pose): on it to float32 precision, far inside the 0.2 mm noise.
  assert.ok(Math.max(...d) < 0.01, `up to ${Math.max(...d)} mm from the scan's surface`);
  t.diagnostic(`observed part to the scan's surface: median ${quantile(d, 0.5).toFixed(4)} mm, 95 % ` +
    `${quantile(d, 0.95).toFixed(4)} mm, max ${Math.max(...d).toExponential(2)} mm (${d.length} vertices; scan edge ${edge.toFixed(2)} mm)`);
  // In the model's frame (metres, the model's pose) it does not: the frame matters.
  const inModel = rm.readScan(model.exportMesh(mesh, 'ply', null), 'completion-model.ply');
  const far = nearestDistances(observedPoints(inModel.positions), scan.positions, 2 * edge);
  assert.ok(quantile(far, 0.5) > 10 * edge, 'the model-frame export is elsewhere');

  // GLB (metres: the scan's unit the pose implies is mm) and OBJ give the same points.
  const glb = rm.readScan(model.exportMesh(mesh, 'glb', out.pose), 'completion.glb');
  const obj = rm.readScan(model.exportMesh(mesh, 'obj', out.pose), 'completion.obj');
  assert.equal(glb.positions.length, ply.positions.length);
  let dGlb = 0, dObj = 0;
  for (let i = 0; i < ply.positions.length; ++i) {
    dGlb = Math.max(dGlb, Math.abs(glb.positions[i] * 1000 - ply.positions[i]));
    dObj = Math.max(dObj, Math.abs(obj.positions[i] - ply.positions[i]));
  }
  assert.ok(dGlb < 1e-3, `GLB in metres = PLY in mm × 1e-3 (max diff ${dGlb} mm)`);
  assert.ok(dObj < 1e-3, `OBJ = PLY (max diff ${dObj} mm)`);
  assert.throws(() => model.exportMesh(mesh, 'stl', null), /unknown export format 'stl'/);
  assert.throws(() => model.exportMesh(mesh, 'ply', { scale: 0, rotation: out.pose.rotation, translation: out.pose.translation }),
    /pose must be/);
  model.delete();
});

test('a Draco-compressed export passes the validator and reads back within its quantization', async (t) => {
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const plain = model.exportMesh(model.mean(), 'glb', null);
  const compressed = compressDracoGlb(encoder, plain, 'mean.glb');
  const report = await validator.validateBytes(compressed);
  assert.equal(report.issues.numErrors, 0, JSON.stringify(report.issues.messages.filter((m) => m.severity === 0).slice(0, 3)));
  assert.ok(compressed.length < 0.5 * plain.length, `${compressed.length} B vs ${plain.length} B plain`);
  const a = rm.readScan(plain, 'mean.glb'), b = rm.readScan(compressed, 'mean-draco.glb');
  assert.equal(b.positions.length, a.positions.length, 'sequential encoding keeps the vertices');
  assert.deepEqual(Array.from(b.triangles), Array.from(a.triangles));
  let range = 0, dPos = 0, dCol = 0;
  for (let i = 0; i < a.positions.length; ++i) {
    range = Math.max(range, Math.abs(a.positions[i]));
    dPos = Math.max(dPos, Math.abs(a.positions[i] - b.positions[i]));
    dCol = Math.max(dCol, Math.abs(a.colors[i] - b.colors[i]));
  }
  t.diagnostic(`${plain.length} B plain, ${compressed.length} B Draco; max position change ${dPos.toExponential(2)} m, colour ${dCol.toExponential(2)}`);
  // 16 bits over the bounding box's largest side (< 2·range), 10 bits for colours in [0, 1].
  assert.ok(dPos <= 2 * range / 2 ** 16, `positions within Draco's 16-bit step (${dPos} m)`);
  assert.ok(dCol <= 2 / 2 ** 10, `colours within the 10-bit step (${dCol})`);
  model.delete();
});
