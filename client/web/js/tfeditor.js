// Transfer-function editor over the log histogram: control points (x = data value,
// y = opacity per reference step) or a basis function (thesis Eqs. 3.20-3.23) with
// a colormap. Emits the protocol's tf JSON through onChange.

const HIT_RADIUS = 8; // CSS px around a control point that grabs it
const PAD = { l: 6, r: 6, t: 8, b: 16 }; // CSS px: room for the points and the axis labels

/**
 * Basis forms: parameter sliders and where each value goes in the tf.basis JSON.
 * Parameters live on the domain normalised to [0, 1] (proto/README.md); a key with a
 * dot nests (e.g. "gaussian.mu" -> {gaussian: {mu}}).
 */
export const BASIS_FORMS = {
  gaussian: {
    label: 'Gaussian',
    params: [
      { key: 'mu', label: 'position µ', min: 0, max: 1, step: 0.005, value: 0.5 },
      { key: 'sigma', label: 'width σ', min: 0.005, max: 0.5, step: 0.005, value: 0.08 },
      { key: 'a', label: 'amplitude a', min: 0, max: 1, step: 0.005, value: 0.4 },
      { key: 'b', label: 'offset b', min: 0, max: 0.5, step: 0.005, value: 0 },
    ],
  },
  ramp: {
    label: 'Ramp',
    params: [
      { key: 'a', label: 'begin a', min: 0, max: 1, step: 0.005, value: 0.3 },
      { key: 'b', label: 'end b', min: 0, max: 1, step: 0.005, value: 0.8 },
      { key: 'c', label: 'offset c', min: 0, max: 1, step: 0.005, value: 0 },
      { key: 'm', label: 'gradient m', min: -4, max: 4, step: 0.01, value: 0.6 },
    ],
  },
  double_gaussian: {
    label: 'Double Gaussian',
    params: [
      { key: 'g1.mu', label: '1: position µ', min: 0, max: 1, step: 0.005, value: 0.3 },
      { key: 'g1.sigma', label: '1: width σ', min: 0.005, max: 0.5, step: 0.005, value: 0.05 },
      { key: 'g1.a', label: '1: amplitude a', min: 0, max: 1, step: 0.005, value: 0.2 },
      { key: 'g1.b', label: '1: offset b', min: 0, max: 0.5, step: 0.005, value: 0 },
      { key: 'g2.mu', label: '2: position µ', min: 0, max: 1, step: 0.005, value: 0.7 },
      { key: 'g2.sigma', label: '2: width σ', min: 0.005, max: 0.5, step: 0.005, value: 0.05 },
      { key: 'g2.a', label: '2: amplitude a', min: 0, max: 1, step: 0.005, value: 0.5 },
      { key: 'g2.b', label: '2: offset b', min: 0, max: 0.5, step: 0.005, value: 0 },
    ],
  },
  ramp_gaussian: {
    label: 'Ramp + Gaussian',
    params: [
      { key: 'ramp.a', label: 'ramp begin a', min: 0, max: 1, step: 0.005, value: 0.3 },
      { key: 'ramp.b', label: 'ramp end b', min: 0, max: 1, step: 0.005, value: 0.8 },
      { key: 'ramp.c', label: 'ramp offset c', min: 0, max: 1, step: 0.005, value: 0 },
      { key: 'ramp.m', label: 'ramp gradient m', min: -4, max: 4, step: 0.01, value: 0.2 },
      { key: 'gaussian.mu', label: 'gauss position µ', min: 0, max: 1, step: 0.005, value: 0.6 },
      { key: 'gaussian.sigma', label: 'gauss width σ', min: 0.005, max: 0.5, step: 0.005, value: 0.04 },
      { key: 'gaussian.a', label: 'gauss amplitude a', min: 0, max: 1, step: 0.005, value: 0.5 },
      { key: 'gaussian.b', label: 'gauss offset b', min: 0, max: 0.5, step: 0.005, value: 0 },
    ],
  },
};

// The server's colormaps (server/volserve/tf/colormaps.py), for the editor's preview
// only: stops are [position, [r, g, b]]; the server applies the real one.
const even = (...hex) => hex.map((h, i) => [i / (hex.length - 1), [0, 2, 4].map((k) => parseInt(h.slice(k, k + 2), 16) / 255)]);
export const COLORMAPS = {
  grayscale: [[0, [0, 0, 0]], [1, [1, 1, 1]]],
  viridis: even('440154', '482878', '3e4989', '31688e', '26828e', '1f9e89', '35b779', '6ece58', 'b5de2b', 'fde725'),
  magma: even('000004', '180f3d', '440f76', '721f81', '9e2f7f', 'cd4071', 'f1605d', 'fd9668', 'feca8d', 'fcfdbf'),
  hot: [[0, [0.0416, 0, 0]], [0.365079, [1, 0, 0]], [0.746032, [1, 1, 0]], [1, [1, 1, 1]]],
  'cool-warm': even('3b4cc0', '8db0fe', 'dddddd', 'f49a7b', 'b40426'),
  bone: [[0, [0, 0, 0]], [0.365079, [0.319444, 0.319444, 0.444444]], [0.746032, [0.652778, 0.777778, 0.777778]], [1, [1, 1, 1]]],
  ct: [[0, [0, 0, 0]], [0.3, [0.55, 0.25, 0.15]], [0.5, [0.88, 0.6, 0.29]], [0.75, [1, 0.94, 0.85]], [1, [1, 1, 1]]],
  rainbow: even('0000ff', '00ffff', '00ff00', 'ffff00', 'ff0000'),
};

/** Colour of a colormap at t in [0, 1] (piecewise linear between stops); unknown names show grey. */
export function sampleColormap(name, t) {
  const stops = COLORMAPS[name] || COLORMAPS.grayscale;
  const u = Math.min(1, Math.max(0, t));
  let i = 1;
  while (i < stops.length - 1 && stops[i][0] < u) i++;
  const [p0, c0] = stops[i - 1];
  const [p1, c1] = stops[i];
  const f = p1 > p0 ? Math.min(1, Math.max(0, (u - p0) / (p1 - p0))) : 0;
  return c0.map((c, k) => c + (c1[k] - c) * f);
}

const gaussian = (x, p) => (p.a ?? 1) * Math.exp(-(((x - p.mu) / Math.max(p.sigma, 1e-6)) ** 2)) + (p.b ?? 0);
function ramp(x, p) {
  if (x < p.a) return p.c;
  if (x > p.b) return p.c + (p.b - p.a) * p.m;
  return p.c + (x - p.a) * p.m;
}

/** Opacity of a basis function at normalised position x (Eqs. 3.20-3.23), clamped to [0, 1]. */
export function basisOpacity(basis, x) {
  let v = 0;
  switch (basis.kind) {
    case 'gaussian': v = gaussian(x, basis); break;
    case 'ramp': v = ramp(x, basis); break;
    case 'double_gaussian': v = Math.max(gaussian(x, basis.g1 || {}), gaussian(x, basis.g2 || {})); break;
    case 'ramp_gaussian': v = Math.max(ramp(x, basis.ramp || {}), gaussian(x, basis.gaussian || {})); break;
    default: v = 0;
  }
  return Number.isFinite(v) ? Math.min(1, Math.max(0, v)) : 0;
}

function getPath(obj, key) {
  return key.split('.').reduce((o, k) => (o && typeof o === 'object' ? o[k] : undefined), obj);
}
function setPath(obj, key, value) {
  const parts = key.split('.');
  let o = obj;
  for (const k of parts.slice(0, -1)) o = (o[k] = o[k] && typeof o[k] === 'object' ? o[k] : {});
  o[parts[parts.length - 1]] = value;
}

export function defaultBasis(kind) {
  const basis = { kind };
  for (const p of BASIS_FORMS[kind].params) setPath(basis, p.key, p.value);
  return basis;
}

const toHex = (rgb) => '#' + rgb.slice(0, 3).map((c) => Math.round(Math.min(1, Math.max(0, c)) * 255).toString(16).padStart(2, '0')).join('');
const fromHex = (hex) => [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255);

export class TFEditor {
  /**
   * @param {{canvas: HTMLCanvasElement, mode: HTMLSelectElement, color: HTMLInputElement,
   *          colormap: HTMLSelectElement, basisBox: HTMLElement, basisSliders: HTMLElement, pointBox: HTMLElement,
   *          opacityScale: HTMLInputElement, readout: HTMLElement}} els
   * @param {(tf: object, opts: {interacting: boolean}) => void} onChange
   */
  constructor(els, onChange) {
    this.els = els;
    this.onChange = onChange;
    this.canvas = els.canvas;
    this.ctx = this.canvas.getContext('2d');
    this.histogram = null; // {bins, range, log}
    this.domain = [0, 255];
    this.valueDomain = null; // the volume's value range, from the histogram
    this.mode = 'points'; // or a BASIS_FORMS key
    this.points = [{ x: 0, rgba: [0, 0, 0, 0] }, { x: 255, rgba: [1, 1, 1, 0.5] }];
    this.basis = defaultBasis('gaussian');
    this.colormap = 'grayscale';
    this.opacityScale = 1;
    this.selected = -1;
    this.drag = null;
    this._bind();
  }

  // -- model ------------------------------------------------------------------------
  setHistogram(hist, valueRange) {
    this.histogram = hist || null;
    const r = (hist && hist.range) || valueRange;
    if (r && r.length === 2 && r[1] > r[0]) this.valueDomain = this.domain = [Number(r[0]), Number(r[1])];
    this.draw();
  }

  /** Adopt a tf JSON (from a preset, the scene or the URL); does not emit onChange. */
  setTF(tf) {
    if (!tf || typeof tf !== 'object') return;
    // A TF without a domain spans the volume's value range (proto/README.md).
    if (Array.isArray(tf.domain) && tf.domain.length === 2 && tf.domain[1] > tf.domain[0]) this.domain = tf.domain.map(Number);
    else if (this.valueDomain) this.domain = [...this.valueDomain];
    if (Number.isFinite(tf.opacity_scale)) this.opacityScale = tf.opacity_scale;
    if (typeof tf.colormap === 'string') {
      this._ensureColormapOption(tf.colormap);
      this.colormap = tf.colormap;
    }
    if (Array.isArray(tf.points) && tf.points.length >= 1) {
      this.mode = 'points';
      this.points = tf.points
        .map((p) => ({ x: Number(p.x), rgba: [0, 1, 2, 3].map((k) => Number((p.rgba || [])[k] ?? (k === 3 ? 0 : 1))) }))
        .sort((a, b) => a.x - b.x);
    } else if (tf.basis && BASIS_FORMS[tf.basis.kind]) {
      this.mode = tf.basis.kind;
      this.basis = { ...defaultBasis(tf.basis.kind), ...JSON.parse(JSON.stringify(tf.basis)) };
    }
    this.selected = -1;
    this._syncControls();
    this.draw();
  }

  /** The protocol's tf JSON for the current state. */
  getTF() {
    const base = { domain: [...this.domain], opacity_scale: this.opacityScale };
    if (this.mode === 'points') {
      return { ...base, points: this.points.map((p) => ({ x: round(p.x), rgba: p.rgba.map(round) })) };
    }
    return { ...base, basis: JSON.parse(JSON.stringify(this.basis)), colormap: this.colormap };
  }

  /** Redraw and report the TF; `interacting` marks intermediate states of a drag. */
  _emit(interacting = false) {
    this.draw();
    this.onChange(this.getTF(), { interacting });
  }

  // -- geometry ---------------------------------------------------------------------
  _plot() {
    const r = this.canvas.getBoundingClientRect();
    return { x0: PAD.l, y0: PAD.t, w: Math.max(1, r.width - PAD.l - PAD.r), h: Math.max(1, r.height - PAD.t - PAD.b) };
  }
  _toScreen(x, a) {
    const p = this._plot();
    const [lo, hi] = this.domain;
    return [p.x0 + ((x - lo) / (hi - lo)) * p.w, p.y0 + (1 - a) * p.h];
  }
  _fromScreen(sx, sy) {
    const p = this._plot();
    const [lo, hi] = this.domain;
    const t = Math.min(1, Math.max(0, (sx - p.x0) / p.w));
    return [lo + t * (hi - lo), Math.min(1, Math.max(0, 1 - (sy - p.y0) / p.h))];
  }
  _eventPos(e) {
    const r = this.canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  }
  _hit(sx, sy) {
    let best = -1;
    let bestD = HIT_RADIUS;
    this.points.forEach((p, i) => {
      const [px, py] = this._toScreen(p.x, p.rgba[3]);
      const d = Math.hypot(px - sx, py - sy);
      if (d <= bestD) { best = i; bestD = d; }
    });
    return best;
  }

  /** Colour and opacity of the points TF at data value x (linear between points). */
  _pointsAt(x) {
    const pts = this.points;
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

  /** rgba at normalised position t, whichever form is active. */
  sample(t) {
    const [lo, hi] = this.domain;
    if (this.mode === 'points') return this._pointsAt(lo + t * (hi - lo));
    return [...sampleColormap(this.colormap, t), basisOpacity(this.basis, t)];
  }

  /**
   * Few control points that follow the current curve: start with the ends and keep adding
   * the sample the piecewise-linear fit misses most (opacity weighted 4× over colour), so
   * narrow Gaussian peaks survive the conversion.
   */
  _pointsFromCurve(maxPoints = 24, tolerance = 0.004) {
    const n = 512;
    const samples = Array.from({ length: n }, (_, i) => this.sample(i / (n - 1)));
    const keep = [0, n - 1];
    const err = (i, a, b) => {
      const f = (i - a) / (b - a);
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
      for (let s = 0; s + 1 < keep.length; s++) {
        for (let i = keep[s] + 1; i < keep[s + 1]; i++) {
          const e = err(i, keep[s], keep[s + 1]);
          if (e > bestE) { bestE = e; best = i; }
        }
      }
      if (best < 0) break;
      keep.push(best);
    }
    keep.sort((p, q) => p - q);
    const [lo, hi] = this.domain;
    return keep.map((i) => ({ x: lo + (i / (n - 1)) * (hi - lo), rgba: samples[i].map((v) => round(Math.min(1, Math.max(0, v)))) }));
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
    this.points[i].rgba[3] = Math.min(1, Math.max(0, a));
    this._syncControls();
    this._emit(interacting);
  }

  // -- DOM --------------------------------------------------------------------------
  _ensureColormapOption(name) {
    const sel = this.els.colormap;
    if (![...sel.options].some((o) => o.value === name)) sel.add(new Option(name, name));
  }

  /** Offer exactly the colormaps the server lists (capabilities), keeping the current one. */
  setColormaps(names) {
    const sel = this.els.colormap;
    sel.replaceChildren(...names.map((n) => new Option(n, n)));
    this._ensureColormapOption(this.colormap);
    sel.value = this.colormap;
  }

  _syncControls() {
    const { mode, color, colormap, basisBox, pointBox, opacityScale, readout } = this.els;
    mode.value = this.mode;
    colormap.value = this.colormap;
    opacityScale.value = String(this.opacityScale);
    const isPoints = this.mode === 'points';
    pointBox.hidden = !isPoints;
    basisBox.hidden = isPoints;
    const sel = this.points[this.selected];
    color.disabled = !isPoints || !sel;
    if (sel) color.value = toHex(sel.rgba);
    readout.textContent = isPoints
      ? (sel ? `point ${this.selected + 1}/${this.points.length}: value ${fmt(sel.x)}, opacity ${sel.rgba[3].toFixed(3)}`
        : `${this.points.length} points — drag, double-click adds, right-click or Delete removes`)
      : `${BASIS_FORMS[this.mode].label} on [${fmt(this.domain[0])}, ${fmt(this.domain[1])}]`;
    if (!isPoints) this._buildSliders();
  }

  _buildSliders() {
    const box = this.els.basisSliders;
    const form = BASIS_FORMS[this.mode];
    if (box.dataset.form !== this.mode) {
      box.replaceChildren();
      box.dataset.form = this.mode;
      for (const p of form.params) {
        const id = `basis-${p.key.replace('.', '-')}`;
        const row = document.createElement('div');
        row.className = 'row slider';
        const label = document.createElement('label');
        label.htmlFor = id;
        label.textContent = p.label;
        label.title = p.label;
        const input = document.createElement('input');
        Object.assign(input, { type: 'range', id, min: p.min, max: p.max, step: p.step });
        input.dataset.key = p.key;
        const out = document.createElement('output');
        out.htmlFor = id;
        input.addEventListener('input', () => {
          setPath(this.basis, p.key, Number(input.value));
          out.value = Number(input.value).toFixed(3);
          this._emit(true);
        });
        input.addEventListener('change', () => this._emit(false));
        row.append(label, input, out);
        box.append(row);
      }
    }
    for (const input of box.querySelectorAll('input')) {
      const v = getPath(this.basis, input.dataset.key);
      input.value = String(v ?? 0);
      input.nextElementSibling.value = Number(v ?? 0).toFixed(3);
    }
  }

  _bind() {
    const c = this.canvas;
    const { mode, color, colormap, opacityScale } = this.els;
    for (const [k, f] of Object.entries(BASIS_FORMS)) mode.add(new Option(f.label, k));
    for (const name of Object.keys(COLORMAPS)) this._ensureColormapOption(name);

    mode.addEventListener('change', () => {
      const m = mode.value;
      if (m !== 'points' && this.basis.kind !== m) this.basis = defaultBasis(m);
      if (m === 'points' && this.mode !== 'points') {
        // Turn the basis curve into editable points so the look carries over.
        this.points = this._pointsFromCurve();
      }
      this.mode = m;
      this.selected = -1;
      this._syncControls();
      this._emit();
    });
    colormap.addEventListener('change', () => { this.colormap = colormap.value; this._emit(); });
    opacityScale.addEventListener('input', () => { this.opacityScale = Number(opacityScale.value); this._emit(true); });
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
      const [x, a] = this._fromScreen(...this._eventPos(e));
      this.drag.moved = true;
      this.movePoint(this.drag.i, x, a, true);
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
      const [x, a] = this._fromScreen(sx, sy);
      this.addPoint(x, a);
    });
    c.addEventListener('contextmenu', (e) => {
      e.preventDefault();
      if (this.mode !== 'points') return;
      this.removePoint(this._hit(...this._eventPos(e)));
    });
    c.addEventListener('keydown', (e) => {
      if (this.mode !== 'points') return;
      const n = this.points.length;
      if (e.key === 'Tab') return;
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
    new ResizeObserver(() => this.draw()).observe(c);
    this._syncControls();
  }

  // -- drawing ----------------------------------------------------------------------
  draw() {
    const c = this.canvas;
    const r = c.getBoundingClientRect();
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
      g.fillStyle = 'rgba(150, 160, 175, 0.45)';
      const bw = (hhi - hlo) / vals.length;
      vals.forEach((v, i) => {
        const x0 = p.x0 + ((hlo + i * bw - dlo) / (dhi - dlo)) * p.w;
        const x1 = p.x0 + ((hlo + (i + 1) * bw - dlo) / (dhi - dlo)) * p.w;
        const bh = (v / max) * p.h;
        g.fillRect(x0, p.y0 + p.h - bh, Math.max(0.5, x1 - x0), bh);
      });
    }

    g.restore();

    // Colour strip and the filled opacity curve.
    const cols = Math.max(2, Math.round(p.w));
    const curve = [];
    for (let i = 0; i < cols; i++) {
      const t = i / (cols - 1);
      const rgba = this.sample(t);
      const [r8, g8, b8] = rgba.slice(0, 3).map((v) => Math.round(Math.min(1, Math.max(0, v)) * 255));
      const y = p.y0 + (1 - rgba[3]) * p.h;
      curve.push([p.x0 + t * p.w, y]);
      g.fillStyle = `rgba(${r8},${g8},${b8},0.55)`;
      g.fillRect(p.x0 + t * p.w, y, p.w / cols + 0.6, p.y0 + p.h - y);
      g.fillStyle = `rgb(${r8},${g8},${b8})`;
      g.fillRect(p.x0 + t * p.w, p.y0 + p.h + 3, p.w / cols + 0.6, 5);
    }
    g.strokeStyle = '#e8ecf2';
    g.lineWidth = 1.5;
    g.beginPath();
    curve.forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
    g.stroke();

    if (this.mode === 'points') {
      this.points.forEach((pt, i) => {
        const [x, y] = this._toScreen(pt.x, pt.rgba[3]);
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
