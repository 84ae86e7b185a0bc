// Two small live plots of the σ² slider (canvas 2D, no library): df(σ²) and the error on the observed
// part against σ², with (after the brush hid a region) the error on that region beside it: the U-curve,
// its minimum marked. The x axis is the slider's own scale (position 0 = σ² = 0, then logarithmic), so
// the marker moves with the slider; a dashed line marks the model's estimated σ².

const COLORS = { axis: '#5b6472', text: '#a3aab6', line: '#7fb2ff', second: '#ff9a5c', mark: '#f0c674', dot: '#ffffff' };

export class SliderPlot {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{ yLabel: string, format: (y: number) => string }} options
   */
  constructor(canvas, { yLabel, format }) {
    this.canvas = canvas;
    this.yLabel = yLabel;
    this.format = format;
    this.values = null;
    this.second = null;
    this.refPosition = null;
    this.current = null;
  }

  /** The curve: one y per slider position (null/NaN: no value), and where the model's σ² is. */
  setCurve(values, refPosition) {
    this.values = values ? Array.from(values) : null;
    this.refPosition = refPosition;
    this.draw();
  }

  /** A second curve on the same axes (one y per slider position; null: none), its minimum marked. */
  setSecond(values) {
    this.second = values ? Array.from(values) : null;
    this.draw();
  }

  /** The slider position where the second curve is lowest, or null. */
  get secondMinimum() {
    if (!this.second) return null;
    let best = null;
    this.second.forEach((v, i) => { if (Number.isFinite(v) && (best === null || v < this.second[best])) best = i; });
    return best;
  }

  /** The slider's position (the marker). */
  setPosition(position) {
    this.current = position;
    this.draw();
  }

  draw() {
    const c = this.canvas;
    const g = c.getContext('2d');
    if (!g) return;
    const W = c.width, H = c.height;
    g.clearRect(0, 0, W, H);
    g.font = '20px system-ui, sans-serif';
    const left = 62, right = 10, top = 12, bottom = 30;
    const w = W - left - right, h = H - top - bottom;
    g.strokeStyle = COLORS.axis;
    g.lineWidth = 2;
    g.beginPath();
    g.moveTo(left, top); g.lineTo(left, top + h); g.lineTo(left + w, top + h);
    g.stroke();
    const vals = this.values;
    if (!vals || vals.length < 2) {
      g.fillStyle = COLORS.text;
      g.fillText('no data', left + 10, top + h / 2);
      return;
    }
    const finite = vals.concat(this.second ?? []).filter((v) => Number.isFinite(v));
    if (!finite.length) return;
    const ymax = Math.max(...finite) || 1;
    const x = (i) => left + (w * i) / (vals.length - 1);
    const y = (v) => top + h - (h * v) / ymax;
    g.fillStyle = COLORS.text;
    g.textAlign = 'right';
    g.textBaseline = 'middle';
    g.fillText(this.format(ymax), left - 6, top + 4);
    g.fillText('0', left - 6, top + h);
    g.textAlign = 'center';
    g.textBaseline = 'top';
    g.fillText('0', x(0), top + h + 4);
    g.fillText('σ² →', left + w - 24, top + h + 4);
    if (this.refPosition !== null) {
      g.strokeStyle = COLORS.mark;
      g.setLineDash([5, 5]);
      g.beginPath();
      g.moveTo(x(this.refPosition), top); g.lineTo(x(this.refPosition), top + h);
      g.stroke();
      g.setLineDash([]);
    }
    const curve = (values, color) => {
      g.strokeStyle = color;
      g.lineWidth = 3;
      g.beginPath();
      let started = false;
      values.forEach((v, i) => {
        if (!Number.isFinite(v)) return;
        if (!started) { g.moveTo(x(i), y(v)); started = true; } else g.lineTo(x(i), y(v));
      });
      g.stroke();
    };
    curve(vals, COLORS.line);
    if (this.second) {
      curve(this.second, COLORS.second);
      const m = this.secondMinimum;
      if (m !== null) { // a downward triangle over the minimum
        g.fillStyle = COLORS.second;
        g.beginPath();
        g.moveTo(x(m) - 7, y(this.second[m]) - 16); g.lineTo(x(m) + 7, y(this.second[m]) - 16); g.lineTo(x(m), y(this.second[m]) - 4);
        g.fill();
      }
    }
    const p = this.current;
    if (p !== null && Number.isFinite(vals[p])) {
      g.fillStyle = COLORS.dot;
      g.beginPath();
      g.arc(x(p), y(vals[p]), 6, 0, 2 * Math.PI);
      g.fill();
      g.textAlign = x(p) > left + w / 2 ? 'right' : 'left';
      g.textBaseline = 'bottom';
      g.fillText(this.format(vals[p]), x(p) + (x(p) > left + w / 2 ? -10 : 10), Math.max(top + 22, y(vals[p]) - 8));
    }
  }
}
