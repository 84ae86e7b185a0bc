// Reading a statismo / Basel Face Model .h5 in the page's worker: h5wasm (npm; the HDF5 C library compiled
// to wasm, loaded on first use) opens the file in its in-memory file system and this module copies out
// the datasets core/include/rmorph/io/statismo.hpp lists, as the StatismoContent of wasm/rmorph.d.ts.
// Validation and the conversion to a model happen in the core (rm.loadStatismo), the same code the CLI's
// `rmorph import` runs; here only what the HDF5 reader must decide: which datasets exist, their
// dimensions, and that none claims more values than the file could hold (read before allocating).

const H5WASM_URL = new URL('./vendor/h5wasm/hdf5_hl.js', import.meta.url).href;
const HDF5_SIGNATURE = [0x89, 0x48, 0x44, 0x46, 0x0d, 0x0a, 0x1a, 0x0a];

let h5wasmPromise = null;
/** The h5wasm module, imported and initialised once. */
function h5wasm(url = H5WASM_URL) {
  h5wasmPromise ??= import(url).then(async (mod) => {
    const module = await mod.ready;
    // HDF5's errors become exceptions (caught below, one message each) instead of its diagnostic stack
    // printed to the console.
    module.activate_throwing_error_handler?.();
    return mod;
  });
  return h5wasmPromise;
}

/** Whether bytes start with the HDF5 signature (statismo files have no user block). */
export function isHdf5(bytes) {
  return bytes.length >= 8 && HDF5_SIGNATURE.every((b, i) => bytes[i] === b);
}

let fileCounter = 0;

/**
 * StatismoContent of an .h5 file's bytes. Throws Error("NAME: …") for a file h5wasm cannot open or a
 * dataset of the wrong kind; missing datasets are left out (the core names them).
 */
export async function readStatismo(bytes, name, { url } = {}) {
  if (bytes.length === 0) throw new Error(`${name}: empty file`);
  if (!isHdf5(bytes)) throw new Error(`${name}: not an HDF5 file (no HDF5 signature)`);
  const h5 = await h5wasm(url);
  const path = `/rmorph-model-${++fileCounter}.h5`;
  h5.FS.writeFile(path, bytes);
  let file = null;
  try {
    try {
      file = new h5.File(path, 'r');
    } catch (error) {
      throw new Error(`${name}: not a readable HDF5 file (truncated or corrupt?)`);
    }
    return contentOf(h5, file, name, bytes.length);
  } finally {
    try { file?.close(); } catch { /* a corrupt file may fail to close; its memory goes with the unlink */ }
    h5.FS.unlink(path);
  }
}

function contentOf(h5, file, name, fileBytes) {
  // A dataset may not claim far more than the file holds (the native reader's rule): compressed data
  // rarely shrinks 1000×, and 2^31 values are beyond any face model.
  const limit = Math.min(2 ** 31, (1000 * fileBytes + 64 * 2 ** 20) / 4);
  const dataset = (p) => {
    let d;
    try {
      d = file.get(p);
    } catch (error) {
      throw new Error(`${name}: ${p}: cannot be read (corrupt file?)`);
    }
    if (d === null || d === undefined) return null;
    if (!(d instanceof h5.Dataset)) throw new Error(`${name}: ${p} is not a dataset`);
    return d;
  };
  const shapeOf = (d, p) => {
    let dims;
    try {
      dims = d.shape ?? [];  // h5wasm opens the dataset here: a corrupt header (type, layout) throws
    } catch (error) {
      throw new Error(`${name}: ${p}: cannot be read (corrupt file?)`);
    }
    const count = dims.reduce((a, b) => a * b, 1);
    if (count > limit) {
      throw new Error(`${name}: ${p} claims ${count} values, far more than the file's ${fileBytes} bytes hold`);
    }
    return { dims, count };
  };
  const read = (d, p) => {
    try {
      return d.value;
    } catch (error) {
      throw new Error(`${name}: ${p}: cannot read its values (corrupt data?)`);
    }
  };
  const numbers = (values) => {
    if (typeof values === 'number') return [values];
    if (typeof values === 'bigint') return [Number(values)];
    if (values instanceof BigInt64Array || values instanceof BigUint64Array) return Float64Array.from(values, Number);
    if (ArrayBuffer.isView(values) || Array.isArray(values)) return values;
    return null;
  };
  const array = (p) => {
    const d = dataset(p);
    if (d === null) return undefined;
    const { dims } = shapeOf(d, p);
    const values = numbers(read(d, p));
    if (values === null) throw new Error(`${name}: ${p} is not numeric`);
    return { dims, values };
  };
  const scalar = (p) => {
    const a = array(p);
    if (a === undefined) return undefined;
    if (a.values.length !== 1) throw new Error(`${name}: ${p} has ${a.values.length} values, expected one`);
    return Number(a.values[0]);
  };
  const string = (p) => {
    const d = dataset(p);
    if (d === null) return undefined;
    shapeOf(d, p);
    const v = read(d, p);
    const s = Array.isArray(v) ? v[0] : v;
    if (typeof s !== 'string') throw new Error(`${name}: ${p} is not a string`);
    return s;
  };
  const group = (g) => {
    if (dataset(`${g}/model/mean`) === null) return undefined;
    return {
      mean: array(`${g}/model/mean`),
      basis: array(`${g}/model/pcaBasis`),
      variance: array(`${g}/model/pcaVariance`),
      noiseVariance: scalar(`${g}/model/noiseVariance`),
      points: array(`${g}/representer/points`),
      cells: array(`${g}/representer/cells`),
      majorVersion: scalar(`${g}/version/majorVersion`),
      minorVersion: scalar(`${g}/version/minorVersion`),
    };
  };
  return {
    majorVersion: scalar('version/majorVersion'),
    minorVersion: scalar('version/minorVersion'),
    shape: group('shape'),
    color: group('color'),
    expression: group('expression'),
    landmarksJson: string('metadata/landmarks/json'),
    landmarksText: string('metadata/landmarks/text'),
    fileUnit: string('metadata/rmorph/unit'),
  };
}
