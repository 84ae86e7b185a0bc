// Node tests of the built wasm module (build/wasm-release/wasm/rmorph_node.js) through the JS layer
// (wasm/rmorph.js), and of the GLB files rmorph writes: Khronos glTF validator with zero errors, and
// three.js GLTFLoader reading the model's morph targets. The native build's `rmorph convert` step also
// leaves a coloured mesh GLB, a Draco mesh GLB and a Draco model GLB in its assets folder
// (tools/CMakeLists.txt): those must pass the validator with zero errors and zero warnings, and load in
// GLTFLoader with their colours and morph targets (Draco through three's DRACOLoader, decoding in
// process with npm draco3d since node has no Web Worker).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import validator from 'gltf-validator';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { DRACOLoader } from 'three/examples/jsm/loaders/DRACOLoader.js';
import { MeshoptDecoder } from 'three/examples/jsm/libs/meshopt_decoder.module.js';
import draco3d from 'draco3d';

import { createRmorph } from '../../wasm/rmorph.js';
import { decodeDracoMesh } from '../../wasm/draco_gltf.js';

const root = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const wasmDir = process.env.RMORPH_WASM_BUILD ?? join(root, 'build', 'wasm-release', 'wasm');
const assets = process.env.RMORPH_ASSETS ?? join(root, 'build', 'native-release', 'assets');
const require = createRequire(import.meta.url);
const factory = require(join(wasmDir, 'rmorph_node.js'));
// TOOLCHAIN.md trap 5: pass the binary ourselves so the 3.1.6 runtime does not fetch() a file path.
const rm = await createRmorph(factory, { wasmBinary: readFileSync(join(wasmDir, 'rmorph_node.wasm')) });

const modelBytes = new Uint8Array(readFileSync(join(assets, 'default_model.glb')));
const exampleBytes = new Uint8Array(readFileSync(join(assets, 'default_example.ply')));

async function validate(bytes) {
  const report = await validator.validateBytes(bytes);
  const errors = report.issues.messages.filter((m) => m.severity === 0);
  assert.equal(report.issues.numErrors, 0, JSON.stringify(errors.slice(0, 5)));
  return report;
}

function maxAbsDiff(a, b) {
  let d = 0;
  for (let i = 0; i < a.length; i++) d = Math.max(d, Math.abs(a[i] - b[i]));
  return d;
}

test('the default model loads with plausible statistics', () => {
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const { info } = model;
  assert.ok(info.vertices > 1000);
  assert.equal(info.unit, 'm');
  assert.ok(info.shapeComponents >= 10);
  assert.ok(info.sigma2Shape > 0);
  assert.equal(info.shapeStddev.length, info.shapeComponents);
  assert.ok(Math.abs(model.df(0) - info.shapeComponents) < 1e-9, 'df(0) = k (eq. 7)');
  let previous = model.df(0);
  for (let s2 = info.sigma2Shape * 1e-4; s2 < info.sigma2Shape * 1e4; s2 *= 3) {
    const df = model.df(s2);
    assert.ok(df < previous, `df must decrease: df(${s2}) = ${df} >= ${previous}`);
    previous = df;
  }
  const mean = model.mean();
  assert.equal(mean.positions.length, 3 * info.vertices);
  assert.equal(mean.colors.length, 3 * info.vertices);
  assert.equal(mean.triangles.length, 3 * info.triangles);
  model.delete();
  assert.throws(() => model.mean(), /deleted/);
});

test('a partial example is reconstructed; σ² trades fit for regularity', () => {
  const model = rm.loadModel(modelBytes, 'default_model.glb');
  const example = rm.readPly(exampleBytes, 'default_example.ply');
  assert.equal(example.positions.length, 3 * model.info.vertices);
  const missing = example.valid.reduce((n, v) => n + (v === 0 ? 1 : 0), 0);
  assert.ok(missing > model.info.vertices / 10, `the example has a hole (${missing} missing)`);
  model.setExample(example);
  const s2 = model.info.sigma2Shape;
  const atModel = model.reconstruct(s2);
  const plain = model.reconstruct(0);
  const heavy = model.reconstruct(s2 * 1e14);
  assert.equal(atModel.valid, null, 'every reconstructed vertex is valid');
  assert.ok(maxAbsDiff(atModel.positions, plain.positions) > 1e-6, 'σ² changes the reconstruction');
  assert.ok(maxAbsDiff(heavy.positions, model.mean().positions) < 1e-5, 'σ² → ∞ gives the mean');
  assert.ok(model.observedRms(0) < model.observedRms(s2));
  assert.ok(model.observedRms(s2) < model.observedRms(s2 * 1e4));
  // The observed part is reproduced to within a few σ (σ² is per coordinate; RMS is per vertex).
  assert.ok(model.observedRms(s2) < 5 * Math.sqrt(3 * s2), `observed RMS ${model.observedRms(s2)}`);
  model.delete();
});

test('bad input throws Errors that say what and where', () => {
  assert.throws(() => rm.loadModel(new Uint8Array(0), 'empty.glb'), /empty\.glb: .*empty/);
  assert.throws(() => rm.loadModel(exampleBytes, 'scan.ply'), /scan\.ply/);
  assert.throws(() => rm.loadModel(modelBytes.slice(0, 2000), 'cut.glb'), /cut\.glb/);
  assert.throws(() => rm.loadModel('not bytes'), TypeError);

  const truncated = exampleBytes.slice(0, Math.floor(exampleBytes.length / 2));
  assert.throws(() => rm.readPly(truncated, 'half.ply'), /half\.ply: .*truncated/i);
  assert.throws(() => rm.readPly(new Uint8Array(0), 'none.ply'), /none\.ply/);
  const nan = new TextEncoder().encode(
    'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n' +
    'element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n');
  assert.throws(() => rm.readPly(nan, 'nan.ply'), /nan\.ply: vertex 1 has a NaN coordinate/);
  const oob = new TextEncoder().encode(
    'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n' +
    'element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n');
  assert.throws(() => rm.readPly(oob, 'oob.ply'), /oob\.ply: .*7/);

  const model = rm.loadModel(modelBytes);
  assert.throws(() => model.reconstruct(1), /no example is set/);
  const triangle = new TextEncoder().encode(
    'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n' +
    'element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n');
  const small = rm.readPly(triangle, 'tri.ply');
  assert.throws(() => model.setExample(small), /3 vertices but the model has/);
  model.setExample(rm.readPly(exampleBytes));
  assert.throws(() => model.reconstruct(-1), RangeError);
  assert.throws(() => model.reconstruct(Number.NaN), RangeError);
  // A plain mesh GLB is not a model.
  const meshGlb = model.exportGlb(model.mean());
  assert.throws(() => rm.loadModel(meshGlb, 'mesh.glb'), /mesh\.glb: not an rmorph model/);
  model.delete();
});

test('GLBs pass the Khronos validator; three.js loads the model with its morph targets', async () => {
  const model = rm.loadModel(modelBytes);
  model.setExample(rm.readPly(exampleBytes));
  const exported = model.exportGlb(model.reconstruct(model.info.sigma2Shape));
  assert.deepEqual([...exported.slice(0, 4)], [0x67, 0x6c, 0x54, 0x46], 'GLB magic');
  await validate(exported);
  await validate(modelBytes);
  const roundTrip = model.modelGlb();
  await validate(roundTrip);
  const again = rm.loadModel(roundTrip, 'again.glb');
  assert.equal(again.info.shapeComponents, model.info.shapeComponents);
  assert.equal(again.info.sigma2Shape, model.info.sigma2Shape);

  // The default model's targets are compact (16-bit, KHR_mesh_quantization; EXT_meshopt_compression,
  // which the validator reports as unsupported and three.js decodes with its MeshoptDecoder).
  const header = JSON.parse(new TextDecoder().decode(modelBytes.subarray(20, 20 + new DataView(modelBytes.buffer, modelBytes.byteOffset).getUint32(12, true))));
  assert.deepEqual(header.extensionsRequired, ['KHR_mesh_quantization', 'EXT_meshopt_compression']);
  // The wasm build writes int16 targets without meshopt (no encoder there): the validator checks their data.
  const int16 = JSON.parse(new TextDecoder().decode(roundTrip.subarray(20, 20 + new DataView(roundTrip.buffer, roundTrip.byteOffset).getUint32(12, true))));
  assert.deepEqual(int16.extensionsRequired, ['KHR_mesh_quantization']);
  const buffer = modelBytes.buffer.slice(modelBytes.byteOffset, modelBytes.byteOffset + modelBytes.byteLength);
  await MeshoptDecoder.ready;
  const loader = new GLTFLoader();
  loader.setMeshoptDecoder(MeshoptDecoder);
  const gltf = await new Promise((resolve, reject) => loader.parse(buffer, '', resolve, reject));
  let mesh = null;
  gltf.scene.traverse((o) => { if (o.isMesh) mesh = o; });
  assert.ok(mesh, 'the scene has a mesh');
  const morph = mesh.geometry.morphAttributes;
  const { shapeComponents, textureComponents, vertices } = model.info;
  assert.equal(mesh.geometry.attributes.position.count, vertices);
  assert.equal(morph.position.length, shapeComponents + textureComponents);
  assert.ok(morph.color, 'texture components are COLOR_0 morph targets');
  assert.equal(mesh.morphTargetInfluences.length, shapeComponents + textureComponents);
  // three.js decodes target 0 to what the wasm reader read: decoded × target_scale = the first shape
  // component (metres; the model is in metres), e.g. its first vertex.
  const scale0 = header.asset.extras.rmorph.shape.target_scale[0];
  const t0 = morph.position[0];
  const mean = model.mean().positions;
  const alpha = new Float64Array(shapeComponents);
  alpha[0] = 1;
  const one = model.caricature(alpha, new Float64Array(0), 1).positions;
  assert.ok(t0.normalized, 'target 0 is normalized SHORT');
  for (const i of [0, 1, 2, 3 * 100 + 1, 3 * (vertices - 1) + 2]) {
    const item = Math.floor(i / 3), comp = i % 3;
    const threeValue = [t0.getX(item), t0.getY(item), t0.getZ(item)][comp] * scale0;  // getX denormalizes
    assert.ok(Math.abs(threeValue - (one[i] - mean[i])) < 1e-6, `target 0, coordinate ${i}: ${threeValue} vs ${one[i] - mean[i]}`);
  }
  model.delete();
  again.delete();
});

// ---- GLBs written by the native `rmorph convert` (mesh with colours, Draco mesh, Draco model)

const dracoModule = await draco3d.createDecoderModule({});

/** three's DRACOLoader with its worker replaced by an in-process draco3d decode (node has no Worker). */
class InProcessDRACOLoader extends DRACOLoader {
  preload() { return this; }  // the decoder files are not fetched: draco3d is already loaded
  decodeGeometry(buffer, taskConfig) {
    const attributes = {};
    const types = { Float32Array: 5126, Uint8Array: 5121, Uint16Array: 5123, Uint32Array: 5125, Int8Array: 5120, Int16Array: 5122 };
    for (const [name, id] of Object.entries(taskConfig.attributeIDs)) {
      attributes[name] = { id, componentType: types[taskConfig.attributeTypes[name]] };
    }
    const decoded = decodeDracoMesh(dracoModule, new Uint8Array(buffer), attributes);
    const geometry = this._createGeometry({
      index: { array: decoded.indices },
      attributes: Object.entries(decoded.attributes).map(([name, { array, itemSize }]) => (
        { name, array, itemSize, stride: itemSize, vertexColorSpace: taskConfig.vertexColorSpace })),
    });
    return Promise.resolve(geometry);
  }
}

async function validateClean(bytes, label) {
  const report = await validator.validateBytes(bytes);
  const bad = report.issues.messages.filter((m) => m.severity <= 1);
  assert.equal(report.issues.numErrors, 0, `${label}: ${JSON.stringify(bad.slice(0, 5))}`);
  assert.equal(report.issues.numWarnings, 0, `${label}: ${JSON.stringify(bad.slice(0, 5))}`);
  return report;
}

async function loadThree(bytes) {
  const loader = new GLTFLoader();
  loader.setDRACOLoader(new InProcessDRACOLoader());
  await MeshoptDecoder.ready;
  loader.setMeshoptDecoder(MeshoptDecoder);  // rmorph's model GLBs have compact (meshopt) targets
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  const gltf = await new Promise((resolve, reject) => loader.parse(buffer, '', resolve, reject));
  let mesh = null;
  gltf.scene.traverse((o) => { if (o.isMesh) mesh = o; });
  assert.ok(mesh, 'the scene has a mesh');
  return mesh;
}

test('rmorph-written mesh GLBs (plain and Draco) pass the validator and load with colours', async () => {
  const plain = new Uint8Array(readFileSync(join(assets, 'example_colors.glb')));
  const draco = new Uint8Array(readFileSync(join(assets, 'example_draco.glb')));
  await validateClean(plain, 'example_colors.glb');
  const report = await validateClean(draco, 'example_draco.glb');
  assert.ok(report.info.extensionsUsed.includes('KHR_draco_mesh_compression'));
  assert.ok(draco.byteLength < plain.byteLength / 2, `Draco ${draco.byteLength} B vs plain ${plain.byteLength} B`);
  const a = await loadThree(plain);
  const b = await loadThree(draco);
  assert.ok(a.geometry.attributes.color, 'COLOR_0 → color');
  assert.ok(b.geometry.attributes.color, 'Draco COLOR_0 → color');
  assert.equal(b.geometry.attributes.position.count, a.geometry.attributes.position.count);
  assert.equal(b.geometry.index.count, a.geometry.index.count);
  // Same bounding box within Draco's 14-bit quantization.
  a.geometry.computeBoundingBox();
  b.geometry.computeBoundingBox();
  const size = a.geometry.boundingBox.max.clone().sub(a.geometry.boundingBox.min);
  const tol = Math.max(size.x, size.y, size.z) / 16383;
  assert.ok(a.geometry.boundingBox.min.distanceTo(b.geometry.boundingBox.min) <= 2 * tol);
  assert.ok(a.geometry.boundingBox.max.distanceTo(b.geometry.boundingBox.max) <= 2 * tol);
});

test('a textured mesh GLB (rmorph convert of an OBJ + MTL + PNG) passes the validator with its texture', async () => {
  const bytes = new Uint8Array(readFileSync(join(assets, 'textured_quad.glb')));
  const report = await validateClean(bytes, 'textured_quad.glb');
  // One embedded PNG image used as a base colour texture; the quad's textured primitive and the grey face's.
  assert.equal(report.info.resources.filter((r) => r.pointer.startsWith('/images/')).length, 1);
  assert.ok(report.info.resources.some((r) => r.mimeType === 'image/png' && r.image && r.image.width === 2));
  assert.equal(report.info.drawCallCount, 2);
});

test('a Draco model GLB keeps its morph targets as plain accessors and loads them in three.js', async () => {
  const draco = new Uint8Array(readFileSync(join(assets, 'model_draco.glb')));
  await validateClean(draco, 'model_draco.glb');
  const mesh = await loadThree(draco);
  const plain = await loadThree(modelBytes);
  const morph = mesh.geometry.morphAttributes;
  assert.equal(morph.position.length, plain.geometry.morphAttributes.position.length);
  assert.equal(mesh.geometry.attributes.position.count, plain.geometry.attributes.position.count);
  // Sequential Draco encoding keeps the vertex order: the base positions match within quantization.
  const p = mesh.geometry.attributes.position.array;
  const q = plain.geometry.attributes.position.array;
  plain.geometry.computeBoundingBox();
  const size = plain.geometry.boundingBox.max.clone().sub(plain.geometry.boundingBox.min);
  assert.ok(maxAbsDiff(p, q) <= Math.max(size.x, size.y, size.z) / 16383, `max |Δ| ${maxAbsDiff(p, q)}`);
  // In wasm: refused with a clear message without a Draco decoder, read after the JS-side decode with one.
  assert.throws(() => rm.loadModel(draco, 'model_draco.glb'), /model_draco\.glb: .*Draco/);
  const withDraco = await createRmorph(factory, { wasmBinary: readFileSync(join(wasmDir, 'rmorph_node.wasm')) },
                                       { dracoDecoder: dracoModule });
  const model = withDraco.loadModel(draco, 'model_draco.glb');
  const reference = withDraco.loadModel(modelBytes, 'default_model.glb');
  assert.equal(model.info.shapeComponents, reference.info.shapeComponents);
  assert.equal(model.info.sigma2Shape, reference.info.sigma2Shape);
  assert.ok(maxAbsDiff(model.mean().positions, reference.mean().positions) <= Math.max(size.x, size.y, size.z) / 16383);
  model.delete();
  reference.delete();
});
