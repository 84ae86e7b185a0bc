// Scans that come in several files, for the page's worker: the files given together (an OBJ with its
// .mtl and images; a .gltf with its .bin and images) and .zip archives of them are sorted into the one
// mesh file to read and the related files it may refer to (wasm/rmorph.js readScan finds them by name).
//
// The zip reader is the page's own (no npm dependency): the central directory (PKWARE APPNOTE 6.3 §4.3),
// entries stored (method 0) or deflated (method 8, inflated by the browser's DecompressionStream
// 'deflate-raw'), each checked against its CRC-32 and its declared size. zip64 archives, encrypted entries
// and other compression methods are refused with a message saying so.

/** Extensions of the mesh files the page reads (core/include/rmorph/io/mesh_io.hpp). */
export const MESH_EXTENSIONS = Object.freeze(['ply', 'obj', 'stl', 'gltf', 'glb']);

export const extensionOf = (name) => /\.([^./\\]+)$/.exec(name)?.[1].toLowerCase() ?? '';
export const isZip = (name) => extensionOf(name) === 'zip';
const baseName = (name) => name.split(/[/\\]/).pop();
const isMesh = (name) => MESH_EXTENSIONS.includes(extensionOf(name));
/** Files an archiver adds beside the real ones (macOS resource forks, folder entries). */
const isJunk = (name) => name.endsWith('/') || /(^|\/)__MACOSX\//.test(name) || baseName(name).startsWith('._') ||
                         baseName(name) === '.DS_Store';

function fail(message) { throw new Error(message); }

let crcTable = null;
/** CRC-32 (IEEE 802.3, the zip one) of `bytes`. */
export function crc32(bytes) {
  if (crcTable === null) {
    crcTable = new Uint32Array(256);
    for (let n = 0; n < 256; n++) {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      crcTable[n] = c >>> 0;
    }
  }
  let c = 0xffffffff;
  for (let i = 0; i < bytes.length; i++) c = crcTable[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

/** Inflates raw deflate data to exactly `size` bytes (more is refused as it comes: no zip bomb). */
async function inflateRaw(data, size, what) {
  if (typeof DecompressionStream === 'undefined') fail(`${what}: this browser cannot inflate zip entries (no DecompressionStream)`);
  const out = new Uint8Array(size);
  let at = 0;
  const reader = new Blob([data]).stream().pipeThrough(new DecompressionStream('deflate-raw')).getReader();
  try {
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      if (at + value.length > size) fail(`${what}: inflates to more than the ${size} bytes its header declares`);
      out.set(value, at);
      at += value.length;
    }
  } catch (e) {
    reader.cancel().catch(() => {});
    if (e instanceof Error && e.message.startsWith(what)) throw e;
    fail(`${what}: the deflated data is corrupt (${e?.message ?? e})`);
  }
  if (at !== size) fail(`${what}: inflates to ${at} bytes, not the ${size} its header declares`);
  return out;
}

/**
 * The files in a zip archive: [{ name (the path inside it), bytes }], folders and archivers' extra files
 * (__MACOSX/, ._*, .DS_Store) left out. `maxBytes`: the most the entries may hold together, checked on
 * the sizes they declare before anything is inflated. Errors name `name` (and the entry): not a zip, a
 * zip64 archive, an encrypted entry, an unknown compression method, a bad CRC, a corrupt or lying entry.
 */
export async function unzip(bytes, name, { maxBytes = Infinity } = {}) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  let eocd = -1;
  for (let i = bytes.length - 22; i >= Math.max(0, bytes.length - 22 - 65535); i--) {
    if (view.getUint32(i, true) === 0x06054b50) { eocd = i; break; }
  }
  if (eocd < 0) fail(`${name}: not a zip archive (no end of central directory record)`);
  const zip64 = `${name}: a zip64 archive, which the page does not read (re-pack it as a plain zip, or open the files themselves)`;
  if (eocd >= 20 && view.getUint32(eocd - 20, true) === 0x07064b50) fail(zip64);
  const count = view.getUint16(eocd + 10, true);
  const cdSize = view.getUint32(eocd + 12, true);
  const cdOffset = view.getUint32(eocd + 16, true);
  if (count === 0xffff || cdOffset === 0xffffffff || cdSize === 0xffffffff) fail(zip64);
  if (cdOffset + cdSize > eocd) fail(`${name}: the zip's central directory runs past its end (a truncated archive?)`);
  const entries = [];
  let at = cdOffset;
  let declared = 0;
  for (let e = 0; e < count; e++) {
    if (at + 46 > eocd || view.getUint32(at, true) !== 0x02014b50) fail(`${name}: central directory entry ${e} is malformed`);
    const flags = view.getUint16(at + 8, true);
    const method = view.getUint16(at + 10, true);
    const crc = view.getUint32(at + 16, true);
    const compressed = view.getUint32(at + 20, true);
    const size = view.getUint32(at + 24, true);
    const nameLength = view.getUint16(at + 28, true);
    const extraLength = view.getUint16(at + 30, true);
    const commentLength = view.getUint16(at + 32, true);
    const local = view.getUint32(at + 42, true);
    const entry = new TextDecoder().decode(bytes.subarray(at + 46, at + 46 + nameLength));
    at += 46 + nameLength + extraLength + commentLength;
    if (isJunk(entry)) continue;
    const what = `${name}: ${entry}`;
    if (compressed === 0xffffffff || size === 0xffffffff || local === 0xffffffff) fail(zip64);
    if (flags & 0x1) fail(`${what} is encrypted, which the page does not read (zip it without a password)`);
    if (method !== 0 && method !== 8) {
      fail(`${what} is compressed with method ${method}; the page reads stored (0) and deflated (8) entries only`);
    }
    declared += size;
    if (declared > maxBytes) {
      fail(`${name}: its files hold more than ${(maxBytes / 2 ** 20).toFixed(0)} MB together, more than this page opens`);
    }
    entries.push({ entry, what, method, crc, compressed, size, local });
  }
  const files = [];
  for (const { entry, what, method, crc, compressed, size, local } of entries) {
    if (local + 30 > bytes.length || view.getUint32(local, true) !== 0x04034b50) fail(`${what}: its local header is missing`);
    const start = local + 30 + view.getUint16(local + 26, true) + view.getUint16(local + 28, true);
    if (start + compressed > bytes.length) fail(`${what}: its data runs past the end of the archive`);
    const data = bytes.subarray(start, start + compressed);
    let content;
    if (method === 0) {
      if (compressed !== size) fail(`${what}: a stored entry whose sizes differ (${compressed} and ${size} bytes)`);
      content = data.slice();
    } else {
      content = await inflateRaw(data, size, what);
    }
    if (crc32(content) !== crc) fail(`${what}: its CRC-32 does not match (a corrupt archive)`);
    files.push({ name: entry, bytes: content });
  }
  return files;
}

/**
 * Sorts the files given together into the scan to read and its related files. `files`: [{ name, bytes:
 * Uint8Array }] as given (a .zip among them is unpacked). The main file is the one mesh file (.ply .obj
 * .stl .gltf .glb); among several, the first by name (case-insensitive, then as written), with a note
 * naming the others. Related files are named relative to the main file's folder in an archive (so
 * "scan/textures/a.jpg" beside "scan/scan.gltf" is "textures/a.jpg"), by their own name otherwise.
 * Returns { main: { name (its base name), bytes }, related: [[name, bytes]], notes: string[] }.
 * Errors: no mesh file among them; unzip's.
 */
export async function gatherScanParts(files, { maxBytes = Infinity } = {}) {
  const all = [];
  for (const f of files) {
    if (isZip(f.name)) all.push(...await unzip(f.bytes, f.name, { maxBytes }));
    else all.push({ name: f.name, bytes: f.bytes });
  }
  const meshes = all.filter((f) => isMesh(f.name));
  const given = files.map((f) => f.name);
  const list = (names) => (names.length > 4 ? `${names.slice(0, 4).join(', ')}, …` : names.join(', '));
  if (meshes.length === 0) {
    fail(`${list(given)}: no mesh file among ${given.length > 1 || isZip(given[0] ?? '') ? 'them' : 'it'} ` +
         '(the page reads PLY, OBJ, STL, glTF/GLB; give the mesh with the files it refers to, or a .zip of them)');
  }
  const byName = (a, b) => {
    const la = a.name.toLowerCase();
    const lb = b.name.toLowerCase();
    return la < lb ? -1 : la > lb ? 1 : a.name < b.name ? -1 : a.name > b.name ? 1 : 0;
  };
  meshes.sort(byName);
  const main = meshes[0];
  const notes = [];
  if (meshes.length > 1) {
    notes.push(`${meshes.length} mesh files were given (${list(meshes.map((m) => m.name))}); ` +
               `opened ${main.name}, the first by name — open the others one at a time`);
  }
  const slash = main.name.lastIndexOf('/');
  const folder = slash >= 0 ? main.name.slice(0, slash + 1) : '';
  const related = all.filter((f) => f !== main)
    .map((f) => [folder && f.name.startsWith(folder) ? f.name.slice(folder.length) : f.name, f.bytes]);
  return { main: { name: baseName(main.name), bytes: main.bytes }, related, notes };
}
