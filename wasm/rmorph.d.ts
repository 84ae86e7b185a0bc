// Types of rmorph's JavaScript API (wasm/rmorph.js over the embind module). Every method that can fail on
// user data throws a real `Error` whose message names the file and the problem.

/** A triangle mesh crossing the JS boundary: flat, GL-ready arrays (copies, owned by JS). */
/** A fitted scan's pose, model → scan: x_scan = scale·R·x_model + translation (scan units; R row-major). */
export interface ScanPose { scale: number; rotation: Float64Array; translation: Float64Array; }

export interface MeshData {
  /** 3·n positions, x y z per vertex, in the model's unit (see ModelInfo.unit). */
  positions: Float32Array;
  /** 3·n linear RGB in [0, 1], or null when the mesh has no colour. */
  colors: Float32Array | null;
  /** 3·f vertex indices, counter-clockwise seen from outside. */
  triangles: Uint32Array;
  /** n flags, 1 observed / 0 missing, or null when every vertex is observed. */
  valid: Uint8Array | null;
}

/** The files a scan refers to, by name (a base name, or a path relative to the scan's folder). */
export type RelatedFiles = Map<string, Uint8Array> | Record<string, Uint8Array>;

/** readScan's mesh, with which related files the reader used and which it asked for in vain. */
export interface ScanData extends MeshData {
  related: { used: string[]; missing: string[] };
}

/**
 * The entry of `related` a scan means by `wanted` (the name written in it): the same name ("./" and
 * backslashes aside), else the first with the same base name ignoring case; null when there is none.
 */
export function findRelated(related: RelatedFiles | [string, Uint8Array][], wanted: string): [string, Uint8Array] | null;

/** One HDF5 dataset: dimensions (row-major) and values. */
export interface StatismoArray {
  dims: number[];
  values: ArrayLike<number>;
}
/** A statismo group (shape, color, expression) as stored; any member may be absent. */
export interface StatismoGroup {
  mean?: StatismoArray;
  basis?: StatismoArray;
  variance?: StatismoArray;
  noiseVariance?: number;
  points?: StatismoArray;
  cells?: StatismoArray;
  majorVersion?: number;
  minorVersion?: number;
}
/** core/include/rmorph/io/statismo.hpp's StatismoContent, plus the length unit (default "mm"). */
export interface StatismoContent {
  majorVersion?: number;
  minorVersion?: number;
  shape?: StatismoGroup;
  color?: StatismoGroup;
  expression?: StatismoGroup;
  landmarksJson?: string;
  landmarksText?: string;
  /** metadata/rmorph/unit: the unit rmorph's export wrote. */
  fileUnit?: string;
  /** The length unit to use (overrides fileUnit; default fileUnit, else "mm"). */
  unit?: 'm' | 'cm' | 'mm';
}

export interface ModelInfo {
  vertices: number;
  triangles: number;
  shapeComponents: number;
  textureComponents: number;
  /** Expression components (a Basel Face Model's `expression` group; 0 for most models). */
  expressionComponents: number;
  /** Named landmarks the model carries. */
  landmarks: number;
  /** σ² of the shape model (eq. 5), in unit². */
  sigma2Shape: number;
  /** σ² of the texture model, linear RGB². */
  sigma2Texture: number;
  /** Length unit of the model ("m", "cm", "mm"). */
  unit: string;
  examples: number;
  generator: string;
  /** Standard deviations wᵢ of the shape components (wᵢ² = variance along axis i), unit. */
  shapeStddev: Float64Array;
}

export interface Model {
  readonly info: ModelInfo;
  /** The mean face s̄, t̄ (all vertices valid). */
  mean(): MeshData;
  /** Effective degrees of freedom of the shape model, eq. 7: Σ wᵢ²/(wᵢ² + σ²). σ² ≥ 0. */
  df(sigma2: number): number;
  /**
   * Sets the example to reconstruct: a mesh in the model's topology (n vertices) whose `valid` marks the
   * observed vertices. Factorises eq. 8 once; reconstruct() then costs O(k²) + O(nk) per call.
   * Throws on a wrong vertex count, NaN at an observed vertex, or no observed vertex.
   */
  setExample(example: MeshData): void;
  /**
   * The regularized reconstruction of the current example (eq. 6 / eq. 8) at σ²_shape (and σ²_texture,
   * default the model's), every vertex valid. Throws if no example is set or σ² < 0.
   */
  reconstruct(sigma2Shape: number, sigma2Texture?: number): MeshData;
  /**
   * positions (and colors unless `withColors` is false, default true) of reconstruct() and area-weighted
   * vertex normals, no triangles copied: the σ² slider's hot path (colours depend on σ²_texture only).
   */
  reconstructArrays(sigma2Shape: number, sigma2Texture?: number, withColors?: boolean,
                    into?: { positions?: Float32Array, normals?: Float32Array }):
    { positions: Float32Array, colors: Float32Array | null, normals: Float32Array };
  /** RMS distance (model unit) between the example and its reconstruction over the observed vertices. */
  observedRms(sigma2Shape: number): number;
  /** The mesh as a GLB (POSITION, NORMAL, COLOR_0; metres), e.g. the current reconstruction. */
  exportGlb(mesh: MeshData): Uint8Array;
  /**
   * The mesh as 'glb' (metres), 'ply' or 'obj' (the frame's unit): in the model's frame with `pose` null,
   * else in a fitted scan's frame (the `pose` fitFinish gave: x_scan = scale·R·x_model + t).
   */
  exportMesh(mesh: MeshData, format: 'glb' | 'ply' | 'obj', pose?: ScanPose | null): Uint8Array;
  /** The model itself as an rmorph model GLB. */
  modelGlb(): Uint8Array;
  /**
   * Starts fitting a scan in any topology, frame and unit (core/fit Fitter::create: the landmark-free
   * alignment runs in this call and reports to `onProgress(phase, fraction, message)`). Throws on a scan
   * with no usable triangle or a failed alignment (the message names `name`).
   */
  fitBegin(scan: MeshData, name?: string, options?: FitOptions,
           onProgress?: (phase: string, fraction: number, message: string) => void): { iterations: number };
  /** One Gauss–Newton step of the fit in progress; rms in scan units. */
  fitStep(): FitStep;
  /**
   * Ends the fit: its outcome, and the current example becomes the scan resampled into the model's
   * topology (`warped`), so reconstruct() gives eq. 8 at any σ² on the observed part.
   */
  fitFinish(): FitOutcome;
  /** Drops a fit in progress. */
  fitAbort(): void;
  /** Coefficients α̂(σ²), β̂(σ²) of the current example's reconstruction (eq. 8). */
  coefficients(sigma2Shape: number, sigma2Texture?: number): { alpha: Float64Array, beta: Float64Array, gamma: Float64Array };
  /** instance(factor·α, factor·β) (eq. 10; shorter vectors zero-padded): caricature 2, anti-face −1. */
  caricature(alpha: Float64Array, beta: Float64Array, factor?: number): MeshData;
  /**
   * The current example completed by its reconstruction at σ² (core/fit complete): observed vertices
   * kept, missing ones from the model, blended at the border; `observed` is the provenance (1 = data).
   */
  complete(sigma2Shape: number, sigma2Texture?: number): { mesh: MeshData, observed: Uint8Array };
  /** Frees the wasm memory; the object is unusable afterwards. */
  delete(): void;
}

export interface FitOptions {
  /** Gauss–Newton steps (default 40). */
  iterations?: number;
  /** Seed of the random vertex subsets (default 1). */
  seed?: number;
  /** The scan's units per metre (1000 for mm); guessed from its size when absent. */
  unitsPerMetre?: number;
}

export interface FitStep {
  iteration: number;
  done: boolean;
  components: number;
  samples: number;
  matched: number;
  /** RMS point-to-plane residual before the step, scan units. */
  rms: number;
}

export interface FitOutcome {
  /** The SND approximation instance(α, β), model frame and unit. */
  approximation: MeshData;
  /** The scan resampled into model topology (model frame and unit), `valid` 0 where nothing matched. */
  warped: MeshData;
  /** The scan's own positions mapped into the model's frame and unit (its triangles are the caller's). */
  scan: Float32Array;
  /** n: closest distance of each approximation vertex to the scan, model unit; -1 where unmatched. */
  distance: Float32Array;
  matchedFraction: number;
  /** RMS distance approximation → scan over the matched vertices, model unit. */
  observedRms: number;
  /** Scale of the model → scan similarity (scan units per model unit). */
  poseScale: number;
  /** model → scan, for exportMesh in the scan's frame. */
  pose: ScanPose;
  /** Why the fit may be poor (little overlap, a large residual, a scale at its bound); empty when none. */
  warnings: string[];
  /** The scan's triangles wind clockwise seen from outside; the fit took its normals reversed. */
  scanInsideOut: boolean;
  /** Where the alignment's scale came from: "unit guess", "size x1", "size x2.5". */
  scaleSource?: string;
  alpha: Float64Array;
  beta: Float64Array;
}

export interface Rmorph {
  /** Parses an rmorph model GLB. Throws e.g. "model.glb: not an rmorph model (no asset.extras.rmorph)". */
  loadModel(bytes: Uint8Array, name?: string): Model;
  /**
   * A statismo / Basel Face Model file's content, read by an HDF5 reader on the JS side (the page uses
   * h5wasm: web/statismo.js), validated and converted by the core (io::model_from_statismo). Throws an
   * Error "NAME: …" naming the dataset at fault.
   */
  loadStatismo(content: StatismoContent, name?: string): Model;
  /** Parses a PLY (ascii or binary) into a mesh, `valid` from a `uchar valid` property. */
  readPly(bytes: Uint8Array, name?: string): MeshData;
  /**
   * Parses a scan in any format rmorph reads — PLY, OBJ (`v x y z r g b` colours, or the .mtl's map_Kd
   * texture when given in `related`), STL (ascii or binary, welded), glTF/GLB (all triangle primitives
   * of the default scene, node transforms applied, COLOR_0 or base colour texture; external buffers and
   * images from `related`) — chosen by magic bytes, then by `name`'s extension. Colours are linear RGB,
   * the same as the CLI's from the scan's folder. A Draco-compressed glTF/GLB (its buffers in `related`
   * too) is decoded with the decoder given to setDracoDecoder (or createRmorph's options).
   * `related`: the files the scan refers to, name → bytes, found by findRelated (the name written in
   * the scan, else the same base name ignoring case). An OBJ whose .mtl or texture is not given is read
   * without its colours (`related.missing` says which); a glTF whose part is not given is an Error.
   * Throws an Error naming `name`, the element and the problem, e.g. "scan.obj: line 12: face refers to
   * vertex 9 but there are 8", "scan.gltf: buffer 0 refers to scan.bin, which was not found beside it".
   */
  readScan(bytes: Uint8Array, name?: string, related?: RelatedFiles): ScanData;
  /** The npm `draco3d` decoder module (`await draco3d.createDecoderModule()`), for Draco GLBs. */
  setDracoDecoder(decoderModule: object): void;
}

export interface RmorphOptions {
  /** The npm `draco3d` decoder module, as for Rmorph.setDracoDecoder. */
  dracoDecoder?: object;
}

/**
 * Instantiates the module. `factory` is the Emscripten factory (the default export of rmorph_web.js in
 * the page, or require('rmorph_node.js') in node); `moduleArgs` is passed to it (e.g. { wasmBinary }).
 */
export function createRmorph(factory: (args?: object) => Promise<unknown>, moduleArgs?: object,
                             options?: RmorphOptions): Promise<Rmorph>;
