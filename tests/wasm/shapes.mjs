// Meshes as OBJ text for the tests of the page and of the wasm module: part of a face, and a box (what
// the fit must refuse as not a face).

/** The OBJ text of the vertices of `obj` whose y is in the top `fraction`, and the triangles among them. */
export function topPart(obj, fraction) {
  const v = [], f = [];
  for (const line of obj.split('\n')) {
    if (line.startsWith('v ')) v.push(line.split(/\s+/).slice(1, 4).map(Number));
    else if (line.startsWith('f ')) f.push(line.split(/\s+/).slice(1, 4).map((t) => Number(t.split('/')[0]) - 1));
  }
  const ys = v.map((p) => p[1]).sort((a, b) => a - b);
  const cut = ys[Math.floor(ys.length * (1 - fraction))];
  const index = new Map();
  const out = [];
  v.forEach((p, i) => { if (p[1] >= cut) { index.set(i, index.size + 1); out.push(`v ${p.join(' ')}`); } });
  for (const t of f) if (t.every((i) => index.has(i))) out.push(`f ${t.map((i) => index.get(i)).join(' ')}`);
  return out.join('\n') + '\n';
}

/** A closed box 200 × 250 × 200 mm, each side a 20 × 20 grid of quads split in two. */
export function boxObj() {
  const v = [], f = [];
  const side = (o, u, w) => {
    const base = v.length, n = 20;
    for (let j = 0; j <= n; j++) for (let i = 0; i <= n; i++) v.push([0, 1, 2].map((k) => o[k] + (u[k] * i + w[k] * j) / n));
    for (let j = 0; j < n; j++) for (let i = 0; i < n; i++) {
      const a = base + j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      f.push([a, b, d], [a, d, c]);
    }
  };
  side([-100, -125, 100], [200, 0, 0], [0, 250, 0]);
  side([100, -125, -100], [-200, 0, 0], [0, 250, 0]);
  side([-100, -125, -100], [0, 0, 200], [0, 250, 0]);
  side([100, -125, 100], [0, 0, -200], [0, 250, 0]);
  side([-100, 125, 100], [200, 0, 0], [0, 0, -200]);
  side([-100, -125, -100], [200, 0, 0], [0, 0, 200]);
  return [...v.map((p) => `v ${p.join(' ')}`), ...f.map((t) => `f ${t.map((i) => i + 1).join(' ')}`)].join('\n') + '\n';
}
