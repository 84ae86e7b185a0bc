// Node tests of the page's statismo path: web/statismo.js reads an .h5 with h5wasm (npm, as the page
// does) and the wasm module converts it (rm.loadStatismo, the core's io::model_from_statismo, which the
// native `rmorph import` runs too). The default model exported by the native `rmorph export`
// (build/native-release/assets/default_model.h5) must give the default model back; every broken file of
// tests/data/statismo must give one Error naming the file; the scalismo-faces models of
// ../shared/data/statismo (a user's clone has none: skipped, visibly) must keep their parts.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, readdirSync, readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, join } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

import { createRmorph } from '../../wasm/rmorph.js';
import { readStatismo } from '../../web/statismo.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmDir = process.env.RMORPH_WASM_BUILD ?? join(root, 'build', 'wasm-release', 'wasm');
const assets = process.env.RMORPH_ASSETS ?? join(root, 'build', 'native-release', 'assets');
const require = createRequire(import.meta.url);
const factory = require(join(wasmDir, 'rmorph_node.js'));
const rm = await createRmorph(factory, { wasmBinary: readFileSync(join(wasmDir, 'rmorph_node.wasm')) });
const url = pathToFileURL(join(root, 'node_modules', 'h5wasm', 'dist', 'esm', 'hdf5_hl.js')).href;
const read = (file, name) => readStatismo(new Uint8Array(readFileSync(file)), name, { url });

test('the default model exported as statismo 0.9 opens as the default model', async () => {
  const glb = rm.loadModel(new Uint8Array(readFileSync(join(assets, 'default_model.glb'))), 'default_model.glb');
  const h5 = rm.loadStatismo(await read(join(assets, 'default_model.h5'), 'default_model.h5'), 'default_model.h5');
  try {
    const a = glb.info, b = h5.info;
    assert.equal(b.vertices, a.vertices);
    assert.equal(b.triangles, a.triangles);
    assert.equal(b.shapeComponents, a.shapeComponents);
    assert.equal(b.textureComponents, a.textureComponents);
    assert.equal(b.expressionComponents, 0);
    assert.equal(b.unit, a.unit, 'the unit rmorph wrote is read back');
    assert.ok(Math.abs(b.sigma2Shape - a.sigma2Shape) <= 1e-6 * a.sigma2Shape, `${b.sigma2Shape} vs ${a.sigma2Shape}`);
    for (let i = 0; i < a.shapeStddev.length; ++i) {
      assert.ok(Math.abs(b.shapeStddev[i] - a.shapeStddev[i]) <= 1e-5 * a.shapeStddev[0], `w[${i}]`);
    }
    const ma = glb.mean().positions, mb = h5.mean().positions;
    let worst = 0;
    for (let i = 0; i < ma.length; ++i) worst = Math.max(worst, Math.abs(ma[i] - mb[i]));
    assert.ok(worst < 1e-6, `mean differs by ${worst} m`);
    // The σ² slider's reconstruction of the default example agrees (eq. 8 in both).
    const ex = rm.readPly(new Uint8Array(readFileSync(join(assets, 'default_example.ply'))), 'default_example.ply');
    glb.setExample(ex);
    h5.setExample(ex);
    const s2 = a.sigma2Shape;
    const ra = glb.reconstruct(s2, a.sigma2Texture).positions, rb = h5.reconstruct(s2, a.sigma2Texture).positions;
    worst = 0;
    for (let i = 0; i < ra.length; ++i) worst = Math.max(worst, Math.abs(ra[i] - rb[i]));
    assert.ok(worst < 1e-5, `reconstructions differ by ${worst} m`);
  } finally {
    glb.delete();
    h5.delete();
  }
});

test('broken statismo files give one Error naming the file, never a crash', async () => {
  const dir = join(root, 'tests', 'data', 'statismo');
  const bad = readdirSync(dir).filter((f) => f.startsWith('bad_') && f.endsWith('.h5'));
  assert.ok(bad.length >= 8, `${bad.length} broken files`);
  for (const f of bad) {
    await assert.rejects(async () => {
      const content = await read(join(dir, f), f);
      rm.loadStatismo(content, f).delete();
    }, (error) => {
      assert.match(error.message, new RegExp(`^${f.replace('.', '\\.')}: `), error.message);
      assert.ok(!error.message.includes('\n'), error.message);
      return true;
    }, f);
  }
  // The module still works after them.
  const good = rm.loadStatismo(await read(join(dir, 'good.h5'), 'good.h5'), 'good.h5');
  assert.equal(good.info.vertices, 48);
  assert.equal(good.info.landmarks, 1);
  good.delete();
});

test('the scalismo-faces test models keep their parts', async (t) => {
  const file = join(root, '..', 'shared', 'data', 'statismo', 'random-momo.h5');
  if (!existsSync(file)) {
    t.skip(`skipped: ${file} is absent (../shared/data/statismo)`);
    return;
  }
  const m = rm.loadStatismo(await read(file, 'random-momo.h5'), 'random-momo.h5');
  try {
    assert.equal(m.info.vertices, 25);
    assert.equal(m.info.shapeComponents, 10);
    assert.equal(m.info.textureComponents, 10);
    assert.equal(m.info.expressionComponents, 10);
    assert.equal(m.info.landmarks, 5);
    assert.ok(Math.abs(m.info.sigma2Shape - 0.1) < 1e-6);
  } finally {
    m.delete();
  }
});
