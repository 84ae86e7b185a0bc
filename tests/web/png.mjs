// A minimal PNG decoder for the browser test's screenshots (8-bit greyscale / RGB / RGBA, not interlaced:
// what Chromium writes). Returns { width, height, channels, data: Uint8Array (rows of width·channels) }.

import zlib from 'node:zlib';

const SIGNATURE = Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]);

export function decodePng(buffer) {
  const buf = Buffer.from(buffer);
  if (buf.length < 8 || !buf.subarray(0, 8).equals(SIGNATURE)) throw new Error('not a PNG');
  let offset = 8;
  let header = null;
  const idat = [];
  while (offset + 8 <= buf.length) {
    const length = buf.readUInt32BE(offset);
    const type = buf.toString('latin1', offset + 4, offset + 8);
    const data = buf.subarray(offset + 8, offset + 8 + length);
    offset += 12 + length;
    if (type === 'IHDR') {
      header = {
        width: data.readUInt32BE(0), height: data.readUInt32BE(4), depth: data[8], colorType: data[9], interlace: data[12],
      };
    } else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
  }
  if (!header) throw new Error('PNG without IHDR');
  const channels = { 0: 1, 2: 3, 4: 2, 6: 4 }[header.colorType];
  if (header.depth !== 8 || !channels || header.interlace !== 0) {
    throw new Error(`unsupported PNG (depth ${header.depth}, colour type ${header.colorType}, interlace ${header.interlace})`);
  }
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const { width, height } = header;
  const stride = width * channels;
  const out = new Uint8Array(stride * height);
  for (let y = 0; y < height; ++y) {
    const filter = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const row = out.subarray(y * stride, (y + 1) * stride);
    const prev = y > 0 ? out.subarray((y - 1) * stride, y * stride) : null;
    for (let x = 0; x < stride; ++x) {
      const a = x >= channels ? row[x - channels] : 0;
      const b = prev ? prev[x] : 0;
      const c = prev && x >= channels ? prev[x - channels] : 0;
      let v = line[x];
      switch (filter) {
        case 0: break;
        case 1: v += a; break;
        case 2: v += b; break;
        case 3: v += (a + b) >> 1; break;
        case 4: {
          const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
          v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
          break;
        }
        default: throw new Error(`bad PNG filter ${filter}`);
      }
      row[x] = v & 0xff;
    }
  }
  return { width, height, channels, data: out };
}

/**
 * Colour statistics of a rectangle of a decoded image: distinct colours (RGB quantised to 4 bits), the
 * fraction of pixels that differ from `background` by more than `tolerance` (max over channels), and the
 * standard deviation of luminance over those pixels.
 */
export function regionStats(img, { x0 = 0, y0 = 0, x1 = img.width, y1 = img.height, background, tolerance = 12 } = {}) {
  const seen = new Set();
  let foreground = 0, total = 0, sum = 0, sum2 = 0;
  for (let y = y0; y < y1; ++y) {
    for (let x = x0; x < x1; ++x) {
      const i = (y * img.width + x) * img.channels;
      const r = img.data[i], g = img.channels >= 3 ? img.data[i + 1] : r, b = img.channels >= 3 ? img.data[i + 2] : r;
      seen.add(((r >> 4) << 8) | ((g >> 4) << 4) | (b >> 4));
      ++total;
      if (background && Math.max(Math.abs(r - background[0]), Math.abs(g - background[1]), Math.abs(b - background[2])) > tolerance) {
        ++foreground;
        const l = 0.2126 * r + 0.7152 * g + 0.0722 * b;
        sum += l; sum2 += l * l;
      }
    }
  }
  const mean = foreground ? sum / foreground : 0;
  return {
    distinctColors: seen.size,
    foregroundFraction: total ? foreground / total : 0,
    luminanceMean: mean,
    luminanceStd: foreground ? Math.sqrt(Math.max(0, sum2 / foreground - mean * mean)) : 0,
  };
}
