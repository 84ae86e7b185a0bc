// The three.js view: one WebGL canvas showing the panels of PANELS that have a mesh, side by side in a
// grid (scissored viewports sharing one camera and one OrbitControls, so the faces turn together) or one
// at a time. Every mesh is in the model's frame, so one framing fits all. Frames are glTF's: +Y up, +Z out of the face, model unit (metres by default).
// Vertex colours are linear RGB (three.js's working space); the renderer writes sRGB. Renders on demand.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

export const PANELS = Object.freeze(['mean', 'example', 'approximation', 'plain', 'reconstruction', 'completion', 'distance', 'explore']);
export const PANEL_TITLES = Object.freeze({
  mean: 'Mean face',
  example: 'Scan',
  approximation: 'Fit (SND approximation)',
  plain: 'Plain (σ² = 0)',
  reconstruction: 'Reconstruction at σ²',
  completion: 'Completion',
  distance: 'Distance to the scan',
  explore: 'Explore',
});
/** Panels whose colours carry meaning (a heat map), kept when vertex colours are switched off. */
const ALWAYS_COLOURED = new Set(['distance', 'completion']);

const BACKGROUND = 0x22262e;
const FOV_DEG = 30;

/**
 * A scene and a camera lit the page's way: a key light that follows the camera (shape reads from every
 * angle), a fill, and a sky/ground ambient. @returns {[THREE.Scene, THREE.PerspectiveCamera]}
 */
function litScene() {
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(FOV_DEG, 1, 0.001, 100);
  scene.add(camera);
  const key = new THREE.DirectionalLight(0xfff6ee, 2.6);
  key.position.set(-0.9, 0.9, 0.8);
  camera.add(key);
  camera.add(key.target); // target at the camera's origin → light along the camera's view direction
  key.target.position.set(0, 0, -1);
  const fill = new THREE.DirectionalLight(0xeef2ff, 0.45);
  fill.position.set(1, -0.1, 0.5);
  camera.add(fill);
  camera.add(fill.target);
  fill.target.position.set(0, 0, -1);
  scene.add(new THREE.HemisphereLight(0xf2f4ff, 0x3a3028, 0.7));
  return [scene, camera];
}

export class Viewer {
  /**
   * @param {HTMLElement} container an element the canvas fills (its size is followed)
   * @param {{ onMessage?: (text: string) => void }} options onMessage: when the 3D view is unavailable
   */
  constructor(container, { onMessage = () => {} } = {}) {
    this.container = container;
    this.view = 'all';
    this.frames = 0;
    /** @type {Record<string, THREE.Mesh | null>} */
    this.meshes = Object.fromEntries(PANELS.map((p) => [p, null]));
    this.coloursOn = true;
    /** performance.now() when the last frame was drawn. */
    this.lastFrameAt = 0;
    /** Called after every drawn frame with the panels drawn. */
    this.onFrame = null;
    this.labels = {};
    for (const panel of PANELS) {
      const label = document.createElement('div');
      label.className = 'panel-label';
      label.dataset.panel = panel;
      label.textContent = PANEL_TITLES[panel];
      this.labels[panel] = label;
    }
    this.labelLayer = document.createElement('div');
    this.labelLayer.className = 'panel-labels';
    this.labelLayer.append(...PANELS.map((p) => this.labels[p]));
    container.append(this.labelLayer);

    this.renderer = null;
    try {
      this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: false });
    } catch (e) {
      this.unavailable = `3D view unavailable: WebGL could not start (${e?.message ?? e})`;
    }
    if (!this.renderer) {
      const note = document.createElement('p');
      note.className = 'viewer-unavailable';
      note.textContent = this.unavailable;
      container.append(note);
      onMessage(this.unavailable);
      return;
    }
    this.unavailable = null;
    const r = this.renderer;
    r.outputColorSpace = THREE.SRGBColorSpace;
    r.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    r.setClearColor(BACKGROUND, 1);
    r.domElement.dataset.testid = 'canvas';
    r.domElement.setAttribute('aria-label', 'Faces in 3D: drag to turn, scroll to zoom, right-drag or arrow keys to pan');
    r.domElement.tabIndex = 0;
    r.domElement.setAttribute('role', 'img');
    container.prepend(r.domElement);

    [this.scene, this.camera] = litScene();

    this.controls = new OrbitControls(this.camera, r.domElement);
    this.controls.enableDamping = false;
    this.controls.listenToKeyEvents(r.domElement); // arrow keys pan while the canvas has focus
    this.controls.addEventListener('change', () => this.requestRender());
    this.home = { target: new THREE.Vector3(), position: new THREE.Vector3(0, 0, 0.6) };
    this.resetView();

    this.#warmUp();

    this.resizeObserver = new ResizeObserver(() => this.#resize());
    this.resizeObserver.observe(container);
    this.#resize();
  }

  /**
   * Compiles the shader programs the faces will use (lit, vertex-coloured or clay, double-sided) on a
   * one-triangle mesh now, while the worker is still loading: three.js caches programs by material
   * parameters, so the first real frame does not pay for the compile (hundreds of ms in software GL).
   */
  #warmUp() {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0]), 3));
    geometry.setAttribute('color', new THREE.BufferAttribute(new Float32Array(9).fill(0.5), 3));
    geometry.computeVertexNormals();
    const materials = [true, false].map((vertexColors) => new THREE.MeshStandardMaterial({
      vertexColors, roughness: 0.62, metalness: 0, side: THREE.DoubleSide }));
    const meshes = materials.map((m) => new THREE.Mesh(geometry, m));
    for (const m of meshes) this.scene.add(m);
    try {
      this.renderer.compile(this.scene, this.camera);
    } finally {
      for (const m of meshes) this.scene.remove(m);
      // The programs stay cached in the renderer; only this geometry and these materials go.
      geometry.dispose();
    }
  }

  get available() {
    return this.renderer !== null;
  }

  /**
   * Shows a mesh in a panel (replacing what was there), or clears the panel with null.
   * @param {string} panel one of PANELS
   * @param {{ positions: Float32Array, colors: Float32Array | null, triangles: Uint32Array } | null} mesh
   */
  setMesh(panel, mesh) {
    const old = this.meshes[panel];
    if (old) {
      this.scene?.remove(old);
      old.geometry.dispose();
      old.material.dispose();
      this.meshes[panel] = null;
    }
    this.labels[panel].classList.toggle('empty', !mesh);
    if (!mesh || !this.renderer) {
      this.requestRender();
      return;
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(mesh.positions, 3));
    if (mesh.colors) geometry.setAttribute('color', new THREE.BufferAttribute(mesh.colors, 3));
    geometry.setIndex(new THREE.BufferAttribute(mesh.triangles, 1));
    geometry.computeVertexNormals();
    geometry.computeBoundingSphere();
    const coloured = Boolean(mesh.colors) && (this.coloursOn || ALWAYS_COLOURED.has(panel));
    const material = new THREE.MeshStandardMaterial({
      vertexColors: coloured,
      color: coloured ? 0xffffff : 0xb8b0a8,
      roughness: 0.62,
      metalness: 0,
      side: THREE.DoubleSide, // the partial example is open: its inside shows through the hole
    });
    const m = new THREE.Mesh(geometry, material);
    m.name = panel;
    m.visible = false;
    this.scene.add(m);
    this.meshes[panel] = m;
    this.#layout();
    this.requestRender();
  }

  /** Replaces a panel's vertex colours (same count), e.g. the heat map. @returns whether it was done */
  setColors(panel, colors) {
    const m = this.meshes[panel];
    if (!m) return false;
    const col = m.geometry.getAttribute('color');
    if (!col || col.array.length !== colors.length) {
      m.geometry.setAttribute('color', new THREE.BufferAttribute(Float32Array.from(colors), 3));
      this.#applyColourMode(panel);
    } else {
      col.array.set(colors);
      col.needsUpdate = true;
    }
    this.requestRender();
    return true;
  }

  /** Vertex colours on or off (off: a neutral clay, which shows shape alone); heat maps keep theirs. */
  setColoursEnabled(on) {
    this.coloursOn = Boolean(on);
    for (const p of PANELS) this.#applyColourMode(p);
    this.requestRender();
  }

  #applyColourMode(panel) {
    const m = this.meshes[panel];
    if (!m) return;
    const has = Boolean(m.geometry.getAttribute('color'));
    const coloured = has && (this.coloursOn || ALWAYS_COLOURED.has(panel));
    if (m.material.vertexColors !== coloured) {
      m.material.vertexColors = coloured;
      m.material.color.set(coloured ? 0xffffff : 0xb8b0a8);
      m.material.needsUpdate = true;
    }
  }

  /** The panels drawn now, in order. */
  get shownPanels() {
    return this.#shownPanels();
  }

  /** Where a panel is drawn, as fractions of the view ({ left, top, width, height }), or null. */
  cellOf(panel) {
    const shown = this.#shownPanels();
    const i = shown.indexOf(panel);
    if (i < 0) return null;
    const { cols, rows } = grid(shown.length);
    return { left: (i % cols) / cols, top: Math.floor(i / cols) / rows, width: 1 / cols, height: 1 / rows };
  }

  /** The position array of a panel's mesh (live: the next update overwrites it), or null. */
  positionsOf(panel) {
    return this.meshes[panel]?.geometry.getAttribute('position').array ?? null;
  }

  /**
   * Updates a panel's positions (and colours) in place: the same vertex count as shown, same triangles.
   * Falls back to nothing when the panel is empty or the count differs (the caller then uses setMesh).
   * @returns {boolean} whether it was updated
   */
  updateVertices(panel, positions, colors = null, normals = null) {
    const m = this.meshes[panel];
    if (!m) return false;
    const pos = m.geometry.getAttribute('position');
    if (pos.array.length !== positions.length) return false;
    pos.array.set(positions);
    pos.needsUpdate = true;
    const col = m.geometry.getAttribute('color');
    if (colors && col && col.array.length === colors.length) {
      col.array.set(colors);
      col.needsUpdate = true;
    }
    if (normals && normals.length === positions.length) {
      const nor = m.geometry.getAttribute('normal');
      nor.array.set(normals);
      nor.needsUpdate = true;
      m.geometry.computeBoundingSphere();
      this.requestRender();
      return true;
    }
    if (this.view !== 'all' && this.view !== panel) {
      // Not on screen: normals are computed when it is shown.
      m.userData.stale = true;
      return true;
    }
    m.geometry.computeVertexNormals();
    m.geometry.computeBoundingSphere();
    this.requestRender();
    return true;
  }

  /** A copy of a panel's vertex colours (linear RGB), or null (no mesh, or no colours). */
  colorsOf(panel) {
    const c = this.meshes[panel]?.geometry.getAttribute('color');
    return c ? Float32Array.from(c.array) : null;
  }

  /**
   * Draws a face of the model's topology into a 2D canvas (its width × height), from the framed "home"
   * pose of the main view with the same lights, coloured or clay as the colour switch says: the review
   * grid's thumbnails. One offscreen target and mesh are kept and reused for every call.
   * @param {{ positions: Float32Array, colors: Float32Array | null }} face
   * @param {Uint32Array} triangles
   * @param {HTMLCanvasElement} canvas
   * @returns {boolean} whether it was drawn (false without WebGL)
   */
  drawThumbnail(face, triangles, canvas) {
    if (!this.renderer) return false;
    const w = canvas.width, h = canvas.height;
    if (!this.thumb) {
      const [scene, camera] = litScene();
      const material = new THREE.MeshStandardMaterial({ roughness: 0.62, metalness: 0, side: THREE.DoubleSide });
      const mesh = new THREE.Mesh(new THREE.BufferGeometry(), material);
      scene.add(mesh);
      this.thumb = { scene, camera, mesh, target: null, pixels: null };
    }
    const t = this.thumb;
    if (!t.target || t.target.width !== w || t.target.height !== h) {
      t.target?.dispose();
      t.target = new THREE.WebGLRenderTarget(w, h, { samples: 4 });
      t.target.texture.colorSpace = THREE.SRGBColorSpace; // the renderer encodes into it as on screen
      t.pixels = new Uint8Array(4 * w * h);
    }
    const g = t.mesh.geometry;
    const pos = g.getAttribute('position');
    if (!pos || pos.array.length !== face.positions.length || g.getIndex()?.array !== triangles) {
      g.dispose();
      t.mesh.geometry = new THREE.BufferGeometry();
      t.mesh.geometry.setAttribute('position', new THREE.BufferAttribute(Float32Array.from(face.positions), 3));
      t.mesh.geometry.setIndex(new THREE.BufferAttribute(triangles, 1));
    } else {
      pos.array.set(face.positions);
      pos.needsUpdate = true;
    }
    const geometry = t.mesh.geometry;
    const coloured = Boolean(face.colors) && this.coloursOn;
    if (coloured) {
      const col = geometry.getAttribute('color');
      if (col && col.array.length === face.colors.length) {
        col.array.set(face.colors);
        col.needsUpdate = true;
      } else {
        geometry.setAttribute('color', new THREE.BufferAttribute(Float32Array.from(face.colors), 3));
      }
    }
    if (t.mesh.material.vertexColors !== coloured) {
      t.mesh.material.vertexColors = coloured;
      t.mesh.material.needsUpdate = true;
    }
    t.mesh.material.color.set(coloured ? 0xffffff : 0xb8b0a8);
    geometry.computeVertexNormals();
    geometry.computeBoundingSphere();
    t.camera.position.copy(this.home.position);
    t.camera.near = this.camera.near;
    t.camera.far = this.camera.far;
    t.camera.aspect = w / h;
    t.camera.up.set(0, 1, 0);
    t.camera.lookAt(this.home.target);
    t.camera.updateProjectionMatrix();
    const r = this.renderer;
    r.setRenderTarget(t.target);
    r.setScissorTest(false);
    r.clear();
    r.render(t.scene, t.camera);
    r.readRenderTargetPixels(t.target, 0, 0, w, h, t.pixels);
    r.setRenderTarget(null);
    const image = new ImageData(w, h);
    const row = 4 * w;
    for (let y = 0; y < h; ++y) image.data.set(t.pixels.subarray((h - 1 - y) * row, (h - y) * row), y * row); // GL is bottom-up
    canvas.getContext('2d').putImageData(image, 0, 0);
    return true;
  }

  /** 'all' (side by side) or one of PANELS. */
  setView(view) {
    if (view !== 'all' && !PANELS.includes(view)) throw new Error(`unknown view ${view}`);
    this.view = view;
    this.labelLayer.dataset.view = view;
    for (const p of this.#shownPanels()) {
      const m = this.meshes[p];
      if (m?.userData.stale) {
        m.geometry.computeVertexNormals();
        m.geometry.computeBoundingSphere();
        m.userData.stale = false;
      }
    }
    this.#layout();
    this.#resize();
  }

  #layout() {
    const shown = this.#shownPanels();
    const { cols, rows } = grid(shown.length);
    for (const p of PANELS) {
      const i = shown.indexOf(p);
      const label = this.labels[p];
      label.hidden = i < 0;
      if (i < 0) continue;
      label.style.left = `${(100 * (i % cols)) / cols}%`;
      label.style.top = `${(100 * Math.floor(i / cols)) / rows}%`;
      label.style.width = `${100 / cols}%`;
    }
  }

  /**
   * Frames the camera on a mesh (the mean by default): looking at the centre of its bounding box from the
   * front, turned 25° to the face's right and raised 8° so the profile of nose, brows and chin reads,
   * far enough that the box fits the panel with a margin. Becomes the "Reset view" pose.
   */
  frame(panel = 'mean') {
    const m = this.meshes[panel] ?? PANELS.map((p) => this.meshes[p]).find(Boolean);
    if (!m || !this.renderer) return;
    const box = new THREE.Box3().setFromBufferAttribute(m.geometry.getAttribute('position'));
    const centre = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3());
    const aspect = this.#panelAspect();
    const halfFov = THREE.MathUtils.degToRad(FOV_DEG / 2);
    const fitH = (size.y / 2) / Math.tan(halfFov);
    const fitW = (size.x / 2) / (Math.tan(halfFov) * aspect);
    const distance = 1.25 * Math.max(fitH, fitW) + size.z / 2;
    this.home.target.copy(centre);
    const yaw = THREE.MathUtils.degToRad(25);
    const pitch = THREE.MathUtils.degToRad(8);
    this.home.position.set(
      centre.x + distance * Math.sin(yaw) * Math.cos(pitch),
      centre.y + distance * Math.sin(pitch),
      centre.z + distance * Math.cos(yaw) * Math.cos(pitch));
    const radius = Math.max(size.x, size.y, size.z);
    this.camera.near = Math.max(radius * 0.01, distance - radius * 4, 1e-4);
    this.camera.far = distance + radius * 10;
    this.controls.minDistance = radius * 0.3;
    this.controls.maxDistance = distance * 8;
    this.resetView();
  }

  /** Back to the framed pose. */
  resetView() {
    if (!this.renderer) return;
    this.camera.position.copy(this.home.position);
    this.camera.up.set(0, 1, 0);
    this.controls.target.copy(this.home.target);
    this.camera.lookAt(this.home.target);
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.requestRender();
  }

  /**
   * Holds drawing (the page's first load: each panel as it arrives would cost a frame, seconds at 50k
   * vertices in a software renderer) or releases it, drawing once if a frame was asked for meanwhile.
   */
  hold(on) {
    this.held = on;
    if (!on && this.heldFrame) {
      this.heldFrame = false;
      this.requestRender();
    }
  }

  requestRender() {
    if (this.held) {
      this.heldFrame = true;
      return;
    }
    if (!this.renderer || this.renderPending) return;
    this.renderPending = true;
    requestAnimationFrame(() => {
      this.renderPending = false;
      this.render();
    });
  }

  /**
   * The point under the pointer on the face drawn there, in the model's frame and unit, or null (no face
   * there, or the explore / mean panel, which are not the scan's). `clientX`, `clientY`: CSS pixels.
   * `through`: a panel whose face is tried where the one drawn has a hole (the brush restores what it
   * removed from the scan panel by painting over the gap, on the reconstruction's surface there).
   * @returns {{ panel: string, point: [number, number, number] } | null}
   */
  pick(clientX, clientY, { through = null } = {}) {
    if (!this.renderer) return null;
    const rect = this.renderer.domElement.getBoundingClientRect();
    const fx = (clientX - rect.left) / rect.width, fy = (clientY - rect.top) / rect.height;
    if (!(fx >= 0 && fx < 1 && fy >= 0 && fy < 1)) return null;
    const shown = this.#shownPanels();
    const { cols, rows } = grid(shown.length);
    const col = Math.floor(fx * cols), row = Math.floor(fy * rows);
    const panel = shown[row * cols + col];
    const mesh = panel ? this.meshes[panel] : null;
    if (!mesh || panel === 'explore' || panel === 'mean') return null;
    // NDC inside the cell: the camera's aspect is the cell's (render sets it so for every cell).
    const ndc = new THREE.Vector2(2 * (fx * cols - col) - 1, 1 - 2 * (fy * rows - row));
    this.camera.aspect = (rect.width / cols) / Math.max(1, rect.height / rows);
    this.camera.updateProjectionMatrix();
    const ray = new THREE.Raycaster();
    ray.setFromCamera(ndc, this.camera);
    const hitOn = (m) => {
      if (!m) return null;
      const visible = m.visible;
      m.visible = true;
      const hit = ray.intersectObject(m, false)[0];
      m.visible = visible;
      return hit ?? null;
    };
    const hit = hitOn(mesh) ?? (through && through !== panel ? hitOn(this.meshes[through]) : null);
    return hit ? { panel, point: [hit.point.x, hit.point.y, hit.point.z] } : null;
  }

  /** Whether a left-drag turns the view (OrbitControls); off while the brush paints. */
  setTurning(on) {
    if (this.controls) this.controls.enableRotate = on;
  }

  /** Draws now. */
  render() {
    if (!this.renderer) return;
    if (this.held) {
      this.heldFrame = true;
      return;
    }
    const r = this.renderer;
    const size = r.getSize(new THREE.Vector2());
    const shown = this.#shownPanels();
    r.setScissorTest(true);
    r.setViewport(0, 0, size.x, size.y);
    r.setScissor(0, 0, size.x, size.y);
    r.clear();
    const { cols, rows } = grid(shown.length);
    const w = size.x / cols, h = size.y / rows;
    this.camera.aspect = w / Math.max(1, h);
    this.camera.updateProjectionMatrix();
    shown.forEach((panel, i) => {
      const m = this.meshes[panel];
      if (!m) return;
      const col = i % cols, row = Math.floor(i / cols);
      const x = Math.round(col * w), width = Math.round((col + 1) * w) - x;
      const yTop = Math.round(row * h), height = Math.round((row + 1) * h) - yTop;
      const y = size.y - yTop - height; // WebGL counts from the bottom
      r.setViewport(x, y, width, height);
      r.setScissor(x, y, width, height);
      for (const p of PANELS) if (this.meshes[p]) this.meshes[p].visible = p === panel;
      r.render(this.scene, this.camera);
    });
    r.setScissorTest(false);
    this.frames += 1;
    this.lastFrameAt = performance.now();
    this.onFrame?.(shown);
  }

  #shownPanels() {
    if (this.view !== 'all') return [this.view];
    const filled = PANELS.filter((p) => this.meshes[p]);
    return filled.length ? filled : ['mean'];
  }

  #panelAspect() {
    const rect = this.container.getBoundingClientRect();
    const { cols, rows } = grid(this.#shownPanels().length);
    return (Math.max(1, rect.width) / cols) / (Math.max(1, rect.height) / rows);
  }

  #resize() {
    if (!this.renderer) return;
    const rect = this.container.getBoundingClientRect();
    const w = Math.max(1, Math.floor(rect.width)), h = Math.max(1, Math.floor(rect.height));
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = '100%';
    this.renderer.domElement.style.height = '100%';
    this.render();
  }
}

/** Columns and rows of the side-by-side grid for n panels: one row up to 3, else two rows. */
function grid(n) {
  if (n <= 3) return { cols: Math.max(1, n), rows: 1 };
  const cols = Math.ceil(n / 2);
  return { cols, rows: Math.ceil(n / cols) };
}
