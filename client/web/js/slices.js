// Axial, coronal and sagittal slice views beside the 3D view (issue 11 item 2). Each view is
// its own scene on the open volume with the server's plane renderer (capabilities.slices: render.slice, render.window)
// and its own frame subscription; an orthographic camera faces its plane. The three views share
// a crosshair (the world point where their planes meet, also marked in the 3D view), a window
// (right-drag; presets for CT in Hounsfield units from capabilities.windows) and a ruler.
//
// Gestures on a slice view: click or drag moves the crosshair; wheel (or PageUp/PageDown,
// arrow keys) moves through slices, one voxel step at a time (shift: ten); right-drag
// changes the window (horizontal: width, vertical: level); shift-drag or middle-drag pans;
// ctrl+wheel zooms; double-click resets zoom and pan; with the ruler on, drag measures (mm).
// The value under the pointer comes from volume.probe, in data units.
//
// World space is LPS centred on the volume (proto/README.md); the views' directions are the
// server's standard views (capabilities.orientation.views): axial from below (inferior, the
// radiological convention), coronal from the front, sagittal from the patient's left.

import { FrameStream } from './frames.js';
import { UpdateScheduler } from './updates.js';
import { add, sub, scale, dot, cross, normalize } from './camera.js';
import { volumeGeometry, voxelOf, cameraBasis, drawScaleBar, directionLabel, fmtMm, planeBoxPolygon, outlinedText } from './orientation.js';

export const PLANES = [
  { name: 'axial', title: 'Axial', view: 'inferior', color: '#e8574f' },
  { name: 'coronal', title: 'Coronal', view: 'anterior', color: '#52c46b' },
  { name: 'sagittal', title: 'Sagittal', view: 'left', color: '#e8c547' },
];
const WHEEL_PX = 40; // pixels of wheel delta per slice step
const PROBE_INTERVAL_MS = 40;
const FRAME_FORMAT = 'png'; // lossless: the grey levels are the window's, exactly

const clone = (v) => JSON.parse(JSON.stringify(v));
const quietStats = { newStream() {}, arrived() {}, skipped() {}, drawn() {} };

function capture(el, id) {
  try { el.setPointerCapture(id); } catch (e) { /* the pointer already ended */ }
}

/** Percentile of a histogram {bins, range} (0..1). */
export function histogramPercentile(hist, q) {
  if (!hist || !Array.isArray(hist.bins) || !hist.bins.length) return null;
  const [lo, hi] = hist.range;
  const total = hist.bins.reduce((s, b) => s + b, 0);
  if (!total) return lo;
  let acc = 0;
  const w = (hi - lo) / hist.bins.length;
  for (let i = 0; i < hist.bins.length; i++) {
    if (acc + hist.bins[i] >= q * total) {
      const f = hist.bins[i] ? (q * total - acc) / hist.bins[i] : 0;
      return lo + (i + f) * w;
    }
    acc += hist.bins[i];
  }
  return hi;
}

/** The first window a volume gets: its histogram's 1st to 99th percentile (data units). */
export function initialWindow(info) {
  const lo = histogramPercentile(info.histogram, 0.01);
  const hi = histogramPercentile(info.histogram, 0.99);
  const [vlo, vhi] = info.value_range || [0, 1];
  const a = Number.isFinite(lo) ? lo : vlo;
  const b = Number.isFinite(hi) && hi > a ? hi : (vhi > a ? vhi : a + 1);
  return { center: (a + b) / 2, width: b - a };
}

/** One slice view: its canvas (frames), overlay (crosshair, ruler, labels), scene and stream. */
class SliceView {
  constructor(owner, plane) {
    this.owner = owner;
    this.plane = plane;
    this.el = document.createElement('div');
    this.el.className = 'slice-view';
    this.el.dataset.plane = plane.name;
    this.el.style.setProperty('--plane', plane.color);
    this.canvas = document.createElement('canvas');
    this.canvas.className = 'slice-canvas';
    this.canvas.tabIndex = 0;
    this.canvas.setAttribute('aria-label', `${plane.title} slice. Click to move the crosshair, wheel to move through slices, right-drag for window/level, shift-drag to pan, ctrl+wheel to zoom.`);
    this.overlay = document.createElement('canvas');
    this.overlay.className = 'slice-overlay';
    this.overlay.setAttribute('aria-hidden', 'true');
    this.title = document.createElement('span');
    this.title.className = 'slice-title';
    this.title.textContent = plane.title;
    this.readout = document.createElement('span');
    this.readout.className = 'slice-readout';
    this.readout.setAttribute('aria-live', 'off');
    const stage = document.createElement('div');
    stage.className = 'slice-stage';
    stage.append(this.canvas, this.overlay, this.title);
    this.el.append(stage, this.readout);
    this.ctx = this.canvas.getContext('2d', { alpha: false });
    this.octx = this.overlay.getContext('2d');
    this.maxSide = 768;
    this.sceneId = null;
    this.version = 0;
    this.zoom = 1; // visible height / the fitted height
    this.pan = [0, 0, 0]; // world offset of the view centre, in the plane
    this.ruler = null; // {a, b} world points
    this.hover = null; // world point under the pointer
    this.last = null; // header of the frame on screen
    this.hasFrame = false;
    this.drag = null;
    this.stream = new FrameStream({ viewer: this, stats: quietStats, format: FRAME_FORMAT, onError: (e, c) => owner.onError(e, `${plane.title} view: ${c}`),
      onDrawn: (h) => { this.last = h; this.drawOverlay(); owner.onDrawn(); } });
    this.scheduler = new UpdateScheduler((patch) => this._send(patch));
    this._bind();
  }

  // -- the FrameStream's viewer interface -----------------------------------------------------
  fit() {
    const r = this.canvas.getBoundingClientRect();
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    let w = Math.max(16, Math.round(r.width * dpr));
    let h = Math.max(16, Math.round(r.height * dpr));
    const s = Math.min(1, this.maxSide / Math.max(w, h));
    w = Math.max(16, Math.floor(w * s));
    h = Math.max(16, Math.floor(h * s));
    if (w === this.canvas.width && h === this.canvas.height) return false;
    this.canvas.width = this.overlay.width = w;
    this.canvas.height = this.overlay.height = h;
    this.ctx.fillStyle = '#000';
    this.ctx.fillRect(0, 0, w, h);
    this.hasFrame = false;
    return true;
  }

  get size() { return { width: this.canvas.width, height: this.canvas.height }; }

  draw(image) {
    const { width, height } = this.canvas;
    this.ctx.imageSmoothingEnabled = false; // voxels stay crisp; the server renders at the canvas size
    this.ctx.drawImage(image, 0, 0, width, height);
    this.hasFrame = true;
  }

  // -- geometry --------------------------------------------------------------------------------
  get geom() { return this.owner.geom; }

  /** The view: unit normal (towards the camera), screen right and up (world). */
  basis() {
    const view = this.owner.views[this.plane.view] || {};
    const n = normalize(view.direction || [0, 0, 1]);
    const cam = { position: n, target: [0, 0, 0], up: view.up || [0, 1, 0] };
    const { right, up } = cameraBasis(cam);
    return { n, right, up };
  }

  /** World height shown at zoom 1: the box's projection fits with a margin. */
  fittedHeight() {
    const { right, up } = this.basis();
    const { width, height } = this.size;
    const aspect = width / height;
    const xs = this.geom.corners.map((c) => Math.abs(dot(c, right)));
    const ys = this.geom.corners.map((c) => Math.abs(dot(c, up)));
    return 1.04 * Math.max(2 * Math.max(...ys), (2 * Math.max(...xs)) / aspect, 1e-6);
  }

  camera() {
    const { n, up } = this.basis();
    const target = [...this.pan];
    const dist = 2 * Math.max(1, Math.hypot(...this.geom.extent));
    return { position: add(target, scale(n, dist)), target, up, projection: 'orthographic', fov: 30,
      height: this.fittedHeight() * this.zoom };
  }

  /** The plane through the crosshair: render.slice. */
  slice() {
    return { origin: this.owner.cursor.map((v) => Math.round(v * 1e6) / 1e6), normal: this.basis().n,
      axis: null, ...(this.owner.interpolation ? { interpolation: this.owner.interpolation } : {}) };
  }

  renderPart() {
    const sc = this.owner.sliceCaps;
    return { renderer: sc.renderer, compositing: sc.compositing[0], slice: this.slice(), window: clone(this.owner.window),
      interactive: { scale: 1 }, background: [0, 0, 0, 1] };
  }

  /** World point at canvas position (x, y) (device pixels, continuous: pixel i spans [i, i + 1]), on the plane. */
  worldAt(x, y) {
    const cam = this.camera();
    const { width, height } = this.size;
    const { n, right, up } = this.basis();
    const u = (2 * x) / width - 1;
    const v = 1 - (2 * y) / height;
    const p = add(cam.target, add(scale(right, u * 0.5 * cam.height * (width / height)), scale(up, v * 0.5 * cam.height)));
    // Onto the plane through the crosshair.
    return add(p, scale(n, dot(sub(this.owner.cursor, p), n)));
  }

  pixelOf(p) {
    const cam = this.camera();
    const { width, height } = this.size;
    const { right, up } = this.basis();
    const d = sub(p, cam.target);
    const u = dot(d, right) / (0.5 * cam.height * (width / height));
    const v = dot(d, up) / (0.5 * cam.height);
    return [((u + 1) / 2) * width, ((1 - v) / 2) * height];
  }

  /** Page (CSS) coordinates of world point `p` on this view: where a pointer event would hit it. */
  clientOf(p) {
    const [x, y] = this.pixelOf(p);
    const r = this.canvas.getBoundingClientRect();
    return [r.left + (x / this.canvas.width) * r.width, r.top + (y / this.canvas.height) * r.height];
  }

  /** One voxel step along the normal: the spacing of the voxel axis closest to it. */
  stepLength() {
    const { n } = this.basis();
    const a = [0, 1, 2].reduce((best, i) => (Math.abs(dot(this.geom.axes[i], n)) > Math.abs(dot(this.geom.axes[best], n)) ? i : best), 0);
    return this.geom.spacing[a];
  }

  /** [min, max] of the box along the normal. */
  range() {
    const { n } = this.basis();
    const d = this.geom.corners.map((c) => dot(c, n));
    return [Math.min(...d), Math.max(...d)];
  }

  // -- server side -----------------------------------------------------------------------------
  async open(rpc, volumeId) {
    this.rpc = rpc;
    this.fit();
    const created = await rpc.call('scene.create', { volume: volumeId, camera: this.camera(), render: this.renderPart() });
    this.sceneId = created.id;
    this.version = created.version || 0;
    await this.stream.start(rpc, this.sceneId);
  }

  async close() {
    const { rpc, sceneId } = this;
    this.scheduler.reset();
    await this.stream.stop();
    this.sceneId = null;
    this.last = null;
    if (rpc && sceneId) await rpc.call('scene.delete', { id: sceneId }).catch(() => {});
  }

  forget() {
    this.scheduler.reset();
    this.stream.forget();
    this.sceneId = null;
    this.last = null;
  }

  push(patch) {
    if (this.sceneId) this.scheduler.push(patch);
  }

  async _send(patch) {
    const id = this.sceneId;
    if (!id || !this.rpc) return;
    try {
      const res = await this.rpc.call('scene.update', { id, ...patch });
      if (id === this.sceneId && Number.isInteger(res.version)) this.version = Math.max(this.version, res.version);
    } catch (e) {
      if (id === this.sceneId) this.owner.onError(e, `${this.plane.title} view update refused`);
    }
  }

  get inSync() {
    const h = this.last;
    return Boolean(this.sceneId && h && this.scheduler.idle && this.stream.settled && h.quality === 'still'
      && (!Number.isInteger(h.version) || h.version >= this.version));
  }

  async resized() {
    if (!this.fit() || !this.sceneId) return;
    this.push({ camera: this.camera() });
    await this.stream.restart();
  }

  // -- overlay ---------------------------------------------------------------------------------
  drawOverlay() {
    const ctx = this.octx;
    const { width: W, height: H } = this.overlay;
    ctx.clearRect(0, 0, W, H);
    if (!this.geom) return;
    const dpr = W / Math.max(1, this.overlay.getBoundingClientRect().width); // canvas pixels per CSS pixel
    const owner = this.owner;
    // Crosshair: the other planes cut this one along lines through the cursor.
    const [cx, cy] = this.pixelOf(owner.cursor);
    const { right, up } = this.basis();
    ctx.save();
    ctx.lineWidth = Math.max(1, dpr);
    for (const other of owner.list) {
      if (other === this) continue;
      const m = other.basis().n;
      // The line's direction on screen: perpendicular to the other plane's normal, within this plane.
      const dir = [dot(m, up), -dot(m, right)];
      const len = Math.hypot(dir[0], dir[1]);
      if (len < 1e-6) continue;
      const d = [dir[0] / len, dir[1] / len];
      ctx.strokeStyle = other.plane.color;
      ctx.globalAlpha = 0.85;
      ctx.beginPath();
      const gap = 8 * dpr;
      const far = W + H;
      ctx.moveTo(cx - d[0] * far, cy + d[1] * far);
      ctx.lineTo(cx - d[0] * gap, cy + d[1] * gap);
      ctx.moveTo(cx + d[0] * gap, cy - d[1] * gap);
      ctx.lineTo(cx + d[0] * far, cy - d[1] * far);
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
    // Orientation labels at the edges: the patient direction each screen direction points to.
    const labels = owner.labels;
    ctx.fillStyle = 'rgba(255, 255, 255, 0.8)';
    ctx.font = `bold ${12 * dpr}px system-ui, sans-serif`;
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    const m = 10 * dpr;
    outlinedText(ctx, directionLabel(labels, up), W / 2, m, dpr);
    outlinedText(ctx, directionLabel(labels, scale(up, -1)), W / 2, H - m, dpr);
    outlinedText(ctx, directionLabel(labels, scale(right, -1)), m, H / 2, dpr);
    outlinedText(ctx, directionLabel(labels, right), W - m, H / 2, dpr);
    // Ruler.
    if (this.ruler) {
      const a = this.pixelOf(this.ruler.a);
      const b = this.pixelOf(this.ruler.b);
      ctx.strokeStyle = '#ffd24a';
      ctx.fillStyle = '#ffd24a';
      ctx.lineWidth = 2 * dpr;
      ctx.beginPath();
      ctx.moveTo(a[0], a[1]);
      ctx.lineTo(b[0], b[1]);
      ctx.stroke();
      for (const p of [a, b]) { ctx.beginPath(); ctx.arc(p[0], p[1], 3 * dpr, 0, 2 * Math.PI); ctx.fill(); }
      ctx.font = `${12 * dpr}px system-ui, sans-serif`;
      ctx.textAlign = 'left';
      ctx.textBaseline = 'bottom';
      outlinedText(ctx, fmtMm(this.rulerLength()), b[0] + 6 * dpr, b[1] - 4 * dpr, dpr);
    }
    ctx.restore();
    const cam = this.camera();
    // Bottom right (the bottom centre holds the orientation label).
    const maxBar = W * 0.28;
    this.scaleBar = drawScaleBar(ctx, W - maxBar / 2 - 8 * dpr, H - 8 * dpr, cam.height / H, maxBar, dpr);
  }

  rulerLength() {
    if (!this.ruler) return null;
    return Math.hypot(...sub(this.ruler.b, this.ruler.a));
  }

  // -- gestures --------------------------------------------------------------------------------
  _devicePoint(e) {
    const r = this.canvas.getBoundingClientRect();
    return [((e.clientX - r.left) / r.width) * this.canvas.width, ((e.clientY - r.top) / r.height) * this.canvas.height];
  }

  _bind() {
    const c = this.canvas;
    c.addEventListener('contextmenu', (e) => e.preventDefault());
    c.addEventListener('pointerdown', (e) => {
      capture(c, e.pointerId);
      c.focus({ preventScroll: true });
      const [x, y] = this._devicePoint(e);
      const mode = e.button === 2 ? 'window' : (e.button === 1 || e.shiftKey ? 'pan'
        : (this.owner.rulerOn ? 'ruler' : 'cursor'));
      this.drag = { mode, x, y, id: e.pointerId, window: clone(this.owner.window), pan: [...this.pan] };
      if (mode === 'cursor') this.owner.moveCursor(this.worldAt(x, y), this);
      if (mode === 'ruler') { const p = this.worldAt(x, y); this.ruler = { a: p, b: p }; this.drawOverlay(); }
      e.preventDefault();
    });
    c.addEventListener('pointermove', (e) => {
      const [x, y] = this._devicePoint(e);
      this.hover = this.worldAt(x, y);
      this.owner.probeSoon(this);
      const d = this.drag;
      if (!d || d.id !== e.pointerId) return;
      if (d.mode === 'cursor') this.owner.moveCursor(this.worldAt(x, y), this, true);
      else if (d.mode === 'ruler') { this.ruler.b = this.worldAt(x, y); this.drawOverlay(); this.owner.onRuler(this); }
      else if (d.mode === 'window') {
        const w = Math.max(1e-6, d.window.width * Math.exp((x - d.x) * 0.006));
        this.owner.setWindow({ center: d.window.center - (y - d.y) * d.window.width * 0.004, width: w }, true);
      } else if (d.mode === 'pan') {
        const cam = this.camera();
        const k = cam.height / this.size.height;
        const { right, up } = this.basis();
        this.pan = add(d.pan, add(scale(right, -(x - d.x) * k), scale(up, (y - d.y) * k)));
        this.push({ camera: this.camera(), interacting: true });
        this.drawOverlay();
      }
    });
    const end = (e) => {
      const d = this.drag;
      if (!d || d.id !== e.pointerId) return;
      this.drag = null;
      if (d.mode === 'cursor') this.owner.moveCursor(this.owner.cursor, this, false);
      if (d.mode === 'window') this.owner.setWindow(this.owner.window, false);
      if (d.mode === 'pan') this.push({ interacting: false });
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('pointerleave', () => { this.hover = null; this.owner.showReadout(this, null); });
    c.addEventListener('dblclick', () => { this.zoom = 1; this.pan = [0, 0, 0]; this.push({ camera: this.camera() }); this.drawOverlay(); });
    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      const px = e.deltaMode === 1 ? e.deltaY * 16 : e.deltaY;
      if (e.ctrlKey) {
        this.zoom = Math.max(0.05, Math.min(20, this.zoom * Math.exp(px * 0.0015)));
        this.push({ camera: this.camera() });
        this.drawOverlay();
        return;
      }
      this.wheelAcc = (this.wheelAcc || 0) + px;
      const steps = Math.trunc(this.wheelAcc / WHEEL_PX) || Math.sign(this.wheelAcc);
      this.wheelAcc = 0;
      this.owner.step(this, -steps * (e.shiftKey ? 10 : 1));
    }, { passive: false });
    c.addEventListener('keydown', (e) => {
      const k = { PageUp: 1, PageDown: -1, ArrowUp: 1, ArrowDown: -1 }[e.key];
      if (k) { e.preventDefault(); this.owner.step(this, k * (e.shiftKey ? 10 : 1)); }
      if (e.key === 'Escape' && this.ruler) { this.ruler = null; this.drawOverlay(); }
    });
  }
}

export class SliceViews {
  /**
   * @param {{root: HTMLElement, toggle: HTMLElement, onError: (e, context) => void,
   *          onCursor: (point, planes) => void, onShown: (on: boolean) => void, onDrawn: () => void}} deps
   *   onCursor: the crosshair or a plane moved (for the 3D view's overlay).
   */
  constructor({ root, toolbar, onError, onCursor, onShown, onDrawn, onProjectionWindow }) {
    this.root = root;
    this.onProjectionWindow = onProjectionWindow || (() => {});
    this.onError = onError;
    this.onCursor = onCursor || (() => {});
    this.onShown = onShown || (() => {});
    this.onDrawn = onDrawn || (() => {});
    this.views = {};
    this.labels = { x: ['R', 'L'], y: ['A', 'P'], z: ['I', 'S'] };
    this.presets = {};
    this.geom = null;
    this.info = null;
    this.cursor = [0, 0, 0];
    this.window = { center: 0.5, width: 1 };
    this.interpolation = null; // capabilities.slices.interpolations[0] once known
    this.sliceCaps = { renderer: null, compositing: [], interpolations: [] };
    this.rulerOn = false;
    this.shown = true;
    this.rpc = null;
    this.volumeId = null;
    this.probing = false;
    this.probeNext = null;
    this.lastProbe = null; // {view, point, value, voxel, patient}
    this._buildToolbar(toolbar);
    this.grid = document.createElement('div');
    this.grid.className = 'slice-grid';
    this.root.append(this.grid);
    this.list = PLANES.map((p) => new SliceView(this, p));
    this.byName = Object.fromEntries(this.list.map((v) => [v.plane.name, v]));
    this.grid.append(...this.list.map((v) => v.el));
    new ResizeObserver(() => {
      clearTimeout(this.resizeTimer);
      this.resizeTimer = setTimeout(() => this.list.forEach((v) => v.resized().catch((e) => this.onError(e, 'Slice view resize'))), 200);
    }).observe(this.grid);
  }

  _buildToolbar(bar) {
    const el = (tag, props = {}, ...kids) => {
      const n = Object.assign(document.createElement(tag), props);
      n.append(...kids);
      return n;
    };
    this.bar = bar;
    this.showBox = el('input', { type: 'checkbox', id: 'slices-on', checked: true });
    this.planesBox = el('input', { type: 'checkbox', id: 'slices-in-3d', checked: true });
    this.rulerButton = el('button', { type: 'button', id: 'slice-ruler', textContent: 'Ruler', title: 'Drag on a slice view to measure (mm); Esc clears' });
    this.rulerButton.setAttribute('aria-pressed', 'false');
    this.presetSel = el('select', { id: 'slice-window-preset', title: 'Window/level preset' });
    this.presetSel.setAttribute('aria-label', 'Window preset');
    this.interpSel = el('select', { id: 'slice-interpolation', title: 'Slice interpolation' });
    this.interpSel.setAttribute('aria-label', 'Interpolation');
    this.wlOut = el('output', { id: 'slice-wl', className: 'slice-wl' });
    // The 3D view's MIP/MinIP/average: the server's automatic window, the slices' window, or the TF.
    this.projSel = el('select', { id: 'projection-window', title: 'How the 3D view maps MIP, MinIP and average to grey' });
    this.projSel.setAttribute('aria-label', '3D projection window');
    bar.append(
      el('label', { title: 'Show the axial, coronal and sagittal views' }, this.showBox, ' slices'),
      el('label', { title: 'Outline the slice planes in the 3D view' }, this.planesBox, ' planes in 3D'),
      this.rulerButton, this.presetSel, this.interpSel, this.projSel, this.wlOut);
    this.projSel.addEventListener('change', () => this._projectionWindow(false));
    this.showBox.addEventListener('change', () => this.setShown(this.showBox.checked));
    this.planesBox.addEventListener('change', () => this._cursorMoved());
    this.rulerButton.addEventListener('click', () => {
      this.rulerOn = !this.rulerOn;
      this.rulerButton.setAttribute('aria-pressed', String(this.rulerOn));
      if (!this.rulerOn) this.list.forEach((v) => { v.ruler = null; v.drawOverlay(); });
    });
    this.presetSel.addEventListener('change', () => {
      const v = this.presetSel.value;
      if (v === 'auto' && this.info) this.setWindow(initialWindow(this.info), false);
      else if (v === 'range' && this.info) {
        const [lo, hi] = this.info.value_range;
        this.setWindow({ center: (lo + hi) / 2, width: Math.max(hi - lo, 1e-6) }, false);
      } else if (this.presets[v]) this.setWindow({ center: this.presets[v].center, width: this.presets[v].width }, false);
    });
    this.interpSel.addEventListener('change', () => {
      this.interpolation = this.interpSel.value;
      this.list.forEach((v) => v.push({ render: { slice: v.slice() } }));
    });
  }

  get showPlanes() { return this.shown && this.planesBox.checked; }

  setCapabilities(caps) {
    const o = (caps.raw && caps.raw.orientation) || {};
    this.views = o.views || {};
    if (o.labels) this.labels = o.labels;
    this.presets = (caps.raw && caps.raw.windows) || {};
    const sc = (caps.raw && caps.raw.slices) || {};
    this.sliceCaps = { renderer: sc.renderer || null, compositing: sc.compositing || [], interpolations: sc.interpolations || [] };
    this.interpSel.replaceChildren(...this.sliceCaps.interpolations.map((m) => new Option(m, m)));
    if (!this.sliceCaps.interpolations.includes(this.interpolation)) this.interpolation = this.sliceCaps.interpolations[0] || null;
    this.interpSel.value = this.interpolation || '';
    this.available = Boolean(this.sliceCaps.renderer);
    const modes = sc.window_modes || [];
    const label = { auto: '3D: auto window', tf: '3D: TF colours' };
    const keep = this.projSel.value;
    this.projSel.replaceChildren(...modes.map((m) => new Option(label[m] || `3D: ${m}`, m)), new Option('3D: slice window', 'slices'));
    this.projSel.value = [...this.projSel.options].some((o) => o.value === keep) ? keep : (modes[0] || 'slices');
  }

  /** render.window of the 3D view: a mode of the server's, or the slices' window while 'slices' is picked. */
  _projectionWindow(interacting) {
    const v = this.projSel.value;
    this.onProjectionWindow(v === 'slices' ? clone(this.window) : v, interacting);
  }

  /** The window presets that fit the volume: the HU ones only for CT in Hounsfield units. */
  _fillPresets(info) {
    const hu = Boolean(info.modality && info.modality.hounsfield);
    const opts = [new Option('window: 1–99 %', 'auto'), new Option('window: full range', 'range')];
    if (hu) {
      for (const [name, w] of Object.entries(this.presets)) {
        if (w.units === 'HU') opts.push(new Option(`${name} (W ${w.width} L ${w.center})`, name));
      }
    }
    this.presetSel.replaceChildren(...opts);
    this.presetSel.value = 'auto';
  }

  get inSync() { return !this.shown || (this.list.every((v) => v.inSync) && !this.probing); }

  /** A new volume: three scenes, one per plane, the crosshair at the centre. */
  async open(rpc, volumeId, info) {
    await this.close();
    this.rpc = rpc;
    this.volumeId = volumeId;
    this.info = info;
    this.geom = volumeGeometry(info);
    this.cursor = [0, 0, 0];
    this.window = initialWindow(info);
    this._fillPresets(info);
    this._showWindow();
    this.list.forEach((v) => { v.zoom = 1; v.pan = [0, 0, 0]; v.ruler = null; });
    this._cursorMoved();
    if (!this.shown || !this.available) return;
    this.root.hidden = false;
    await Promise.all(this.list.map((v) => v.open(rpc, volumeId)));
    this.list.forEach((v) => v.drawOverlay());
  }

  async close() {
    await Promise.all(this.list.map((v) => v.close()));
  }

  /** The connection is gone: every id with it. */
  forget() {
    this.list.forEach((v) => v.forget());
    this.rpc = null;
    this.volumeId = null;
  }

  async setShown(on) {
    this.shown = on;
    this.showBox.checked = on;
    this.root.classList.toggle('off', !on);
    this.onShown(on);
    if (!on) await this.close();
    else if (this.rpc && this.volumeId) {
      await new Promise((r) => requestAnimationFrame(r));
      await Promise.all(this.list.map((v) => v.open(this.rpc, this.volumeId)));
      this.list.forEach((v) => v.drawOverlay());
    }
    this._cursorMoved();
  }

  /** The crosshair moved to world point `p` (from view `from`): the other planes follow. */
  moveCursor(p, from, interacting = false) {
    const moved = [0, 1, 2].some((i) => Math.abs(p[i] - this.cursor[i]) > 1e-9);
    this.cursor = this._clamp(p);
    for (const v of this.list) {
      if (v !== from && (moved || !interacting)) v.push({ render: { slice: v.slice() }, interacting });
      v.drawOverlay();
    }
    this._cursorMoved();
  }

  /** Move view `view`'s plane by `steps` voxel steps along its normal. */
  step(view, steps) {
    const { n } = view.basis();
    const [lo, hi] = view.range();
    const t = Math.max(lo, Math.min(hi, dot(this.cursor, n) + steps * view.stepLength()));
    this.cursor = add(this.cursor, scale(n, t - dot(this.cursor, n)));
    view.push({ render: { slice: view.slice() } });
    this.list.forEach((v) => v.drawOverlay());
    this._cursorMoved();
    if (view.hover) { view.hover = add(view.hover, scale(n, dot(sub(this.cursor, view.hover), n))); this.probeSoon(view); }
  }

  _clamp(p) {
    if (!this.geom) return p;
    // Keep the crosshair inside the box: clamp in the volume frame.
    const q = [0, 1, 2].map((a) => Math.max(-this.geom.extent[a] / 2, Math.min(this.geom.extent[a] / 2, dot(this.geom.axes[a], p))));
    return [0, 1, 2].map((i) => q.reduce((s, qa, a) => s + this.geom.axes[a][i] * qa, 0));
  }

  setWindow(w, interacting) {
    this.window = { center: Number(w.center), width: Math.max(1e-6, Number(w.width)) };
    this._showWindow();
    for (const v of this.list) v.push({ render: { window: clone(this.window) }, interacting });
    if (this.projSel.value === 'slices') this._projectionWindow(interacting);
  }

  _showWindow() {
    const r = (x) => +Number(x).toPrecision(4);
    this.wlOut.value = `W ${r(this.window.width)}  L ${r(this.window.center)}`;
  }

  _cursorMoved() {
    const planes = this.showPlanes ? this.list.map((v) => ({ color: v.plane.color, point: this.cursor, normal: v.basis().n })) : [];
    this.onCursor(this.showPlanes ? this.cursor : null, planes);
  }

  /** The polygon where view `name`'s plane cuts the box (world): what the 3D view outlines. */
  planePolygon(name) {
    const v = this.byName[name];
    return planeBoxPolygon(this.geom, this.cursor, v.basis().n);
  }

  onRuler(view) {
    view.readout.textContent = `ruler ${fmtMm(view.rulerLength())}`;
  }

  // -- the value under the pointer: volume.probe -----------------------------------------------
  probeSoon(view) {
    if (!view.hover || !this.rpc || !this.volumeId) return;
    this.probeNext = { view, point: [...view.hover] };
    if (this.probing) return;
    this._probe();
  }

  async _probe() {
    const next = this.probeNext;
    this.probeNext = null;
    if (!next || !this.rpc) return;
    this.probing = true;
    try {
      const res = await this.rpc.call('volume.probe', { id: this.volumeId, points: [next.point],
        ...(this.interpolation ? { interpolation: this.interpolation } : {}) });
      this.lastProbe = { view: next.view.plane.name, point: next.point, value: res.values[0], voxel: res.voxels[0], patient: res.patient[0] };
      this.showReadout(next.view, this.lastProbe);
    } catch (e) {
      this.onError(e, 'Reading the value under the pointer failed');
    } finally {
      await new Promise((r) => setTimeout(r, PROBE_INTERVAL_MS));
      this.probing = false;
      if (this.probeNext) this._probe();
    }
  }

  showReadout(view, p) {
    if (!p) { view.readout.textContent = view.ruler ? `ruler ${fmtMm(view.rulerLength())}` : ''; return; }
    const f = (v) => (v === null || v === undefined ? 'outside' : +Number(v).toPrecision(5));
    const ijk = p.voxel.map((x) => Math.round(x)).join(', ');
    const lps = p.patient.map((x) => x.toFixed(1)).join(', ');
    view.readout.textContent = `${f(p.value)} · voxel ${ijk} · LPS ${lps} mm${view.ruler ? ` · ruler ${fmtMm(view.rulerLength())}` : ''}`;
  }

  voxelOf(p) { return voxelOf(this.geom, p); }
}
