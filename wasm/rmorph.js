// rmorph's JavaScript API over the embind module (types: rmorph.d.ts). It gives the API its shape and
// turns every failed Status ({ error }) into a thrown Error with the message; it holds no algorithm.
// The one exception is Draco: a KHR_draco_mesh_compression glTF is decompressed here with the npm
// `draco3d` decoder (draco_gltf.js says why) before the wasm reader sees it.
//
// Files in parts: readScan takes the files a scan refers to (an OBJ's .mtl and texture, a glTF's .bin
// and images) as a map name → Uint8Array; the core reader asks for each by the name written in the
// referring file and findRelated answers it (see there), so the page colours a scan exactly as the CLI
// does from the scan's folder.

import { decompressDracoGlb, packGltf, usesDraco } from './draco_gltf.js';

function unwrap(result) {
  if (result !== null && typeof result === 'object' && typeof result.error === 'string') {
    throw new Error(result.error);
  }
  return result;
}

function checkBytes(bytes, what) {
  if (!(bytes instanceof Uint8Array)) throw new TypeError(`${what}: expected a Uint8Array`);
}

function checkSigma2(value, what) {
  if (typeof value !== 'number' || !Number.isFinite(value) || value < 0) {
    throw new RangeError(`${what} must be a finite number >= 0, got ${value}`);
  }
}

class Model {
  #handle;
  #info;

  constructor(handle) {
    this.#handle = handle;
    this.#info = Object.freeze(unwrap(handle.info()));
  }

  #live() {
    if (this.#handle === null) throw new Error('this model has been deleted');
    return this.#handle;
  }

  get info() { return this.#info; }
  mean() { return this.#live().mean(); }
  df(sigma2) {
    checkSigma2(sigma2, 'sigma2');
    return this.#live().df(sigma2);
  }
  setExample(example) { unwrap(this.#live().setExample(example)); }
  reconstruct(sigma2Shape, sigma2Texture = this.#info.sigma2Texture) {
    checkSigma2(sigma2Shape, 'sigma2Shape');
    checkSigma2(sigma2Texture, 'sigma2Texture');
    return unwrap(this.#live().reconstruct(sigma2Shape, sigma2Texture));
  }
  /**
   * { positions, colors, normals } of reconstruct() without the triangles (the slider's hot path).
   * `into.positions` / `into.normals`: Float32Arrays of 3n to fill and return instead of new ones (a
   * caller that recycles its arrays saves a fresh allocation per move); others are ignored.
   */
  reconstructArrays(sigma2Shape, sigma2Texture = this.#info.sigma2Texture, withColors = true, into = {}) {
    checkSigma2(sigma2Shape, 'sigma2Shape');
    checkSigma2(sigma2Texture, 'sigma2Texture');
    const r = unwrap(this.#live().reconstructArrays(sigma2Shape, sigma2Texture, Boolean(withColors)));
    // r.positions and r.normals view the module's memory: copied out before any other call.
    return { positions: copyOut(r.positions, into?.positions), normals: copyOut(r.normals, into?.normals), colors: r.colors };
  }
  observedRms(sigma2Shape) {
    checkSigma2(sigma2Shape, 'sigma2Shape');
    return unwrap(this.#live().observedRms(sigma2Shape));
  }
  exportGlb(mesh) { return unwrap(this.#live().exportGlb(mesh)); }
  exportMesh(mesh, format, pose = null) { return unwrap(this.#live().exportMesh(mesh, format, pose)); }
  /** Starts fitting a scan in any topology (its own frame and unit); the alignment runs in this call. */
  fitBegin(scan, name = 'scan', options = {}, onProgress = undefined) {
    return unwrap(this.#live().fitBegin(scan, name, options, onProgress));
  }
  fitStep() { return unwrap(this.#live().fitStep()); }
  fitFinish() { return unwrap(this.#live().fitFinish()); }
  fitAbort() { this.#live().fitAbort(); }
  coefficients(sigma2Shape, sigma2Texture = this.#info.sigma2Texture) {
    checkSigma2(sigma2Shape, 'sigma2Shape');
    checkSigma2(sigma2Texture, 'sigma2Texture');
    return unwrap(this.#live().coefficients(sigma2Shape, sigma2Texture));
  }
  caricature(alpha, beta, factor = 1) {
    if (typeof factor !== 'number' || !Number.isFinite(factor)) throw new RangeError(`factor must be a finite number, got ${factor}`);
    return unwrap(this.#live().caricature(alpha ?? new Float64Array(0), beta ?? new Float64Array(0), factor));
  }
  complete(sigma2Shape, sigma2Texture = this.#info.sigma2Texture) {
    checkSigma2(sigma2Shape, 'sigma2Shape');
    checkSigma2(sigma2Texture, 'sigma2Texture');
    return unwrap(this.#live().complete(sigma2Shape, sigma2Texture));
  }
  modelGlb() { return unwrap(this.#live().modelGlb()); }
  delete() {
    if (this.#handle !== null) this.#handle.delete();
    this.#handle = null;
  }
}

/** `view` copied into `target` when that is a Float32Array of its length (and not detached), else a new copy. */
function copyOut(view, target) {
  if (target instanceof Float32Array && target.length === view.length) {
    target.set(view);
    return target;
  }
  return view.slice();
}

/** A related name as written ("./a.mtl", "tex\\a.png") → "a.mtl", "tex/a.png". */
function normalName(name) {
  let n = String(name).replace(/\\/g, '/');
  while (n.startsWith('./')) n = n.slice(2);
  return n;
}

const baseName = (name) => normalName(name).split('/').pop();

/** The entries of related files (a Map, a plain object or an array of [name, Uint8Array]), checked. */
function relatedEntries(related, what) {
  if (related === undefined || related === null) return [];
  const entries = Array.isArray(related) ? related
    : related instanceof Map ? [...related.entries()]
      : typeof related === 'object' ? Object.entries(related) : null;
  if (entries === null) throw new TypeError(`${what}: related files must be a Map or an object of name → Uint8Array`);
  for (const entry of entries) {
    if (!Array.isArray(entry) || entry.length !== 2) {
      throw new TypeError(`${what}: related files given as an array must be [name, Uint8Array] pairs`);
    }
    if (!(entry[1] instanceof Uint8Array)) throw new TypeError(`${what}: related file ${entry[0]}: expected a Uint8Array`);
  }
  return entries;
}

/**
 * The file among `related` that a scan refers to as `wanted` (the name written in it; for glTF the URI
 * percent-decoded): the entry of that name ("./" and backslashes aside), else the first whose base name
 * equals wanted's base name ignoring case (a browser gives only base names, and exporters change case).
 * Returns [name, bytes] or null.
 */
export function findRelated(related, wanted) {
  const entries = relatedEntries(related, 'findRelated');
  const want = normalName(wanted);
  const exact = entries.find(([name]) => normalName(name) === want);
  if (exact) return exact;
  const base = baseName(want).toLowerCase();
  return entries.find(([name]) => baseName(name).toLowerCase() === base) ?? null;
}

export async function createRmorph(factory, moduleArgs = {}, options = {}) {
  if (typeof factory !== 'function') throw new TypeError('createRmorph: expected the Emscripten module factory');
  const module = await factory(moduleArgs);
  /** A Model around a new handle that `load` fills (throws, deleting the handle, when it fails). */
  const newModel = (load) => {
    const handle = new module.ModelHandle();
    try {
      unwrap(load(handle));
    } catch (error) {
      handle.delete();
      throw error;
    }
    return new Model(handle);
  };
  let draco = options.dracoDecoder ?? null;
  return Object.freeze({
    setDracoDecoder(decoderModule) { draco = decoderModule; },
    readScan(bytes, name = 'scan', related = undefined) {
      checkBytes(bytes, 'readScan');
      const entries = relatedEntries(related, 'readScan');
      const used = [];
      const missing = [];
      const lookup = (wanted) => {
        const found = findRelated(entries, wanted);
        if (found === null) {
          if (!missing.includes(wanted)) missing.push(wanted);
          return undefined;
        }
        if (!used.includes(found[0])) used.push(found[0]);
        return found[1];
      };
      let input = bytes;
      if (module.scanFormat(bytes, name) === 'glTF' && usesDraco(bytes)) {
        if (draco === null) {
          throw new Error(`${name}: the mesh is Draco-compressed (KHR_draco_mesh_compression); ` +
                          'call setDracoDecoder(await draco3d.createDecoderModule()) first');
        }
        // A .gltf, or a GLB with buffers in other files: one GLB first (its external images stay
        // references, which the wasm reader resolves through the same lookup).
        input = decompressDracoGlb(draco, packGltf(bytes, name, lookup), name);
      }
      const mesh = unwrap(module.readScan(input, name, lookup));
      mesh.related = { used, missing };
      return mesh;
    },
    loadModel(bytes, name = 'model.glb') {
      checkBytes(bytes, 'loadModel');
      // A Draco model (its base mesh compressed, the targets plain): decoded here when a decoder is set,
      // else the wasm reader refuses it with a message saying so.
      const input = draco !== null && usesDraco(bytes) ? decompressDracoGlb(draco, bytes, name) : bytes;
      return newModel((handle) => handle.load(input, name));
    },
    loadStatismo(content, name = 'model.h5') {
      return newModel((handle) => handle.loadStatismo(content, name));
    },
    readPly(bytes, name = 'scan.ply') {
      checkBytes(bytes, 'readPly');
      return unwrap(module.readPly(bytes, name));
    },
  });
}
