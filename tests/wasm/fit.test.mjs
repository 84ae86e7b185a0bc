// Node tests of the page's fitting and exploring bindings (wasm/model_handle.cpp through wasm/rmorph.js):
// fitBegin / fitStep / fitFinish on a generated scan (`rmorph synth`: its own tessellation, holes, mm,
// turned), the scan mapped into the model frame, the warped example, coefficients, caricature,
// completion and the slider's fast path; and the CLI's `fit --complete` against the page's completion.
//
// Needs the native CLI for `rmorph synth` (RMORPH_CLI, default build/native-release/tools/rmorph) and the
// assets (RMORPH_ASSETS, default build/native-release/assets).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

import { createRmorph } from '../../wasm/rmorph.js';
import { boxObj } from './shapes.mjs';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmDir = process.env.RMORPH_WASM_BUILD ?? join(root, 'build', 'wasm-release', 'wasm');
const assets = process.env.RMORPH_ASSETS ?? join(root, 'build', 'native-release', 'assets');
const cli = process.env.RMORPH_CLI ?? join(root, 'build', 'native-release', 'tools', 'rmorph');
const require = createRequire(import.meta.url);
const factory = require(join(wasmDir, 'rmorph_node.js'));
const rm = await createRmorph(factory, { wasmBinary: readFileSync(join(wasmDir, 'rmorph_node.wasm')) });

assert.ok(existsSync(cli), `${cli} is missing: build the native CLI (target rmorph) or set RMORPH_CLI`);
const dir = mkdtempSync(join(tmpdir(), 'rmorph-fit-test-'));
process.on('exit', () => rmSync(dir, { recursive: true, force: true }));
// A scan of the default model's own class (ICT-FaceKit faces; the project's packed copy when ../shared is
// absent), in mm.
execFileSync(cli, ['synth', '--out', dir, '--count', '1', '--seed', '11', '--vertices', '15000:15000',
  '--missing', '0.25', '--unit', 'mm', '--source', 'ict']);
const scanBytes = new Uint8Array(readFileSync(join(dir, 'scan_0000.ply')));
const modelBytes = new Uint8Array(readFileSync(join(assets, 'default_model.glb')));

function fitScan(model, scan, name = 'scan_0000.ply') {
  const phases = [];
  const { iterations } = model.fitBegin(scan, name, {}, (phase, fraction) => phases.push([phase, fraction]));
  const steps = [];
  for (let i = 0; i < iterations; ++i) {
    const s = model.fitStep();
    steps.push(s);
    if (s.done) break;
  }
  return { out: model.fitFinish(), phases, steps, iterations };
}

test('a generated scan (own tessellation, holes, mm) fits; the outputs are in the model frame and unit', () => {
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const n = model.info.vertices;
  const scan = rm.readScan(scanBytes, 'scan_0000.ply');
  const m = scan.positions.length / 3;
  assert.notEqual(m, n, 'the scan is not in the model topology');
  const { out, phases, steps, iterations } = fitScan(model, scan);

  assert.ok(phases.length > 0 && phases.every(([p]) => typeof p === 'string'), 'the alignment reported progress');
  assert.equal(steps.length, iterations);
  assert.deepEqual(steps.map((s) => s.iteration), steps.map((_, i) => i + 1));
  assert.equal(steps.at(-1).done, true);

  assert.equal(out.approximation.positions.length, 3 * n);
  assert.equal(out.warped.positions.length, 3 * n);
  assert.equal(out.distance.length, n);
  assert.equal(out.scan.length, 3 * m);
  assert.equal(out.alpha.length, model.info.shapeComponents);
  // The scan is in mm and the model in m: the model → scan similarity scales by about 1000.
  assert.ok(Math.abs(out.poseScale / 1000 - 1) < 0.05, `pose scale ${out.poseScale}`);
  assert.ok(out.matchedFraction > 0.5 && out.matchedFraction <= 1, `matched ${out.matchedFraction}`);
  // Noise is 0.2 mm along the normal: the approximation lies within a few noise levels of the scan.
  assert.ok(out.observedRms > 0 && out.observedRms < 1.5e-3, `observed RMS ${out.observedRms} m`);
  assert.deepEqual(out.warnings, [], 'a good fit has no warnings');
  assert.equal(out.scanInsideOut, false);

  // The warped example's valid mask agrees with the distances: matched ⇔ distance ≥ 0.
  let matched = 0;
  for (let i = 0; i < n; ++i) {
    const ok = out.warped.valid[i] === 1;
    assert.equal(ok, out.distance[i] >= 0, `vertex ${i}`);
    if (ok) ++matched;
  }
  assert.ok(Math.abs(matched / n - out.matchedFraction) < 1e-9);

  // Independent check of the frames: for matched approximation vertices, the nearest vertex of the scan
  // mapped into the model frame is at least the reported closest-surface distance away (minus float
  // rounding) and not much farther (the scan's edges are ~2 mm, so a vertex is within ~2 mm of any
  // surface point).
  const a = out.approximation.positions, s = out.scan;
  let checked = 0;
  for (let i = 0; i < n; i += 97) {
    if (out.distance[i] < 0) continue;
    let best = Infinity;
    for (let j = 0; j < m; ++j) {
      const dx = a[3 * i] - s[3 * j], dy = a[3 * i + 1] - s[3 * j + 1], dz = a[3 * i + 2] - s[3 * j + 2];
      best = Math.min(best, dx * dx + dy * dy + dz * dz);
    }
    best = Math.sqrt(best);
    assert.ok(best >= out.distance[i] - 1e-6, `vertex ${i}: nearest scan vertex ${best} < surface distance ${out.distance[i]}`);
    assert.ok(best <= out.distance[i] + 3e-3, `vertex ${i}: nearest scan vertex ${best} vs ${out.distance[i]}`);
    ++checked;
  }
  assert.ok(checked > 40);

  // The warped scan is now the example: eq. 8 at the model σ² fits its observed part about as well.
  const rms = model.observedRms(model.info.sigma2Shape);
  assert.ok(rms > 0 && rms < 2e-3, `observed RMS of the reconstruction ${rms}`);
  model.delete();
});

test('a box is refused as not a face; a face of the model class fits with coefficients near N(0, I)', () => {
  // The mean squared shape coefficient (FitOptions::refuse_mean_alpha2, refused above 16): a generated
  // ICT face, the default model's own class, gives about 1; the box 200 × 250 × 200 mm about 20.
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const box = rm.readScan(new TextEncoder().encode(boxObj()), 'box.obj');
  assert.throws(() => fitScan(model, box, 'box.obj'), /box\.obj: does not look like a face/);
  const { out } = fitScan(model, rm.readScan(scanBytes, 'scan_0000.ply'));
  const meanAlpha2 = out.alpha.reduce((a, x) => a + x * x, 0) / out.alpha.length;
  assert.ok(meanAlpha2 < 4, `mean α² ${meanAlpha2}`);
  model.delete();
});

test('errors are thrown with messages: no fit in progress, a scan with no triangles', () => {
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  assert.throws(() => model.fitStep(), /no fit is in progress/);
  assert.throws(() => model.fitFinish(), /no fit is in progress/);
  const points = { positions: new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0]), colors: null, triangles: new Uint32Array(0), valid: null };
  assert.throws(() => model.fitBegin(points, 'points.ply'), /points\.ply/);
  model.delete();
});

test('coefficients, caricature and the fast path agree with reconstruct(); completion keeps observed vertices', () => {
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const example = rm.readPly(new Uint8Array(readFileSync(join(assets, 'default_example.ply'))), 'default_example.ply');
  model.setExample(example);
  const s2 = model.info.sigma2Shape;
  const full = model.reconstruct(s2);
  const fast = model.reconstructArrays(s2);
  assert.deepEqual(Array.from(fast.positions), Array.from(full.positions));
  assert.deepEqual(Array.from(fast.colors), Array.from(full.colors));
  const shapeOnly = model.reconstructArrays(s2, model.info.sigma2Texture, false);
  assert.equal(shapeOnly.colors, null);
  assert.deepEqual(Array.from(shapeOnly.positions), Array.from(full.positions));
  // The module hands out views of its own buffers; what reconstructArrays returns must be copies that a
  // later call does not overwrite, or the caller's `into` arrays, filled.
  const other = model.reconstructArrays(s2 * 1e3, model.info.sigma2Texture, false);
  const otherPositions = Array.from(other.positions), otherNormals = Array.from(other.normals);
  model.reconstructArrays(s2, model.info.sigma2Texture, false);
  assert.deepEqual(Array.from(other.positions), otherPositions);
  assert.deepEqual(Array.from(other.normals), otherNormals);
  assert.ok(otherPositions.some((v, i) => v !== full.positions[i]), 'another σ², other positions');
  const into = { positions: new Float32Array(full.positions.length), normals: new Float32Array(full.positions.length) };
  const filled = model.reconstructArrays(s2, model.info.sigma2Texture, false, into);
  assert.equal(filled.positions, into.positions);
  assert.equal(filled.normals, into.normals);
  assert.deepEqual(Array.from(filled.positions), Array.from(full.positions));
  assert.deepEqual(Array.from(filled.normals), Array.from(fast.normals));
  const wrongSize = model.reconstructArrays(s2, model.info.sigma2Texture, false, { positions: new Float32Array(3) });
  assert.equal(wrongSize.positions.length, full.positions.length, 'a target of the wrong length is not used');
  // Normals: unit length, and pointing out of the face (+Z) at the nose-tip-ish front vertex.
  const nrm = fast.normals;
  assert.equal(nrm.length, full.positions.length);
  for (let i = 0; i < nrm.length; i += 3 * 101) {
    const l = Math.hypot(nrm[i], nrm[i + 1], nrm[i + 2]);
    assert.ok(Math.abs(l - 1) < 1e-4, `normal ${i / 3} has length ${l}`);
  }
  let front = 0;
  for (let i = 1; i < full.positions.length / 3; ++i) if (full.positions[3 * i + 2] > full.positions[3 * front + 2]) front = i;
  assert.ok(nrm[3 * front + 2] > 0.5, `normal at the front vertex ${Array.from(nrm.subarray(3 * front, 3 * front + 3))}`);

  const { alpha, beta } = model.coefficients(s2);
  assert.equal(alpha.length, model.info.shapeComponents);
  const one = model.caricature(alpha, beta, 1);
  let d = 0;
  for (let i = 0; i < one.positions.length; ++i) d = Math.max(d, Math.abs(one.positions[i] - full.positions[i]));
  assert.ok(d < 1e-6, `caricature(α, β, 1) vs reconstruct: ${d} m`);
  // Linearity of eq. 10: instance(2α) − s̄ = 2 (instance(α) − s̄).
  const mean = model.mean();
  const two = model.caricature(alpha, beta, 2);
  d = 0;
  for (let i = 0; i < two.positions.length; ++i) {
    d = Math.max(d, Math.abs((two.positions[i] - mean.positions[i]) - 2 * (one.positions[i] - mean.positions[i])));
  }
  assert.ok(d < 1e-6, `caricature ×2 linearity: ${d} m`);
  assert.throws(() => model.caricature(new Float64Array(model.info.shapeComponents + 1), null, 1), /more coefficients/);

  const c = model.complete(s2);
  assert.equal(c.observed.length, example.valid.length);
  let observed = 0;
  for (let i = 0; i < example.valid.length; ++i) {
    assert.equal(c.observed[i], example.valid[i]);
    if (!example.valid[i]) continue;
    ++observed;
    for (let k = 0; k < 3; ++k) assert.equal(c.mesh.positions[3 * i + k], example.positions[3 * i + k]);
  }
  assert.ok(observed > 0 && observed < example.valid.length);
  model.delete();
});

test('the CLI and the page complete the same scan the same way (fit --complete, and fit then complete(σ²))', () => {
  const out = join(dir, 'done.glb'), report = join(dir, 'done.json');
  execFileSync(cli, ['fit', '--model', join(assets, 'default_model.glb'), join(dir, 'scan_0000.ply'), '--out', out,
    '--complete', '--report', report], { stdio: 'pipe' });
  const r = JSON.parse(readFileSync(report, 'utf8'));
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const n = model.info.vertices;
  const written = rm.readScan(new Uint8Array(readFileSync(out)), 'done.glb');  // the scan's frame, metres
  assert.equal(written.positions.length, 3 * n);
  // Back into the model frame: x_scan = (metres / scan_meters_per_unit) = s·R·x_model + t.
  const { scale, rotation: R, translation: t } = r.pose;
  const cliModel = new Float64Array(3 * n);
  for (let i = 0; i < n; ++i) {
    const d = [0, 1, 2].map((k) => written.positions[3 * i + k] / r.scan_meters_per_unit - t[k]);
    for (let k = 0; k < 3; ++k) cliModel[3 * i + k] = (R[k] * d[0] + R[3 + k] * d[1] + R[6 + k] * d[2]) / scale;
  }
  const { out: fitted } = fitScan(model, rm.readScan(scanBytes, 'scan_0000.ply'));
  model.setExample(fitted.warped);
  const page = model.complete(r.sigma2_shape).mesh.positions;
  let worst = 0, sum = 0;
  for (let i = 0; i < 3 * n; ++i) {
    const e = Math.abs(page[i] - cliModel[i]);
    worst = Math.max(worst, e);
    sum += e;
  }
  let alphaDiff = 0;
  for (let i = 0; i < r.alpha.length; ++i) alphaDiff = Math.max(alphaDiff, Math.abs(r.alpha[i] - fitted.alpha[i]));
  console.log(`completion, CLI vs page: worst ${(worst * 1e3).toFixed(6)} mm, mean ${(sum / (3 * n) * 1e3).toFixed(6)} mm; ` +
              `fitted alpha differs by ${alphaDiff.toExponential(2)}; matched ${r.matched_fraction} vs ${fitted.matchedFraction}`);
  // Measured: 1.5e-7 m at worst (float32 positions through the scan frame and back), the fits' α within
  // 1e-13 of each other; before the CLI blended the reconstruction, its completion was the approximation's.
  assert.ok(worst < 1e-6, `worst coordinate difference ${worst} m`);
  model.delete();
});
