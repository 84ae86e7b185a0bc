// Colours that carry meaning: the distance heat map (a viridis-like ramp, perceptually ordered and
// readable in grey) and the completion's provenance (scan data as it is, completed vertices tinted blue).
// Colours are linear RGB, as the viewer's vertex colours.

/** sRGB stops of the heat map, 0 → max (style.css's legend bar uses the same ones). */
const STOPS_SRGB = [[0x44, 0x01, 0x54], [0x3b, 0x52, 0x8b], [0x21, 0x91, 0x8c], [0x5e, 0xc9, 0x62], [0xfd, 0xe7, 0x25]];
const toLinear = (c) => { const x = c / 255; return x <= 0.04045 ? x / 12.92 : ((x + 0.055) / 1.055) ** 2.4; };
const STOPS = STOPS_SRGB.map((s) => s.map(toLinear));
const MISSING = [0.12, 0.12, 0.13];

/** The ramp at u in [0, 1] (clamped), linear RGB. */
export function ramp(u) {
  const x = Math.min(1, Math.max(0, u)) * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(x));
  const f = x - i;
  return [0, 1, 2].map((c) => STOPS[i][c] * (1 - f) + STOPS[i + 1][c] * f);
}

/** A round top value (1, 2 or 5 × 10^k mm) above the 95th percentile of the observed distances, ≥ 0.05 mm. */
export function heatScale(distance, mmPerUnit) {
  const d = Array.from(distance).filter((v) => v >= 0).map((v) => v * mmPerUnit).sort((a, b) => a - b);
  const p95 = d.length ? d[Math.min(d.length - 1, Math.floor(0.95 * d.length))] : 1;
  const target = Math.max(0.05, p95);
  const e = 10 ** Math.floor(Math.log10(target));
  for (const m of [1, 2, 5, 10]) if (m * e >= target) return m * e;
  return 10 * e;
}

/** Per-vertex colours of distances (model unit; < 0 = not observed) on [0, maxMm]. */
export function heatColors(distance, mmPerUnit, maxMm) {
  const out = new Float32Array(3 * distance.length);
  for (let i = 0; i < distance.length; ++i) {
    const c = distance[i] < 0 ? MISSING : ramp((distance[i] * mmPerUnit) / maxMm);
    out[3 * i] = c[0]; out[3 * i + 1] = c[1]; out[3 * i + 2] = c[2];
  }
  return out;
}

const CLAY = [0.48, 0.44, 0.41];
const TINT = [0.10, 0.32, 0.95];

/**
 * The completion's colours: observed vertices keep theirs (or clay with colours off); completed ones are
 * mixed 55 % with blue, so the two parts read apart with or without the scan's colours.
 */
export function provenanceColors(colors, observed, coloursOn) {
  const n = observed.length;
  const out = new Float32Array(3 * n);
  for (let i = 0; i < n; ++i) {
    for (let c = 0; c < 3; ++c) {
      const base = coloursOn && colors ? colors[3 * i + c] : CLAY[c];
      out[3 * i + c] = observed[i] ? base : 0.45 * base + 0.55 * TINT[c];
    }
  }
  return out;
}
