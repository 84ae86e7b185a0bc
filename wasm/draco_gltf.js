// KHR_draco_mesh_compression on the JS side: turns a Draco-compressed glTF/GLB into the same file with
// plain accessors, so that the wasm readers (which have no Draco under Emscripten) can read it.
//
// Why JS and not Draco compiled with emcc: Debian packages Draco for the host only, so a wasm Draco means
// building its 37 MB source package in the build (apt-get source with a deb-src line, ~3 minutes on 2
// cores, TOOLCHAIN.md) and linking ~1 MB more into every page load. The npm `draco3d` decoder is the
// same library built for the web by its authors; the worker loads it only when a Draco file arrives,
// and the rest of the page stays as it is.
//
// The decoder module is `await draco3d.createDecoderModule()` (node: require('draco3d'); browser: the
// package's draco_decoder.js + .wasm), passed in by the caller.

const DRACO = 'KHR_draco_mesh_compression';
const GLB_MAGIC = 0x46546c67;  // "glTF"
const CHUNK_JSON = 0x4e4f534a;
const CHUNK_BIN = 0x004e4942;

function fail(name, message) { throw new Error(`${name}: ${message}`); }

const COMPONENT = {
  5120: { array: Int8Array, draco: 'DT_INT8' },
  5121: { array: Uint8Array, draco: 'DT_UINT8' },
  5122: { array: Int16Array, draco: 'DT_INT16' },
  5123: { array: Uint16Array, draco: 'DT_UINT16' },
  5125: { array: Uint32Array, draco: 'DT_UINT32' },
  5126: { array: Float32Array, draco: 'DT_FLOAT32' },
};

/**
 * Decodes one Draco payload. `attributes` maps a name to { id, componentType } (glTF component type);
 * returns { numPoints, indices: Uint32Array, attributes: { name: { array, itemSize } } }.
 */
export function decodeDracoMesh(draco, payload, attributes, name = 'mesh') {
  const decoder = new draco.Decoder();
  const mesh = new draco.Mesh();
  try {
    const status = decoder.DecodeArrayToMesh(payload, payload.byteLength, mesh);
    if (!status.ok() || mesh.ptr === 0) fail(name, `Draco decoding failed (${status.error_msg()})`);
    const numPoints = mesh.num_points();
    const numFaces = mesh.num_faces();
    const out = { numPoints, indices: null, attributes: {} };
    const indexBytes = numFaces * 3 * 4;
    let ptr = draco._malloc(indexBytes);
    try {
      decoder.GetTrianglesUInt32Array(mesh, indexBytes, ptr);
      out.indices = new Uint32Array(draco.HEAPU32.buffer, ptr, numFaces * 3).slice();
    } finally {
      draco._free(ptr);
    }
    for (const [attr, { id, componentType }] of Object.entries(attributes)) {
      const type = COMPONENT[componentType];
      if (type === undefined) fail(name, `attribute ${attr} has an unknown component type ${componentType}`);
      const att = decoder.GetAttributeByUniqueId(mesh, id);
      if (att.ptr === 0) fail(name, `the Draco data has no attribute ${id} for ${attr}`);
      const itemSize = att.num_components();
      const count = numPoints * itemSize;
      const bytes = count * type.array.BYTES_PER_ELEMENT;
      ptr = draco._malloc(bytes);
      try {
        decoder.GetAttributeDataArrayForAllPoints(mesh, att, draco[type.draco], bytes, ptr);
        out.attributes[attr] = { array: new type.array(draco.HEAPU8.buffer, ptr, count).slice(), itemSize };
      } finally {
        draco._free(ptr);
      }
    }
    return out;
  } finally {
    draco.destroy(mesh);
    draco.destroy(decoder);
  }
}

function parseGlb(bytes, name) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (bytes.byteLength < 20) fail(name, 'truncated GLB');
  const length = view.getUint32(8, true);
  if (length > bytes.byteLength) fail(name, `truncated GLB: the header says ${length} bytes but there are only ${bytes.byteLength}`);
  const jsonLength = view.getUint32(12, true);
  if (view.getUint32(16, true) !== CHUNK_JSON || 20 + jsonLength > length) fail(name, 'malformed GLB JSON chunk');
  const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  let bin = new Uint8Array(0);
  const at = 20 + jsonLength;
  if (at + 8 <= length) {
    const binLength = view.getUint32(at, true);
    if (view.getUint32(at + 4, true) === CHUNK_BIN) {
      if (at + 8 + binLength > length) fail(name, 'truncated GLB: the binary chunk runs past the end');
      bin = bytes.subarray(at + 8, at + 8 + binLength);
    }
  }
  return { json, bin };
}

function writeGlb(json, bin) {
  const text = new TextEncoder().encode(JSON.stringify(json));
  const jsonLength = (text.length + 3) & ~3;
  const binLength = (bin.length + 3) & ~3;
  const total = 12 + 8 + jsonLength + (bin.length > 0 ? 8 + binLength : 0);
  const out = new Uint8Array(total);
  const view = new DataView(out.buffer);
  view.setUint32(0, GLB_MAGIC, true);
  view.setUint32(4, 2, true);
  view.setUint32(8, total, true);
  view.setUint32(12, jsonLength, true);
  view.setUint32(16, CHUNK_JSON, true);
  out.fill(0x20, 20, 20 + jsonLength);
  out.set(text, 20);
  if (bin.length > 0) {
    view.setUint32(20 + jsonLength, binLength, true);
    view.setUint32(24 + jsonLength, CHUNK_BIN, true);
    out.set(bin, 28 + jsonLength);
  }
  return out;
}

/** Whether a glTF (GLB or JSON bytes) uses KHR_draco_mesh_compression, judged from its JSON. */
export function usesDraco(bytes) {
  if (!(bytes instanceof Uint8Array) || bytes.byteLength < 4) return false;
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  let text;
  if (view.getUint32(0, true) === GLB_MAGIC) {
    if (bytes.byteLength < 20) return false;
    const jsonLength = view.getUint32(12, true);
    text = new TextDecoder().decode(bytes.subarray(20, Math.min(bytes.byteLength, 20 + jsonLength)));
  } else {
    let i = 0;
    while (i < bytes.length && (bytes[i] === 0x20 || bytes[i] === 0x0a || bytes[i] === 0x0d || bytes[i] === 0x09)) i++;
    if (bytes[i] !== 0x7b) return false;
    text = new TextDecoder().decode(bytes.subarray(0, Math.min(bytes.byteLength, 1 << 20)));
  }
  return text.includes(DRACO);
}

/**
 * The file a relative URI names, as a path below the glTF's folder — the rules and messages of the
 * native reader (core/src/io/gltf_mesh.cpp related_path): percent-decoded, backslashes as '/', "." and
 * empty segments dropped, ".." resolved; an absolute URI or path, bad percent-encoding, a NUL or a ".."
 * leaving the folder is an Error naming `name` and `what` ("buffer 0").
 */
export function relatedPath(uri, what, name) {
  const shown = JSON.stringify(uri);
  if (/^[A-Za-z][A-Za-z0-9+.-]*:/.test(uri)) {
    fail(name, `${what} refers to ${shown}, an absolute URI; rmorph opens only files beside the glTF (relative URIs)`);
  }
  if (/^[/\\]/.test(uri)) {
    fail(name, `${what} refers to ${shown}, an absolute path; rmorph opens only files beside the glTF (relative URIs)`);
  }
  if (/%(?![0-9A-Fa-f]{2})/.test(uri)) {
    fail(name, `${what} refers to ${shown}, which is not a valid URI (a '%' not followed by two hex digits)`);
  }
  const raw = new TextEncoder().encode(uri);
  const bytes = [];
  for (let i = 0; i < raw.length; i++) {
    if (raw[i] === 0x25) {
      bytes.push(parseInt(String.fromCharCode(raw[i + 1], raw[i + 2]), 16));
      i += 2;
    } else {
      bytes.push(raw[i]);
    }
  }
  const decoded = new TextDecoder().decode(new Uint8Array(bytes));
  if (decoded.includes('\0')) fail(name, `${what} refers to ${shown}, a name with a NUL byte`);
  const parts = [];
  for (const part of decoded.split(/[/\\]/)) {
    if (part === '..') {
      if (parts.length === 0) {
        fail(name, `${what} refers to ${shown}, which is outside the glTF's folder; rmorph opens only files in it or below it`);
      }
      parts.pop();
    } else if (part !== '' && part !== '.') {
      parts.push(part);
    }
  }
  if (parts.length === 0 || /[/\\]$/.test(decoded)) fail(name, `${what} refers to ${shown}, which names no file`);
  return parts.join('/');
}

function base64Bytes(text) {
  const binary = atob(text);
  const out = new Uint8Array(binary.length);
  for (let i = 0; i < binary.length; i++) out[i] = binary.charCodeAt(i);
  return out;
}

/**
 * A glTF JSON, or a GLB whose buffers are not all in its binary chunk, → one GLB with every buffer in
 * its binary chunk (each at a 4-byte aligned offset, the bufferViews moved with it), so that
 * decompressDracoGlb can decode it; any other GLB is returned as it is. Buffers given as files are asked
 * of `lookup(path)` (→ Uint8Array | undefined; path as relatedPath makes it); images are left as they are
 * (the wasm reader opens external ones itself). Errors name `name` and the buffer: "scan.gltf: buffer 0
 * refers to scan.bin, which was not found beside it", a shorter file than byteLength, a bad URI.
 */
export function packGltf(bytes, name, lookup) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const binary = bytes.byteLength >= 4 && view.getUint32(0, true) === GLB_MAGIC;
  let json;
  let bin = new Uint8Array(0);
  try {
    if (binary) ({ json, bin } = parseGlb(bytes, name));
    else json = JSON.parse(new TextDecoder().decode(bytes));
  } catch (error) {
    if (error instanceof SyntaxError) fail(name, binary ? "the GLB's JSON chunk is not valid JSON" : 'not valid glTF JSON');
    throw error;
  }
  const buffers = Array.isArray(json?.buffers) ? json.buffers : [];
  if (binary && buffers.every((b, i) => i === 0 && b?.uri === undefined)) return bytes;
  const datas = buffers.map((buffer, i) => {
    const what = `buffer ${i}`;
    const length = buffer?.byteLength;
    if (!Number.isInteger(length) || length < 1) fail(name, `${what}: byteLength must be a positive integer`);
    let data;
    const uri = buffer.uri;
    if (uri === undefined) {
      if (!binary || i !== 0) fail(name, `${what} has no uri`);
      data = bin;
    } else if (typeof uri !== 'string') {
      fail(name, `${what}: uri is not a string`);
    } else if (uri.startsWith('data:')) {
      const comma = uri.indexOf(',');
      if (comma < 0 || !uri.slice(0, comma).endsWith(';base64')) fail(name, `${what}: a data URI that is not base64`);
      try {
        data = base64Bytes(uri.slice(comma + 1));
      } catch {
        fail(name, `${what}: the data URI is not valid base64`);
      }
    } else {
      const path = relatedPath(uri, what, name);
      data = lookup(path);
      if (data === undefined || data === null) fail(name, `${what} refers to ${path}, which was not found beside it`);
      if (data.length < length) {
        fail(name, `${what}: ${path} has ${data.length} bytes, fewer than the buffer's byteLength of ${length}`);
      }
    }
    if (data.length < length) fail(name, `${what}: byteLength ${length} exceeds its data (${data.length} bytes)`);
    return data.subarray(0, length);
  });
  const offsets = [];
  let total = 0;
  for (const d of datas) {
    total = (total + 3) & ~3;
    offsets.push(total);
    total += d.length;
  }
  const merged = new Uint8Array(total);
  datas.forEach((d, i) => merged.set(d, offsets[i]));
  (json.bufferViews ?? []).forEach((bv, v) => {
    if (!Number.isInteger(bv?.buffer) || bv.buffer < 0 || bv.buffer >= datas.length) {
      fail(name, `bufferView ${v} refers to a buffer that does not exist`);
    }
    bv.byteOffset = (bv.byteOffset ?? 0) + offsets[bv.buffer];
    bv.buffer = 0;
  });
  json.buffers = datas.length > 0 ? [{ byteLength: total }] : undefined;
  return writeGlb(json, merged);
}

/**
 * A Draco-compressed GLB → the same GLB with plain accessors (the decoded data appended to the binary
 * chunk, the extension removed). Throws Errors naming `name` for malformed files.
 */
export function decompressDracoGlb(draco, bytes, name = 'scan.glb') {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (bytes.byteLength < 4 || view.getUint32(0, true) !== GLB_MAGIC) {
    fail(name, 'Draco-compressed glTF JSON must be packed into a GLB first (packGltf)');
  }
  let parsed;
  try {
    parsed = parseGlb(bytes, name);
  } catch (error) {
    if (error instanceof SyntaxError) fail(name, "the GLB's JSON chunk is not valid JSON");
    throw error;
  }
  const { json, bin } = parsed;
  const views = json.bufferViews ?? [];
  const accessors = json.accessors ?? [];
  const chunks = [bin];
  let length = bin.length;
  const append = (array) => {
    const pad = (4 - (length % 4)) % 4;
    if (pad) { chunks.push(new Uint8Array(pad)); length += pad; }
    const data = new Uint8Array(array.buffer, array.byteOffset, array.byteLength);
    chunks.push(data);
    views.push({ buffer: 0, byteOffset: length, byteLength: data.byteLength });
    length += data.byteLength;
    return views.length - 1;
  };
  (json.meshes ?? []).forEach((mesh, m) => {
    (mesh.primitives ?? []).forEach((prim, p) => {
      const ext = prim.extensions?.[DRACO];
      if (ext === undefined) return;
      const where = `${name}: mesh ${m} primitive ${p}`;
      const bv = views[ext.bufferView];
      if (bv === undefined || (bv.buffer ?? 0) !== 0) fail(where, 'the Draco bufferView is not in the GLB binary chunk');
      const offset = bv.byteOffset ?? 0;
      if (offset + bv.byteLength > bin.length) fail(where, 'the Draco bufferView runs past the binary chunk');
      const attributes = {};
      for (const [semantic, id] of Object.entries(ext.attributes ?? {})) {
        const accessor = accessors[prim.attributes?.[semantic]];
        if (accessor === undefined) fail(where, `Draco attribute ${semantic} is not an attribute of the primitive`);
        attributes[semantic] = { id, componentType: accessor.componentType };
      }
      const decoded = decodeDracoMesh(draco, bin.subarray(offset, offset + bv.byteLength), attributes, where);
      for (const [semantic, { array, itemSize }] of Object.entries(decoded.attributes)) {
        const accessor = accessors[prim.attributes[semantic]];
        if (accessor.count !== decoded.numPoints) {
          fail(where, `${semantic} declares ${accessor.count} elements but the Draco data has ${decoded.numPoints}`);
        }
        const expected = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 }[accessor.type];
        if (expected !== itemSize) fail(where, `${semantic} is ${accessor.type} but the Draco attribute has ${itemSize} components`);
        accessor.bufferView = append(array);
        accessor.byteOffset = 0;
      }
      if (prim.indices !== undefined) {
        const accessor = accessors[prim.indices];
        if (accessor === undefined) fail(where, 'the index accessor does not exist');
        if (accessor.count !== decoded.indices.length) {
          fail(where, `the indices declare ${accessor.count} elements but the Draco data has ${decoded.indices.length}`);
        }
        accessor.componentType = 5125;
        accessor.bufferView = append(decoded.indices);
        accessor.byteOffset = 0;
      }
      delete prim.extensions[DRACO];
      if (Object.keys(prim.extensions).length === 0) delete prim.extensions;
    });
  });
  json.bufferViews = views;
  for (const key of ['extensionsUsed', 'extensionsRequired']) {
    if (Array.isArray(json[key])) {
      json[key] = json[key].filter((e) => e !== DRACO);
      if (json[key].length === 0) delete json[key];
    }
  }
  const merged = new Uint8Array(length);
  let at = 0;
  for (const c of chunks) { merged.set(c, at); at += c.length; }
  if (json.buffers?.[0] !== undefined) json.buffers[0].byteLength = length;
  return writeGlb(json, merged);
}

// --- Writing: a plain GLB (as rmorph writes one) compressed with KHR_draco_mesh_compression -------------

/** Draco quantization bits per glTF attribute (POSITION 16: 0.3 m / 2¹⁶ ≈ 5 µm on a face). */
const QUANTIZATION = { POSITION: 16, NORMAL: 12, COLOR_0: 10, TEXCOORD_0: 12 };

/**
 * `bytes`, a GLB whose triangle primitives have FLOAT attributes and indices (what exportMesh writes),
 * with every primitive's attributes and indices compressed by the npm draco3d encoder module `encoder`
 * (sequential encoding, so point order and count stay those of the accessors) and
 * KHR_draco_mesh_compression declared used and required. Views no compressed accessor uses are kept.
 * Returns the new GLB (Uint8Array).
 */
export function compressDracoGlb(encoder, bytes, name = 'mesh.glb') {
  const { json, bin } = parseGlb(bytes, name);
  const accessors = json.accessors ?? [];
  const views = json.bufferViews ?? [];
  const compressed = new Set(); // accessor indices whose data moves into a Draco payload
  const payloads = []; // { primitive, bytes, attributes }
  const floats = (index, what) => {
    const a = accessors[index];
    if (!a || a.componentType !== 5126 || a.bufferView === undefined || a.sparse) fail(name, `${what} is not a plain FLOAT accessor`);
    const v = views[a.bufferView];
    const comps = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 }[a.type];
    if (!comps || (v.byteStride && v.byteStride !== 4 * comps)) fail(name, `${what} is not tightly packed`);
    const start = (v.byteOffset ?? 0) + (a.byteOffset ?? 0);
    return { array: new Float32Array(bin.slice(start, start + 4 * comps * a.count).buffer), comps, count: a.count };
  };
  const indicesOf = (index) => {
    const a = accessors[index];
    const type = { 5121: Uint8Array, 5123: Uint16Array, 5125: Uint32Array }[a?.componentType];
    if (!type || a.bufferView === undefined) fail(name, 'the indices are not a plain unsigned accessor');
    const v = views[a.bufferView];
    const start = (v.byteOffset ?? 0) + (a.byteOffset ?? 0);
    return Uint32Array.from(new type(bin.slice(start, start + type.BYTES_PER_ELEMENT * a.count).buffer));
  };
  for (const mesh of json.meshes ?? []) {
    for (const primitive of mesh.primitives ?? []) {
      if ((primitive.mode ?? 4) !== 4 || primitive.indices === undefined || primitive.targets) {
        fail(name, 'only indexed triangle primitives without morph targets can be Draco-compressed');
      }
      const indices = indicesOf(primitive.indices);
      const builder = new encoder.MeshBuilder();
      const dracoMesh = new encoder.Mesh();
      const enc = new encoder.Encoder();
      const out = new encoder.DracoInt8Array();
      try {
        builder.AddFacesToMesh(dracoMesh, indices.length / 3, indices);
        const attributes = {};
        let count = null;
        for (const [semantic, index] of Object.entries(primitive.attributes)) {
          const { array, comps, count: n } = floats(index, semantic);
          if (count !== null && n !== count) fail(name, `attribute ${semantic} has ${n} elements, not ${count}`);
          count = n;
          const kind = semantic === 'POSITION' ? encoder.POSITION : semantic === 'NORMAL' ? encoder.NORMAL
            : semantic.startsWith('COLOR_') ? encoder.COLOR : semantic.startsWith('TEXCOORD_') ? encoder.TEX_COORD : encoder.GENERIC;
          attributes[semantic] = builder.AddFloatAttributeToMesh(dracoMesh, kind, n, comps, array);
          if (QUANTIZATION[semantic]) enc.SetAttributeQuantization(kind, QUANTIZATION[semantic]);
          compressed.add(index);
        }
        enc.SetEncodingMethod(encoder.MESH_SEQUENTIAL_ENCODING);
        const length = enc.EncodeMeshToDracoBuffer(dracoMesh, out);
        if (!(length > 0)) fail(name, 'Draco encoding failed');
        const data = new Uint8Array(length);
        for (let i = 0; i < length; ++i) data[i] = out.GetValue(i) & 0xff;
        payloads.push({ primitive, bytes: data, attributes });
        compressed.add(primitive.indices);
      } finally {
        encoder.destroy(out);
        encoder.destroy(enc);
        encoder.destroy(dracoMesh);
        encoder.destroy(builder);
      }
    }
  }
  // The new binary chunk: kept views first, then one view per Draco payload (4-byte aligned).
  const keptViews = new Set();
  accessors.forEach((a, i) => { if (!compressed.has(i) && a.bufferView !== undefined) keptViews.add(a.bufferView); });
  for (const image of json.images ?? []) if (image.bufferView !== undefined) keptViews.add(image.bufferView);
  const parts = [];
  let offset = 0;
  const newViews = [];
  const remap = new Map();
  const append = (data, view) => {
    const at = offset;
    parts.push(data);
    offset += data.length;
    const pad = (4 - (offset % 4)) % 4;
    if (pad) { parts.push(new Uint8Array(pad)); offset += pad; }
    newViews.push({ ...view, buffer: 0, byteOffset: at, byteLength: data.length });
    return newViews.length - 1;
  };
  [...keptViews].sort((a, b) => a - b).forEach((i) => {
    const v = views[i];
    const start = v.byteOffset ?? 0;
    remap.set(i, append(bin.subarray(start, start + v.byteLength), { byteStride: v.byteStride, target: v.target }));
  });
  for (const p of payloads) {
    const view = append(p.bytes, {});
    p.primitive.extensions = { ...(p.primitive.extensions ?? {}), [DRACO]: { bufferView: view, attributes: p.attributes } };
  }
  accessors.forEach((a, i) => {
    if (compressed.has(i)) { delete a.bufferView; delete a.byteOffset; } else if (a.bufferView !== undefined) a.bufferView = remap.get(a.bufferView);
  });
  for (const image of json.images ?? []) if (image.bufferView !== undefined) image.bufferView = remap.get(image.bufferView);
  for (const v of newViews) for (const k of Object.keys(v)) if (v[k] === undefined) delete v[k];
  json.bufferViews = newViews;
  const binary = new Uint8Array(offset);
  let at = 0;
  for (const part of parts) { binary.set(part, at); at += part.length; }
  json.buffers = [{ byteLength: binary.length }];
  json.extensionsUsed = [...new Set([...(json.extensionsUsed ?? []), DRACO])];
  json.extensionsRequired = [...new Set([...(json.extensionsRequired ?? []), DRACO])];
  return writeGlb(json, binary);
}
