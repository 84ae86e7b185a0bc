// The σ² slider's scale: integer positions 0..max of an <input type="range">. Position 0 is exactly σ² = 0
// (plain PCA, eq. 6 without regularisation); positions 1..max are logarithmic over
// [σ²_ref·10^-decades, σ²_ref·10^+decades] with `stepsPerDecade` positions per decade, so one arrow key
// press multiplies σ² by 10^(1/stepsPerDecade). σ²_ref is the model's σ² (a slider at `defaultPosition`
// gives exactly that value).

export class Sigma2Scale {
  /**
   * @param {number} sigma2Model the model's σ²_shape (model unit²); when it is 0 or not finite, the scale
   *   is centred on `fallbackRef` and the default position is 0 (a plain model)
   * @param {{ decades?: number, stepsPerDecade?: number, fallbackRef?: number }} options defaults 4, 10, 1e-6
   */
  constructor(sigma2Model, { decades = 4, stepsPerDecade = 10, fallbackRef = 1e-6 } = {}) {
    this.decades = decades;
    this.stepsPerDecade = stepsPerDecade;
    this.regularized = Number.isFinite(sigma2Model) && sigma2Model > 0;
    this.ref = this.regularized ? sigma2Model : fallbackRef;
    this.centre = 1 + decades * stepsPerDecade;
  }

  /** The largest position. */
  get max() {
    return 1 + 2 * this.decades * this.stepsPerDecade;
  }

  /** The position of the model's own σ² (0 for a plain model). */
  get defaultPosition() {
    return this.regularized ? this.centre : 0;
  }

  /** The position of the model's σ² on the scale (for the tick mark), even for a plain model. */
  get refPosition() {
    return this.centre;
  }

  /** σ² at an integer position (clamped to [0, max]). */
  sigma2At(position) {
    const p = Math.min(this.max, Math.max(0, Math.round(Number(position))));
    if (p === 0) return 0;
    if (p === this.centre) return this.ref;
    return this.ref * 10 ** ((p - this.centre) / this.stepsPerDecade);
  }

  /** The nearest position of a σ² ≥ 0. */
  positionOf(sigma2) {
    if (!(sigma2 > 0)) return 0;
    const p = this.centre + Math.round(Math.log10(sigma2 / this.ref) * this.stepsPerDecade);
    return Math.min(this.max, Math.max(1, p));
  }
}

/** σ² as text, e.g. "σ² = 2.51e-6 m²" or "σ² = 0 (plain)". */
export function formatSigma2(sigma2, unit) {
  if (sigma2 === 0) return 'σ² = 0 (plain)';
  return `σ² = ${sigma2.toExponential(2).replace('e+', 'e')} ${unit}²`;
}

/** Millimetres per model unit. */
export function mmPerUnit(unit) {
  return { m: 1000, cm: 10, mm: 1 }[unit] ?? NaN;
}
