// Gradient-opacity editor: the TF's second curve (tf.gradient_opacity), a factor in [0, 1] on each
// sample's extinction as a piecewise-linear function of |grad v| in data units per world length
// (proto/README.md). The x range and the curve drawn are the server's tf.sample answer
// (gradient_opacity: {domain, values, factor, volume}); the page evaluates nothing itself.
// A part of the TF editor (tfeditor.js): its edits go out with the TF.
import { canvasBox, eventPos, plotArea } from './canvasbox.js';

const HIT_RADIUS = 8; // CSS px around a point that grabs it
const PAD = { l: 6, r: 6, t: 6, b: 14 };
const clamp01 = (v) => Math.min(1, Math.max(0, v));
const round = (v) => Number(v.toPrecision(6));

export class GradientOpacityEditor {
  /**
   * @param {{canvas: HTMLCanvasElement, enabled: HTMLInputElement, readout: HTMLElement}} els
   * @param {{onChange: (interacting: boolean) => void}} deps
   */
  constructor(els, { onChange }) {
    this.els = els;
    this.canvas = els.canvas;
    this.ctx = this.canvas.getContext('2d');
    this.onChange = onChange;
    this.points = []; // [[|grad v|, factor]], sorted by |grad v|
    this.enabled = false;
    this.curve = null; // tf.sample's gradient_opacity
    this.selected = -1;
    this.drag = null;
    this._bind();
    this._sync();
  }

  /** The TF's gradient_opacity (or null/absent); does not emit. */
  setJSON(go) {
    const pts = go && Array.isArray(go.points) ? go.points : [];
    this.points = pts.map((p) => [Number(p[0]), Number(p[1])]).sort((a, b) => a[0] - b[0]);
    this.enabled = this.points.length > 0 && go.enabled !== false;
    if (this.selected >= this.points.length) this.selected = -1;
    this._sync();
    this.draw();
  }

  /** What the TF carries: null while there is no curve (a disabled one is kept, enabled: false). */
  getJSON() {
    if (!this.points.length) return null;
    return { points: this.points.map(([g, f]) => [round(g), round(f)]), enabled: this.enabled };
  }

  /** The server's sample of the curve: the x range and what is drawn. */
  setCurve(curve) {
    if (!curve || !Array.isArray(curve.domain) || !Array.isArray(curve.values)) return;
    this.curve = curve;
    this._sync();
    this.draw();
  }

  get domain() { return this.curve ? this.curve.domain : null; }

  // -- editing ----------------------------------------------------------------------
  /** Turning it on without a curve starts from the volume's own gradients (tf.sample: volume, i.e.
   * volume.info gradient): a ramp from 0 at |grad v| = 0 to 1 at their 90th percentile, so flat
   * regions fade and boundaries stay. */
  setEnabled(on) {
    if (on && !this.points.length) {
      const d = this.domain;
      if (!d) return;
      const mid = this.curve.volume && this.curve.volume.p90 > 0 ? this.curve.volume.p90 : d[1] / 2;
      this.points = [[0, 0], [mid, 1]];
    }
    this.enabled = on;
    this._sync();
    this.onChange(false);
  }

  addPoint(g, f) {
    this.points.push([g, f]);
    this.points.sort((a, b) => a[0] - b[0]);
    this.selected = this.points.findIndex((p) => p[0] === g && p[1] === f);
    this.enabled = true;
    this._sync();
    this.onChange(false);
  }

  removePoint(i) {
    if (i < 0 || i >= this.points.length || this.points.length <= 1) return;
    this.points.splice(i, 1);
    this.selected = -1;
    this._sync();
    this.onChange(false);
  }

  movePoint(i, g, f, interacting = false) {
    const d = this.domain || [0, Math.max(1, ...this.points.map((p) => p[0]))];
    const lo = i > 0 ? this.points[i - 1][0] : 0;
    const hi = i < this.points.length - 1 ? this.points[i + 1][0] : d[1];
    this.points[i] = [Math.min(hi, Math.max(lo, g)), clamp01(f)];
    this._sync();
    this.onChange(interacting);
  }

  // -- geometry ---------------------------------------------------------------------
  _box() { return canvasBox(this.canvas); }
  _plot() { return plotArea(this.canvas, PAD); }
  /** CSS px of (|grad v|, factor). */
  toScreen(g, f) {
    const p = this._plot();
    const hi = this.domain ? this.domain[1] : 1;
    return [p.x0 + (g / hi) * p.w, p.y0 + (1 - f) * p.h];
  }
  _fromScreen(sx, sy) {
    const p = this._plot();
    const hi = this.domain ? this.domain[1] : 1;
    return [clamp01((sx - p.x0) / p.w) * hi, clamp01(1 - (sy - p.y0) / p.h)];
  }
  _eventPos(e) { return eventPos(this.canvas, e); }
  _hit(sx, sy) {
    let best = -1;
    let bestD = HIT_RADIUS;
    this.points.forEach(([g, f], i) => {
      const [px, py] = this.toScreen(g, f);
      const d = Math.hypot(px - sx, py - sy);
      if (d <= bestD) { best = i; bestD = d; }
    });
    return best;
  }

  /** Why the scene's renderer cannot apply the curve (null: it can): then a curve cannot be turned on. */
  setUnsupported(note) {
    this.unsupported = note || null;
    this._sync();
  }

  // -- DOM --------------------------------------------------------------------------
  _sync() {
    const { enabled, readout } = this.els;
    enabled.checked = this.enabled;
    enabled.disabled = (!this.points.length && !this.domain) || Boolean(this.unsupported && !this.enabled);
    if (this.unsupported && !this.enabled) {
      readout.textContent = this.unsupported;
      return;
    }
    const sel = this.points[this.selected];
    readout.textContent = sel
      ? `point ${this.selected + 1}/${this.points.length}: |∇v| ${fmt(sel[0])}, factor ${sel[1].toFixed(3)}`
      : this.points.length
        ? `${this.points.length} points — factor on opacity by |∇v| (data units per world unit)${this.enabled ? '' : ', off'}`
        : 'off — tick to scale opacity by the gradient magnitude';
  }

  _bind() {
    const c = this.canvas;
    this.els.enabled.addEventListener('change', () => this.setEnabled(this.els.enabled.checked));
    c.addEventListener('pointerdown', (e) => {
      if (e.button === 2) return;
      c.focus({ preventScroll: true });
      const i = this._hit(...this._eventPos(e));
      this.selected = i;
      this._sync();
      this.draw();
      if (i >= 0) {
        this.drag = { i, pointerId: e.pointerId };
        try { c.setPointerCapture(e.pointerId); } catch (err) { /* pointer already gone */ }
        e.preventDefault();
      }
    });
    c.addEventListener('pointermove', (e) => {
      if (!this.drag || this.drag.pointerId !== e.pointerId) {
        c.style.cursor = this._hit(...this._eventPos(e)) >= 0 ? 'grab' : 'crosshair';
        return;
      }
      this.drag.moved = true;
      this.movePoint(this.drag.i, ...this._fromScreen(...this._eventPos(e)), true);
    });
    const end = (e) => {
      if (!this.drag || this.drag.pointerId !== e.pointerId) return;
      const moved = this.drag.moved;
      this.drag = null;
      if (moved) this.onChange(false);
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('dblclick', (e) => {
      const [sx, sy] = this._eventPos(e);
      if (this._hit(sx, sy) >= 0 || !this.domain) return;
      this.addPoint(...this._fromScreen(sx, sy));
    });
    c.addEventListener('contextmenu', (e) => {
      e.preventDefault();
      this.removePoint(this._hit(...this._eventPos(e)));
    });
    c.addEventListener('keydown', (e) => {
      if (e.key === 'Delete' || e.key === 'Backspace') { e.preventDefault(); this.removePoint(this.selected); }
    });
    new ResizeObserver(() => this.draw()).observe(c);
  }

  draw() {
    const c = this.canvas;
    const r = this._box();
    const dpr = window.devicePixelRatio || 1;
    const W = Math.max(1, Math.round(r.width * dpr));
    const H = Math.max(1, Math.round(r.height * dpr));
    if (c.width !== W || c.height !== H) { c.width = W; c.height = H; }
    const g = this.ctx;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.fillStyle = '#101216';
    g.fillRect(0, 0, r.width, r.height);
    const p = this._plot();
    g.strokeStyle = 'rgba(255, 255, 255, 0.06)';
    g.lineWidth = 1;
    for (const f of [0.5]) {
      const y = Math.round(p.y0 + (1 - f) * p.h) + 0.5;
      g.beginPath(); g.moveTo(p.x0, y); g.lineTo(p.x0 + p.w, y); g.stroke();
    }
    const cv = this.curve;
    if (cv && cv.volume) {
      // The volume's 50th to 99th percentile of |grad v| (volume.info gradient): where most of its voxels lie.
      g.fillStyle = 'rgba(150, 160, 175, 0.18)';
      const [x0] = this.toScreen(cv.volume.p50, 0);
      const [x1] = this.toScreen(Math.min(cv.volume.p99, cv.domain[1]), 0);
      g.fillRect(x0, p.y0, Math.max(1, x1 - x0), p.h);
    }
    if (cv && cv.values.length > 1) {
      g.strokeStyle = this.enabled ? '#7fd4ff' : 'rgba(127, 212, 255, 0.35)';
      g.lineWidth = 1.5;
      g.beginPath();
      cv.values.forEach((v, i) => {
        const [x, y] = this.toScreen(v, clamp01(cv.factor[i]));
        if (i) g.lineTo(x, y); else g.moveTo(x, y);
      });
      g.stroke();
    }
    this.points.forEach(([gm, f], i) => {
      const [x, y] = this.toScreen(gm, f);
      g.beginPath();
      g.arc(x, y, i === this.selected ? 5.5 : 4, 0, 2 * Math.PI);
      g.fillStyle = this.enabled ? '#7fd4ff' : '#4a5a66';
      g.fill();
      g.lineWidth = i === this.selected ? 2.5 : 1.2;
      g.strokeStyle = i === this.selected ? '#ffcc33' : '#f0f0f0';
      g.stroke();
    });
    g.fillStyle = '#8a93a3';
    g.font = '10px system-ui, sans-serif';
    g.textBaseline = 'bottom';
    g.textAlign = 'left';
    g.fillText('|∇v| 0', p.x0, r.height);
    g.textAlign = 'right';
    if (this.domain) g.fillText(fmt(this.domain[1]), p.x0 + p.w, r.height);
  }
}

function fmt(v) {
  const a = Math.abs(v);
  if (a !== 0 && (a < 0.01 || a >= 1e5)) return v.toExponential(2);
  return String(Math.round(v * 100) / 100);
}
