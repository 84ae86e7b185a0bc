// node tools/bench/measure_brush_real.mjs MODEL.glb SCAN...
//
// The page's brush on real scans, through the same wasm calls the page's worker makes (README, "Run the
// page"): each scan is fitted (fitBegin / fitStep / fitFinish, the files beside it given as its related
// parts), its registration in the model's topology becomes the example, and every observed vertex within
// 25 mm of the model's nose tip (the mean face's vertex farthest along +Z, the direction the face looks)
// is brushed out. The hole error at σ² is the mean distance of the eq. 8 reconstruction's brushed vertices
// to the registration's own points there (the worker's holeError), at every position of the page's σ²
// slider (web/sigma2-scale.js). Prints, per scan, the brushed count and the hole error at σ² = 0, at the
// model's estimate, at its minimum (and where), at 10⁴ × the estimate and for the mean face, in mm
// (the model's unit is metres), and the stroke's cost: the eq. 8 set-up with the reconstruction and the
// completion, and the curve's reconstructions (ms, this process). A measuring program; nothing is asserted.
//
// Needs the node build of the wasm module (build/wasm-release/wasm, or RMORPH_WASM_BUILD).

import { readFileSync, readdirSync } from 'node:fs';
import { createRequire } from 'node:module';
import { basename, dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { createRmorph } from '../../wasm/rmorph.js';
import { Sigma2Scale } from '../../web/sigma2-scale.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmDir = process.env.RMORPH_WASM_BUILD ?? join(root, 'build', 'wasm-release', 'wasm');
const RADIUS_M = 0.025;

const [modelPath, ...scans] = process.argv.slice(2);
if (!modelPath || scans.length === 0) {
  console.error('usage: node tools/bench/measure_brush_real.mjs MODEL.glb SCAN...');
  process.exit(2);
}
const require = createRequire(import.meta.url);
const rm = await createRmorph(require(join(wasmDir, 'rmorph_node.js')),
  { wasmBinary: readFileSync(join(wasmDir, 'rmorph_node.wasm')) });
const model = rm.loadModel(new Uint8Array(readFileSync(modelPath)), basename(modelPath));
const n = model.info.vertices;
const mean = model.mean().positions;
let tip = 0;
for (let i = 1; i < n; ++i) if (mean[3 * i + 2] > mean[3 * tip + 2]) tip = i;
const nearTip = (i) => Math.hypot(mean[3 * i] - mean[3 * tip], mean[3 * i + 1] - mean[3 * tip + 1],
  mean[3 * i + 2] - mean[3 * tip + 2]) <= RADIUS_M;

const mm = (m) => (m * 1000).toFixed(2);
for (const scanPath of scans) {
  const name = basename(scanPath);
  // The files beside the scan, by their paths relative to its folder (a glTF's textures/…).
  const related = new Map();
  const walk = (dir, prefix) => {
    for (const e of readdirSync(dir, { withFileTypes: true })) {
      const rel = prefix + e.name;
      if (e.isDirectory()) walk(join(dir, e.name), rel + '/');
      else if (rel !== name) related.set(rel, new Uint8Array(readFileSync(join(dir, e.name))));
    }
  };
  walk(dirname(scanPath), '');
  let scan;
  try {
    scan = rm.readScan(new Uint8Array(readFileSync(scanPath)), name, related);
  } catch (e) {
    console.log(`${name}: ${e.message}`);
    continue;
  }
  const { iterations } = model.fitBegin(scan, name, {}, () => {});
  for (let i = 0; i < iterations; ++i) if (model.fitStep().done) break;
  const fit = model.fitFinish();
  const reg = fit.warped;
  const brushed = new Uint8Array(n);
  const shown = { ...reg, valid: Uint8Array.from(reg.valid) };
  let count = 0;
  for (let i = 0; i < n; ++i) {
    if (reg.valid[i] && nearTip(i)) {
      brushed[i] = 1;
      shown.valid[i] = 0;
      ++count;
    }
  }
  if (count === 0) {
    console.log(`${name}: no observed vertex within 25 mm of the nose tip`);
    continue;
  }
  // The stroke's cost as the page pays it: the eq. 8 set-up with the reconstruction and the completion,
  // then the reconstruction at every slider position for the curve.
  const t0 = performance.now();
  model.setExample(shown);
  model.reconstruct(model.info.sigma2Shape);
  model.complete(model.info.sigma2Shape);
  const setupMs = performance.now() - t0;
  const hole = (positions) => {
    let sum = 0;
    for (let i = 0; i < n; ++i) {
      if (!brushed[i]) continue;
      sum += Math.hypot(positions[3 * i] - reg.positions[3 * i], positions[3 * i + 1] - reg.positions[3 * i + 1],
        positions[3 * i + 2] - reg.positions[3 * i + 2]);
    }
    return sum / count;
  };
  const scale = new Sigma2Scale(model.info.sigma2Shape);
  let best = { error: Infinity, position: -1 };
  const at = [];
  const t1 = performance.now();
  for (let p = 0; p <= scale.max; ++p) {
    const e = hole(model.reconstruct(scale.sigma2At(p)).positions);
    at.push(e);
    if (e < best.error) best = { error: e, position: p };
  }
  const curveMs = performance.now() - t1;
  const estimate = at[scale.defaultPosition];
  console.log(`${name}: brushed ${count} vertices; hole error σ² = 0 ${mm(at[0])} mm, estimate ${mm(estimate)} mm, ` +
    `minimum ${mm(best.error)} mm at position ${best.position} (estimate at ${scale.defaultPosition}), ` +
    `10⁴ × estimate ${mm(at[scale.max])} mm, mean face ${mm(hole(mean))} mm; ` +
    `set-up ${setupMs.toFixed(0)} ms, curve ${curveMs.toFixed(0)} ms`);
}
model.delete();
