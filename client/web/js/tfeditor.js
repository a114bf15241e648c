// Transfer-function editor over the log histogram: control points (x = data value,
// y = opacity per reference step) or one of the server's basis forms (thesis Eqs. 3.20-3.23)
// with a colormap. The curve shown is the server's tf.sample of the TF being edited: the page
// evaluates no basis function and holds no colormap. Emits the protocol's tf JSON through onChange.

import { GradientOpacityEditor } from './gradientopacity.js';
import { TfSampler } from './tfsample.js';
import { canvasBox, eventPos, plotArea } from './canvasbox.js';

const HIT_RADIUS = 8; // CSS px around a control point that grabs it
const PAD = { l: 6, r: 6, t: 8, b: 16 }; // CSS px: room for the points and the axis labels
const SLIDER_STEPS = 200; // a basis parameter's slider moves in (max - min) / 200
const MIN_SAMPLES = 64;
const MAX_SAMPLES = 1024;

function getPath(obj, key) {
  return key.split('.').reduce((o, k) => (o && typeof o === 'object' ? o[k] : undefined), obj);
}
function setPath(obj, key, value) {
  const parts = key.split('.');
  let o = obj;
  for (const k of parts.slice(0, -1)) o = (o[k] = o[k] && typeof o[k] === 'object' ? o[k] : {});
  o[parts[parts.length - 1]] = value;
}

/** A basis of `form` ({kind, params: [{name, default}]}) at the server's defaults; dotted names nest. */
export function defaultBasis(form) {
  const basis = { kind: form.kind };
  for (const p of form.params) if (Number.isFinite(p.default)) setPath(basis, p.name, p.default);
  return basis;
}

const toHex = (rgb) => '#' + rgb.slice(0, 3).map((c) => Math.round(Math.min(1, Math.max(0, c)) * 255).toString(16).padStart(2, '0')).join('');
const fromHex = (hex) => [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255);
const clamp01 = (v) => Math.min(1, Math.max(0, v));

export class TFEditor {
  /**
   * @param {{canvas: HTMLCanvasElement, mode: HTMLSelectElement, color: HTMLInputElement,
   *          colormap: HTMLSelectElement, basisBox: HTMLElement, basisSliders: HTMLElement, pointBox: HTMLElement,
   *          opacityScale: HTMLInputElement, readout: HTMLElement,
   *          gradient?: {canvas: HTMLCanvasElement, enabled: HTMLInputElement, readout: HTMLElement}} els
   *   gradient: the elements of the gradient-opacity curve's editor (gradientopacity.js)
   * @param {{onChange: (tf: object, opts: {interacting: boolean}) => void,
   *          sample: (tf: object, n: number) => Promise<object>, onError: (e: Error) => void}} deps
   *   sample is tf.sample: {domain, n, values, color, opacity, gradient_opacity}
   */
  constructor(els, { onChange, sample, onError }) {
    this.els = els;
    this.onChange = onChange;
    this.canvas = els.canvas;
    this.ctx = this.canvas.getContext('2d');
    this.sampler = new TfSampler(sample, (res, tf) => this._sampled(res, tf), onError);
    this.forms = new Map(); // kind -> {kind, label, params} from server.hello
    this.histogram = null; // {bins, range, log}
    this.domain = [0, 1];
    this.valueDomain = null; // the volume's value range, from the histogram
    this.mode = 'points'; // or a basis kind
    this.points = [];
    this.basis = null;
    this.colormap = null;
    this.opacityScale = 1;
    this.curve = null; // the newest tf.sample answer: what the canvas shows
    this.selected = -1;
    this.drag = null;
    this.hasTf = false;
    // The second curve (tf.gradient_opacity): its edits go out with the TF.
    this.gradient = els.gradient ? new GradientOpacityEditor(els.gradient, { onChange: (i) => this._emit(i) }) : null;
    this._bind();
  }

  // -- model ------------------------------------------------------------------------
  /** The basis forms and colormaps the server offers (Capabilities). */
  setCapabilities(caps) {
    this.forms = new Map(caps.basisForms().map((f) => [f.kind, f]));
    const { mode, colormap } = this.els;
    mode.replaceChildren(new Option('Control points', 'points'),
      ...[...this.forms.values()].map((f) => new Option(f.label, f.kind)));
    colormap.replaceChildren(...caps.colormaps.map((n) => new Option(n, n)));
    if (this.colormap) this._ensureOption(colormap, this.colormap);
    if (this.mode !== 'points') this._ensureOption(mode, this.mode);
    this.els.basisSliders.dataset.form = '';
    this._syncControls();
  }

  setHistogram(hist, valueRange) {
    this.histogram = hist || null;
    const r = (hist && hist.range) || valueRange;
    if (r && r.length === 2 && r[1] > r[0]) this.valueDomain = this.domain = [Number(r[0]), Number(r[1])];
    this.curve = null;
    this.draw();
  }

  /** Adopt a normalised tf JSON (the scene's, a preset's, a link's); does not emit onChange. */
  setTF(tf) {
    if (!tf || typeof tf !== 'object') return;
    // A TF without a domain spans the volume's value range (proto/README.md).
    if (Array.isArray(tf.domain) && tf.domain.length === 2 && tf.domain[1] > tf.domain[0]) this.domain = tf.domain.map(Number);
    else if (this.valueDomain) this.domain = [...this.valueDomain];
    if (Number.isFinite(tf.opacity_scale)) this.opacityScale = tf.opacity_scale;
    if (typeof tf.colormap === 'string') {
      this._ensureOption(this.els.colormap, tf.colormap);
      this.colormap = tf.colormap;
    }
    if (Array.isArray(tf.points) && tf.points.length >= 1) {
      this.mode = 'points';
      this.points = tf.points
        .map((p) => ({ x: Number(p.x), rgba: [0, 1, 2, 3].map((k) => Number((p.rgba || [])[k] ?? (k === 3 ? 0 : 1))) }))
        .sort((a, b) => a.x - b.x);
    } else if (tf.basis && typeof tf.basis.kind === 'string') {
      this.mode = tf.basis.kind;
      this._ensureOption(this.els.mode, this.mode);
      this.basis = JSON.parse(JSON.stringify(tf.basis));
    }
    if (this.gradient) this.gradient.setJSON(tf.gradient_opacity || null);
    this.hasTf = true;
    this.selected = -1;
    this._syncControls();
    this._resample();
  }

  /** The protocol's tf JSON for the current state. */
  getTF() {
    const base = { domain: [...this.domain], opacity_scale: this.opacityScale };
    const go = this.gradient && this.gradient.getJSON();
    if (go) base.gradient_opacity = go;
    if (this.mode === 'points') {
      return { ...base, points: this.points.map((p) => ({ x: round(p.x), rgba: p.rgba.map(round) })) };
    }
    const out = { ...base, basis: JSON.parse(JSON.stringify(this.basis)) };
    if (this.colormap) out.colormap = this.colormap;
    return out;
  }

  /** Redraw and report the TF; `interacting` marks intermediate states of a drag. */
  _emit(interacting = false) {
    this._resample();
    this.draw();
    this.onChange(this.getTF(), { interacting });
  }

  /** Ask the server for the curve of the TF as it is now. */
  _resample() {
    if (!this.hasTf) return;
    const n = Math.max(MIN_SAMPLES, Math.min(MAX_SAMPLES, Math.round(this._plot().w * (window.devicePixelRatio || 1))));
    this.sampler.request(this.getTF(), n);
  }

  _sampled(res, tf) {
    if (!res || !Array.isArray(res.values) || !Array.isArray(res.opacity) || !Array.isArray(res.color)) return;
    this.curve = { ...res, tf };
    if (this.gradient) this.gradient.setCurve(res.gradient_opacity);
    if (!(Array.isArray(tf.domain) && tf.domain.length === 2) && Array.isArray(res.domain)) this.domain = res.domain.map(Number);
    this.draw();
  }

  // -- geometry ---------------------------------------------------------------------
  _box() { return canvasBox(this.canvas); }
  _plot() { return plotArea(this.canvas, PAD); }
  _toScreen(x, a) {
    const p = this._plot();
    const [lo, hi] = this.domain;
    return [p.x0 + ((x - lo) / (hi - lo)) * p.w, p.y0 + (1 - a) * p.h];
  }
  _fromScreen(sx, sy) {
    const p = this._plot();
    const [lo, hi] = this.domain;
    const t = clamp01((sx - p.x0) / p.w);
    return [lo + t * (hi - lo), clamp01(1 - (sy - p.y0) / p.h)];
  }
  _eventPos(e) { return eventPos(this.canvas, e); }
  // The curve shows opacity with opacity_scale applied (as tf.sample gives it); a handle sits
  // on the curve, so its height is the point's opacity times the scale.
  _shown(a) { return clamp01(a * (this.opacityScale > 0 ? this.opacityScale : 1)); }
  _unshown(y) { return clamp01(y / (this.opacityScale > 0 ? this.opacityScale : 1)); }
  _hit(sx, sy) {
    let best = -1;
    let bestD = HIT_RADIUS;
    this.points.forEach((p, i) => {
      const [px, py] = this._toScreen(p.x, this._shown(p.rgba[3]));
      const d = Math.hypot(px - sx, py - sy);
      if (d <= bestD) { best = i; bestD = d; }
    });
    return best;
  }

  /** Colour of the points TF at data value x, for a new point (linear between its neighbours). */
  _pointsAt(x) {
    const pts = this.points;
    if (!pts.length) return [1, 1, 1, 0];
    if (x <= pts[0].x) return pts[0].rgba;
    for (let i = 1; i < pts.length; i++) {
      if (x <= pts[i].x) {
        const a = pts[i - 1];
        const b = pts[i];
        const f = b.x > a.x ? (x - a.x) / (b.x - a.x) : 0;
        return a.rgba.map((c, k) => c + (b.rgba[k] - c) * f);
      }
    }
    return pts[pts.length - 1].rgba;
  }

  /**
   * Few control points that follow the server's curve: start with the ends and keep adding
   * the sample the piecewise-linear fit misses most (opacity weighted 4× over colour), so
   * narrow Gaussian peaks survive the conversion.
   */
  _pointsFromCurve(maxPoints = 24, tolerance = 0.004) {
    const c = this.curve;
    if (!c || c.values.length < 2) return this.points.length ? this.points : null;
    const n = c.values.length;
    const s = this.opacityScale > 0 ? this.opacityScale : 1;
    const samples = c.values.map((_, i) => [...c.color[i].slice(0, 3), clamp01(c.opacity[i] / s)]);
    const keep = [0, n - 1];
    const err = (i, a, b) => {
      const f = (c.values[i] - c.values[a]) / (c.values[b] - c.values[a] || 1);
      let e = 0;
      for (let k = 0; k < 4; k++) {
        const d = Math.abs(samples[i][k] - (samples[a][k] + (samples[b][k] - samples[a][k]) * f));
        e = Math.max(e, k === 3 ? 4 * d : d * Math.max(samples[i][3], 0.05));
      }
      return e;
    };
    while (keep.length < maxPoints) {
      keep.sort((p, q) => p - q);
      let best = -1;
      let bestE = tolerance;
      for (let j = 0; j + 1 < keep.length; j++) {
        for (let i = keep[j] + 1; i < keep[j + 1]; i++) {
          const e = err(i, keep[j], keep[j + 1]);
          if (e > bestE) { bestE = e; best = i; }
        }
      }
      if (best < 0) break;
      keep.push(best);
    }
    keep.sort((p, q) => p - q);
    return keep.map((i) => ({ x: round(c.values[i]), rgba: samples[i].map((v) => round(clamp01(v))) }));
  }

  // -- editing ----------------------------------------------------------------------
  addPoint(x, a) {
    const rgb = this._pointsAt(x).slice(0, 3);
    this.points.push({ x, rgba: [...rgb, a] });
    this.points.sort((p, q) => p.x - q.x);
    this.selected = this.points.findIndex((p) => p.x === x && p.rgba[3] === a);
    this._syncControls();
    this._emit();
  }

  removePoint(i) {
    if (i < 0 || i >= this.points.length || this.points.length <= 2) return;
    this.points.splice(i, 1);
    this.selected = -1;
    this._syncControls();
    this._emit();
  }

  movePoint(i, x, a, interacting = false) {
    const lo = i > 0 ? this.points[i - 1].x : this.domain[0];
    const hi = i < this.points.length - 1 ? this.points[i + 1].x : this.domain[1];
    this.points[i].x = Math.min(hi, Math.max(lo, x));
    this.points[i].rgba[3] = clamp01(a);
    this._syncControls();
    this._emit(interacting);
  }

  // -- DOM --------------------------------------------------------------------------
  _ensureOption(sel, name) {
    if (![...sel.options].some((o) => o.value === name)) sel.add(new Option(name, name));
  }

  _syncControls() {
    const { mode, color, colormap, basisBox, pointBox, opacityScale, readout } = this.els;
    mode.value = this.mode;
    if (this.colormap) colormap.value = this.colormap;
    opacityScale.value = String(this.opacityScale);
    const out = opacityScale.parentElement.querySelector('output');
    if (out) out.value = Number(this.opacityScale).toFixed(2);
    const isPoints = this.mode === 'points';
    pointBox.hidden = !isPoints;
    basisBox.hidden = isPoints;
    const sel = this.points[this.selected];
    color.disabled = !isPoints || !sel;
    if (sel) color.value = toHex(sel.rgba);
    const form = this.forms.get(this.mode);
    readout.textContent = isPoints
      ? (sel ? `point ${this.selected + 1}/${this.points.length}: value ${fmt(sel.x)}, opacity ${sel.rgba[3].toFixed(3)}`
        : `${this.points.length} points — drag, double-click adds, right-click or Delete removes`)
      : (form && form.description) || `${this.mode} on [${fmt(this.domain[0])}, ${fmt(this.domain[1])}]`;
    if (!isPoints) this._buildSliders();
  }

  _buildSliders() {
    const box = this.els.basisSliders;
    const form = this.forms.get(this.mode);
    if (!form) { box.replaceChildren(); box.dataset.form = ''; return; }
    if (box.dataset.form !== this.mode) {
      box.replaceChildren();
      box.dataset.form = this.mode;
      for (const p of form.params) {
        const id = `basis-${p.name.replace(/\./g, '-')}`;
        const row = document.createElement('div');
        row.className = 'row slider';
        const label = document.createElement('label');
        label.htmlFor = id;
        label.textContent = p.label;
        label.title = `${p.label} (${p.name}, default ${p.default})`;
        const input = document.createElement('input');
        const step = (p.max - p.min) / SLIDER_STEPS;
        Object.assign(input, { type: 'range', id, min: p.min, max: p.max, step: Number.isFinite(step) && step > 0 ? step : 'any' });
        input.dataset.key = p.name;
        const out = document.createElement('output');
        out.htmlFor = id;
        input.addEventListener('input', () => {
          setPath(this.basis, p.name, Number(input.value));
          out.value = fmtParam(Number(input.value));
          this._emit(true);
        });
        input.addEventListener('change', () => this._emit(false));
        row.append(label, input, out);
        box.append(row);
      }
    }
    for (const input of box.querySelectorAll('input')) {
      const v = getPath(this.basis, input.dataset.key);
      input.value = String(v ?? input.min);
      input.nextElementSibling.value = fmtParam(Number(v ?? input.min));
    }
  }

  _bind() {
    const c = this.canvas;
    const { mode, color, colormap, opacityScale } = this.els;
    mode.addEventListener('change', () => {
      const m = mode.value;
      const form = this.forms.get(m);
      if (form && (!this.basis || this.basis.kind !== m)) this.basis = defaultBasis(form);
      if (m === 'points' && this.mode !== 'points') {
        // Turn the server's curve into editable points so the look carries over.
        const pts = this._pointsFromCurve();
        if (pts) this.points = pts;
      }
      if (m !== 'points' && !this.colormap && colormap.options.length) this.colormap = colormap.options[0].value;
      this.mode = m;
      this.selected = -1;
      this._syncControls();
      this._emit();
    });
    colormap.addEventListener('change', () => { this.colormap = colormap.value; this._emit(); });
    opacityScale.addEventListener('input', () => { this.opacityScale = Number(opacityScale.value); this._syncControls(); this._emit(true); });
    opacityScale.addEventListener('change', () => this._emit(false));
    color.addEventListener('input', () => {
      const p = this.points[this.selected];
      if (!p) return;
      p.rgba = [...fromHex(color.value), p.rgba[3]];
      this._emit();
    });

    c.addEventListener('pointerdown', (e) => {
      if (this.mode !== 'points') return;
      c.focus({ preventScroll: true });
      const [sx, sy] = this._eventPos(e);
      const i = this._hit(sx, sy);
      if (e.button === 2) return; // handled by contextmenu
      this.selected = i;
      this._syncControls();
      this.draw();
      if (i >= 0) {
        this.drag = { i, pointerId: e.pointerId };
        try { c.setPointerCapture(e.pointerId); } catch (err) { /* pointer already gone */ }
        e.preventDefault();
      }
    });
    c.addEventListener('pointermove', (e) => {
      if (!this.drag || this.drag.pointerId !== e.pointerId) {
        if (this.mode === 'points') c.style.cursor = this._hit(...this._eventPos(e)) >= 0 ? 'grab' : 'crosshair';
        return;
      }
      const [x, y] = this._fromScreen(...this._eventPos(e));
      this.drag.moved = true;
      this.movePoint(this.drag.i, x, this._unshown(y), true);
    });
    const end = (e) => {
      if (!this.drag || this.drag.pointerId !== e.pointerId) return;
      const moved = this.drag.moved;
      this.drag = null;
      if (moved) this._emit(false); // the drag's last state, at full quality
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('dblclick', (e) => {
      if (this.mode !== 'points') return;
      const [sx, sy] = this._eventPos(e);
      if (this._hit(sx, sy) >= 0) return;
      const [x, y] = this._fromScreen(sx, sy);
      this.addPoint(x, this._unshown(y));
    });
    c.addEventListener('contextmenu', (e) => {
      e.preventDefault();
      if (this.mode !== 'points') return;
      this.removePoint(this._hit(...this._eventPos(e)));
    });
    c.addEventListener('keydown', (e) => {
      if (this.mode !== 'points') return;
      const n = this.points.length;
      if (e.key === 'Tab' || !n) return;
      if (e.key === 'Delete' || e.key === 'Backspace') { e.preventDefault(); this.removePoint(this.selected); return; }
      if (e.key === 'PageDown' || e.key === 'PageUp') {
        e.preventDefault();
        this.selected = ((this.selected < 0 ? -1 : this.selected) + (e.key === 'PageUp' ? 1 : -1) + n) % n;
        this._syncControls();
        this.draw();
        return;
      }
      const p = this.points[this.selected];
      if (!p) return;
      const dx = (this.domain[1] - this.domain[0]) * (e.shiftKey ? 0.05 : 0.01);
      const da = e.shiftKey ? 0.05 : 0.01;
      const mv = { ArrowLeft: [-dx, 0], ArrowRight: [dx, 0], ArrowUp: [0, da], ArrowDown: [0, -da] }[e.key];
      if (!mv) return;
      e.preventDefault();
      this.movePoint(this.selected, p.x + mv[0], p.rgba[3] + mv[1]);
    });
    let width = 0;
    new ResizeObserver(() => {
      const w = Math.round(this._plot().w);
      if (w !== width) { width = w; this._resample(); }
      this.draw();
    }).observe(c);
    this._syncControls();
  }

  // -- drawing ----------------------------------------------------------------------
  /** Screen points [x, y] (CSS px) of the curve as drawn, from tf.sample's values and opacity. */
  curvePath() {
    const c = this.curve;
    if (!c) return [];
    return c.values.map((v, i) => this._toScreen(v, clamp01(c.opacity[i])));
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
    g.clearRect(0, 0, r.width, r.height);
    g.fillStyle = '#101216';
    g.fillRect(0, 0, r.width, r.height);
    const p = this._plot();

    // Grid: quarter opacities, faint.
    g.strokeStyle = 'rgba(255, 255, 255, 0.06)';
    g.lineWidth = 1;
    for (const a of [0.25, 0.5, 0.75]) {
      const y = Math.round(p.y0 + (1 - a) * p.h) + 0.5;
      g.beginPath(); g.moveTo(p.x0, y); g.lineTo(p.x0 + p.w, y); g.stroke();
    }

    // Histogram (log counts), grey, behind everything; clipped to the TF's domain.
    g.save();
    g.beginPath();
    g.rect(p.x0, 0, p.w, p.y0 + p.h);
    g.clip();
    const h = this.histogram;
    if (h && Array.isArray(h.bins) && h.bins.length) {
      const vals = Array.isArray(h.log) ? h.log : (h.log === true ? h.bins : h.bins.map((b) => Math.log1p(Math.max(0, b))));
      const max = Math.max(...vals, 1e-9);
      const [hlo, hhi] = h.range || this.domain;
      const [dlo, dhi] = this.domain;
      g.fillStyle = 'rgba(150, 160, 175, 0.40)';
      const bw = (hhi - hlo) / vals.length;
      vals.forEach((v, i) => {
        const x0 = p.x0 + ((hlo + i * bw - dlo) / (dhi - dlo)) * p.w;
        const x1 = p.x0 + ((hlo + (i + 1) * bw - dlo) / (dhi - dlo)) * p.w;
        const bh = (v / max) * p.h;
        g.fillRect(x0, p.y0 + p.h - bh, Math.max(0.5, x1 - x0), bh);
      });
    }

    // The server's curve: colour under the opacity, a colour strip below, the opacity line on top.
    const cv = this.curve;
    const path = this.curvePath();
    if (cv && path.length > 1) {
      for (let i = 0; i + 1 < path.length; i++) {
        const [x0, y0] = path[i];
        const [x1] = path[i + 1];
        const [r8, g8, b8] = cv.color[i].slice(0, 3).map((v) => Math.round(clamp01(v) * 255));
        g.fillStyle = `rgba(${r8},${g8},${b8},0.5)`;
        g.fillRect(x0, y0, x1 - x0 + 0.6, p.y0 + p.h - y0);
        g.fillStyle = `rgb(${r8},${g8},${b8})`;
        g.fillRect(x0, p.y0 + p.h + 3, x1 - x0 + 0.6, 5);
      }
    }
    g.restore();
    if (cv && path.length > 1) {
      g.strokeStyle = '#e8ecf2';
      g.lineWidth = 1.5;
      g.beginPath();
      path.forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
      g.stroke();
    }

    if (this.mode === 'points') {
      this.points.forEach((pt, i) => {
        const [x, y] = this._toScreen(pt.x, this._shown(pt.rgba[3]));
        g.beginPath();
        g.arc(x, y, i === this.selected ? 6 : 4.5, 0, 2 * Math.PI);
        g.fillStyle = toHex(pt.rgba);
        g.fill();
        g.lineWidth = i === this.selected ? 2.5 : 1.5;
        g.strokeStyle = i === this.selected ? '#ffcc33' : '#f0f0f0';
        g.stroke();
      });
    }

    g.fillStyle = '#8a93a3';
    g.font = '10px system-ui, sans-serif';
    g.textBaseline = 'bottom';
    g.textAlign = 'left';
    g.fillText(fmt(this.domain[0]), p.x0, r.height);
    g.textAlign = 'right';
    g.fillText(fmt(this.domain[1]), p.x0 + p.w, r.height);
  }
}

function round(v) { return Math.round(v * 1e5) / 1e5; }
function fmt(v) {
  const a = Math.abs(v);
  if (a !== 0 && (a < 0.01 || a >= 1e5)) return v.toExponential(2);
  return String(Math.round(v * 100) / 100);
}
function fmtParam(v) {
  const a = Math.abs(v);
  return a >= 100 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(3);
}
