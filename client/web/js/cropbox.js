// Crop-box handles in the view: the crop box (render.crop, box coordinates in [0, 1]) drawn over
// the frame with the page's camera, a handle at the centre of each face; dragging a handle moves
// that face along its axis. World space is the volume's physical space centred on the volume
// (proto/README.md: the box spans the voxel centres, [-(n-1)/2·s, (n-1)/2·s] per axis); the
// projection is the server's (render/camera.py Camera.basis), so the lines sit on the rendered box.

import { add, dot, scale, sub } from './camera.js';

const HANDLE_PX = 7;
const GRAB_PX = 12;
const AXIS_COLOURS = ['#ff6b6b', '#58d68d', '#5aa9ff'];
const CROP_GAP = 0.01; // as clipping.js: the server wants min < max per axis
const DEG = Math.PI / 180;

/** Screen position (CSS px) of world point p for `camera` on a w×h view, or null behind the eye. */
export function project(camera, p, w, h) {
  const { forward, right, up } = camera.basis();
  const d = sub(p, camera.position);
  const z = dot(d, forward);
  const half = camera.projection === 'orthographic' ? camera.height / 2 : Math.tan(camera.fov * 0.5 * DEG);
  let x = dot(d, right);
  let y = dot(d, up);
  if (camera.projection !== 'orthographic') {
    if (z <= 1e-9) return null;
    x /= z;
    y /= z;
  }
  const aspect = w / h;
  return [w / 2 + (x / (half * aspect)) * (w / 2), h / 2 - (y / half) * (h / 2)];
}

export class CropHandles {
  /**
   * @param {{stage: HTMLElement, view: HTMLCanvasElement, camera: () => object, extent: () => number[]|null,
   *          crop: () => {min: number[], max: number[]}, onChange: (crop: object, opts: {interacting: boolean}) => void,
   *          button: HTMLElement}} deps
   */
  constructor({ stage, view, camera, extent, crop, onChange, button }) {
    Object.assign(this, { stage, view, camera, extent, crop, onChange, button });
    this.canvas = Object.assign(document.createElement('canvas'), { id: 'crop-overlay', className: 'crop-overlay' });
    this.canvas.setAttribute('aria-hidden', 'true');
    stage.insertBefore(this.canvas, view.nextSibling);
    this.ctx = this.canvas.getContext('2d');
    this.enabled = false;
    this.drag = null;
    this.hover = null;
    this.signature = '';
    stage.addEventListener('pointerdown', (e) => this._down(e), true);
    stage.addEventListener('pointermove', (e) => this._move(e), true);
    stage.addEventListener('pointerup', (e) => this._up(e), true);
    stage.addEventListener('pointercancel', (e) => this._up(e), true);
    if (button) button.addEventListener('click', () => this.toggle());
    this._tick = this._tick.bind(this);
  }

  toggle(on = !this.enabled) {
    this.enabled = on;
    this.canvas.hidden = !on;
    if (this.button) this.button.setAttribute('aria-pressed', String(on));
    this.signature = '';
    if (on) requestAnimationFrame(this._tick);
  }

  /** Redraw whenever the camera, the crop or the view size changed (checked once per animation frame). */
  _tick() {
    if (!this.enabled) return;
    const sig = JSON.stringify([this.camera().toJSON(), this.crop(), this.extent(), this.view.clientWidth,
      this.view.clientHeight, this.hover, this.drag && this.drag.handle]);
    if (sig !== this.signature) {
      this.signature = sig;
      this.draw();
    }
    requestAnimationFrame(this._tick);
  }

  /** World point of box coordinate c (each in [0, 1]). */
  _world(c) {
    const e = this.extent() || [1, 1, 1];
    return [0, 1, 2].map((k) => (c[k] - 0.5) * e[k]);
  }

  /** The six handles: {axis, end, centre (box coords), screen [x, y]}. */
  handles() {
    const box = this.crop();
    const w = this.view.clientWidth;
    const h = this.view.clientHeight;
    const mid = [0, 1, 2].map((k) => 0.5 * (box.min[k] + box.max[k]));
    const out = [];
    for (let k = 0; k < 3; k++) {
      for (const end of ['min', 'max']) {
        const c = [...mid];
        c[k] = box[end][k];
        const s = project(this.camera(), this._world(c), w, h);
        if (s) out.push({ axis: k, end, centre: c, screen: s, id: `${'xyz'[k]}-${end}` });
      }
    }
    return out;
  }

  draw() {
    const dpr = window.devicePixelRatio || 1;
    const w = this.view.clientWidth;
    const h = this.view.clientHeight;
    if (this.canvas.width !== Math.round(w * dpr) || this.canvas.height !== Math.round(h * dpr)) {
      this.canvas.width = Math.round(w * dpr);
      this.canvas.height = Math.round(h * dpr);
    }
    const g = this.ctx;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    if (!this.extent()) return;
    const box = this.crop();
    const corner = (i) => this._world([0, 1, 2].map((k) => ((i >> k) & 1 ? box.max[k] : box.min[k])));
    g.strokeStyle = 'rgba(255, 204, 51, 0.85)';
    g.lineWidth = 1.25;
    g.setLineDash([5, 4]);
    for (let i = 0; i < 8; i++) {
      for (let k = 0; k < 3; k++) {
        const j = i | (1 << k);
        if (j === i) continue;
        const a = project(this.camera(), corner(i), w, h);
        const b = project(this.camera(), corner(j), w, h);
        if (!a || !b) continue;
        g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke();
      }
    }
    g.setLineDash([]);
    for (const hd of this.handles()) {
      const active = (this.drag && this.drag.handle === hd.id) || this.hover === hd.id;
      g.beginPath();
      g.arc(hd.screen[0], hd.screen[1], active ? HANDLE_PX + 2 : HANDLE_PX, 0, 2 * Math.PI);
      g.fillStyle = AXIS_COLOURS[hd.axis];
      g.fill();
      g.lineWidth = active ? 2.5 : 1.5;
      g.strokeStyle = '#fff';
      g.stroke();
    }
    this.canvas.dataset.handles = JSON.stringify(this.handles().map((hd) => [hd.id, hd.screen.map(Math.round)]));
  }

  _pos(e) {
    const r = this.view.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  }

  _hit(p) {
    let best = null;
    let bestD = GRAB_PX;
    for (const hd of this.handles()) {
      const d = Math.hypot(hd.screen[0] - p[0], hd.screen[1] - p[1]);
      if (d <= bestD) { best = hd; bestD = d; }
    }
    return best;
  }

  _down(e) {
    if (!this.enabled || e.button !== 0) return;
    const hd = this._hit(this._pos(e));
    if (!hd) return;
    // A handle takes the pointer: the view does not orbit.
    e.stopPropagation();
    e.preventDefault();
    const e3 = this.extent() || [1, 1, 1];
    const w = this.view.clientWidth;
    const h = this.view.clientHeight;
    // Screen motion per unit of box coordinate along the handle's axis, at the handle.
    const step = [0, 0, 0];
    step[hd.axis] = 1;
    const a = project(this.camera(), this._world(hd.centre), w, h);
    const b = project(this.camera(), add(this._world(hd.centre), scale(step, 0.05 * e3[hd.axis])), w, h);
    const s = a && b ? [(b[0] - a[0]) / 0.05, (b[1] - a[1]) / 0.05] : [0, 0];
    this.drag = { handle: hd.id, axis: hd.axis, end: hd.end, start: this._pos(e), box: JSON.parse(JSON.stringify(this.crop())),
      per: s, pointerId: e.pointerId };
    try { this.stage.setPointerCapture(e.pointerId); } catch (err) { /* gone already */ }
  }

  _move(e) {
    if (!this.enabled) return;
    if (!this.drag) {
      const hd = this._hit(this._pos(e));
      const id = hd ? hd.id : null;
      if (id !== this.hover) { this.hover = id; this.view.style.cursor = id ? 'move' : ''; }
      return;
    }
    if (e.pointerId !== this.drag.pointerId) return;
    e.stopPropagation();
    this._apply(this._pos(e), true);
  }

  _up(e) {
    if (!this.drag || e.pointerId !== this.drag.pointerId) return;
    e.stopPropagation();
    this._apply(this._pos(e), false);
    this.drag = null;
  }

  /** Move the dragged face by the pointer's motion projected on its axis' screen direction. */
  _apply(p, interacting) {
    const d = this.drag;
    const s = d.per;
    const len2 = s[0] * s[0] + s[1] * s[1];
    if (len2 < 1e-6) return; // the axis points at the eye: it cannot be dragged from here
    const t = ((p[0] - d.start[0]) * s[0] + (p[1] - d.start[1]) * s[1]) / len2;
    const box = { min: [...d.box.min], max: [...d.box.max] };
    const k = d.axis;
    if (d.end === 'min') box.min[k] = Math.max(0, Math.min(box.max[k] - CROP_GAP, d.box.min[k] + t));
    else box.max[k] = Math.min(1, Math.max(box.min[k] + CROP_GAP, d.box.max[k] + t));
    const r6 = (v) => Math.round(v * 1e6) / 1e6;
    this.onChange({ min: box.min.map(r6), max: box.max.map(r6) }, { interacting });
  }
}
