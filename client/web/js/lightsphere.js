// A light's direction: as two angles, in the view frame, and on a small sphere to drag it on.
//
// `direction` is the way the light travels (proto/README.md); people think of where it comes
// from, so the angles and the sphere show the opposite vector f = −direction:
// f = (cos el · sin az, sin el, cos el · cos az). In camera space (x right, y up, −z forward)
// az = el = 0 is light from the eye, the headlight; in world space it comes from +z.
// The sphere is drawn as the camera sees it, so a world-space light moves on it as you orbit.

import { dot, normalize, scale, add } from './camera.js';

const DEG = Math.PI / 180;
const r6 = (v) => Math.round(v * 1e6) / 1e6 + 0; // + 0: no -0 in JSON

/** The direction (travel) for light coming from azimuth `az`, elevation `el`, in degrees. */
export function directionFromAngles(az, el) {
  const a = az * DEG;
  const e = el * DEG;
  return [-Math.cos(e) * Math.sin(a), -Math.sin(e), -Math.cos(e) * Math.cos(a)].map(r6);
}

/** Inverse of directionFromAngles: {azimuth, elevation} in degrees (azimuth in (−180, 180]). */
export function anglesOfDirection(direction) {
  const f = normalize(scale(direction, -1));
  const elevation = Math.asin(Math.max(-1, Math.min(1, f[1]))) / DEG;
  const azimuth = Math.abs(f[0]) < 1e-12 && Math.abs(f[2]) < 1e-12 ? 0 : Math.atan2(f[0], f[2]) / DEG;
  return { azimuth: r6(azimuth), elevation: r6(elevation) };
}

/**
 * A vector of a light in `space` in the view frame (x right, y up, z towards the viewer),
 * given the camera's basis {forward, right, up}. Camera space already is that frame.
 */
export function toView(v, space, basis) {
  if (space !== 'world' || !basis) return [...v];
  return [dot(v, basis.right), dot(v, basis.up), -dot(v, basis.forward)];
}

/** Inverse of toView. */
export function fromView(v, space, basis) {
  if (space !== 'world' || !basis) return [...v];
  return add(add(scale(basis.right, v[0]), scale(basis.up, v[1])), scale(basis.forward, -v[2]));
}

/** A point of camera space (origin at the eye) in world space, and back. */
export function cameraToWorldPoint(p, eye, basis) { return add(eye, fromView(p, 'world', basis)); }
export function worldToCameraPoint(p, eye, basis) { return toView(p.map((c, i) => c - eye[i]), 'world', basis); }

/**
 * The sphere widget: shaded by the light it shows, a handle where the light comes from (hollow
 * when it comes from behind the sphere). Dragging moves the light over the hemisphere it was on
 * when the drag began: the visible one, or the far one for a back light.
 */
export class DirectionSphere {
  /** @param {HTMLCanvasElement} canvas @param {{onDrag: (viewDirection: number[], interacting: boolean) => void}} handlers */
  constructor(canvas, { onDrag }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.onDrag = onDrag;
    this.from = [0, 0, 1]; // where the light comes from, view frame
    this.color = [1, 1, 1];
    this.enabled = false;
    this.drag = null;
    this._bind();
    this.draw();
  }

  /** Show a light: its travel direction in the view frame and its colour. */
  set(viewDirection, color) {
    this.from = normalize(scale(viewDirection, -1));
    this.color = color || [1, 1, 1];
    this.enabled = true;
    this.draw();
  }

  disable() {
    this.enabled = false;
    this.draw();
  }

  _geometry() {
    const r = this.canvas.getBoundingClientRect();
    const side = Math.min(r.width, r.height);
    return { cx: r.width / 2, cy: r.height / 2, R: side / 2 - 7, rect: r };
  }

  /** Pointer at client (x, y) → "from" vector on hemisphere `hemi` (±1). */
  _fromPointer(e, hemi) {
    const { cx, cy, R, rect } = this._geometry();
    let x = (e.clientX - rect.left - cx) / R;
    let y = -(e.clientY - rect.top - cy) / R;
    const r = Math.hypot(x, y);
    if (r > 1) { x /= r; y /= r; }
    const z = hemi * Math.sqrt(Math.max(0, 1 - x * x - y * y));
    return [x, y, z];
  }

  _bind() {
    const c = this.canvas;
    c.addEventListener('pointerdown', (e) => {
      if (!this.enabled || e.button !== 0) return;
      this.drag = { id: e.pointerId, hemi: this.from[2] < -1e-6 ? -1 : 1 };
      try { c.setPointerCapture(e.pointerId); } catch (err) { /* pointer already gone */ }
      this._move(e, true);
      e.preventDefault();
    });
    c.addEventListener('pointermove', (e) => {
      if (this.drag && this.drag.id === e.pointerId) this._move(e, true);
    });
    const end = (e) => {
      if (!this.drag || this.drag.id !== e.pointerId) return;
      this.drag = null;
      this.onDrag(scale(this.from, -1), false);
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('keydown', (e) => {
      // Arrow keys turn the light by 5° (15° with shift) about the view's axes.
      if (!this.enabled) return;
      const step = (e.shiftKey ? 15 : 5) * DEG;
      const rot = { ArrowLeft: [0, -step], ArrowRight: [0, step], ArrowUp: [step, 0], ArrowDown: [-step, 0] }[e.key];
      if (!rot) return;
      e.preventDefault();
      let [x, y, z] = this.from;
      const [rx, ry] = rot;
      [y, z] = [y * Math.cos(rx) + z * Math.sin(rx), -y * Math.sin(rx) + z * Math.cos(rx)];
      [x, z] = [x * Math.cos(ry) + z * Math.sin(ry), -x * Math.sin(ry) + z * Math.cos(ry)];
      this.from = normalize([x, y, z]);
      this.draw();
      this.onDrag(scale(this.from, -1), false);
    });
    new ResizeObserver(() => this.draw()).observe(c);
  }

  _move(e, interacting) {
    this.from = this._fromPointer(e, this.drag.hemi);
    this.draw();
    this.onDrag(scale(this.from, -1), interacting);
  }

  draw() {
    const c = this.canvas;
    const { cx, cy, R, rect } = this._geometry();
    if (R < 4) return; // hidden: nothing to draw
    const dpr = window.devicePixelRatio || 1;
    const W = Math.max(1, Math.round(rect.width * dpr));
    const H = Math.max(1, Math.round(rect.height * dpr));
    if (c.width !== W || c.height !== H) { c.width = W; c.height = H; }
    const g = this.ctx;
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.clearRect(0, 0, W, H);
    // Lambert shading of the sphere by this light (plus a little ambient), in device pixels.
    const img = g.createImageData(W, H);
    const [fx, fy, fz] = this.from;
    const col = this.enabled ? this.color : [0.5, 0.5, 0.5];
    const Rd = R * dpr;
    for (let py = 0; py < H; py++) {
      for (let px = 0; px < W; px++) {
        const x = (px + 0.5 - cx * dpr) / Rd;
        const y = -(py + 0.5 - cy * dpr) / Rd;
        const rr = x * x + y * y;
        if (rr > 1) continue;
        const z = Math.sqrt(1 - rr);
        const lambert = this.enabled ? Math.max(0, x * fx + y * fy + z * fz) : 0.5;
        const i = 4 * (py * W + px);
        for (let k = 0; k < 3; k++) img.data[i + k] = Math.round(255 * Math.min(1, 0.10 + 0.8 * lambert * col[k]));
        img.data[i + 3] = Math.round(255 * Math.min(1, (1 - rr) * 40)); // soft rim
      }
    }
    g.putImageData(img, 0, 0);
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.strokeStyle = 'rgba(255, 255, 255, 0.25)';
    g.lineWidth = 1;
    g.beginPath(); g.arc(cx, cy, R, 0, 2 * Math.PI); g.stroke();
    g.setLineDash([2, 3]);
    g.beginPath(); g.moveTo(cx - R, cy); g.lineTo(cx + R, cy); g.moveTo(cx, cy - R); g.lineTo(cx, cy + R); g.stroke();
    g.setLineDash([]);
    if (!this.enabled) return;
    const hx = cx + fx * R;
    const hy = cy - fy * R;
    g.beginPath();
    g.arc(hx, hy, 5.5, 0, 2 * Math.PI);
    if (fz >= 0) {
      g.fillStyle = '#ffcc33';
      g.fill();
      g.strokeStyle = '#1b1d22';
    } else {
      g.strokeStyle = '#ffcc33'; // behind: hollow
    }
    g.lineWidth = 2;
    g.stroke();
  }
}
