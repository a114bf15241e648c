// Orientation in the 3D view (issue 11 item 4). World space is patient space (LPS) centred on
// the volume, as server.hello's capabilities.orientation says (labels, standard views, the part
// of the view a framed box fills); volume.info.orientation places the box (direction, center).
// This module draws the orientation cube (L/R/A/P/S/I faces) and a scale bar in millimetres
// over the 3D view, the slice planes and the crosshair when the slice views ask for it, and
// offers the standard-view buttons. Nothing here is a copy of a server table.

import { add, sub, scale, dot, cross, norm, normalize } from './camera.js';

const DEG = Math.PI / 180;
const NICE = [1, 2, 5];

/** The volume's box in world space: {dims, spacing, extent, direction (rows), corners, center (LPS)}. */
export function volumeGeometry(info) {
  const dims = (info && info.dims) || [2, 2, 2];
  const spacing = (info && info.spacing) || [1, 1, 1];
  const o = (info && info.orientation) || {};
  const direction = Array.isArray(o.direction) && o.direction.length === 3 ? o.direction : [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  const extent = dims.map((n, a) => (n - 1) * spacing[a]);
  const corners = [];
  for (let i = 0; i < 8; i++) {
    const q = [0, 1, 2].map((a) => ((i >> a) & 1 ? 0.5 : -0.5) * extent[a]);
    corners.push(direction.map((row) => dot(row, q)));
  }
  // Volume-frame axis a in world space: column a of the direction matrix.
  const axes = [0, 1, 2].map((a) => direction.map((row) => row[a]));
  return { dims, spacing, extent, direction, corners, axes, center: o.center || [0, 0, 0], source: o.source || 'default',
    codes: o.axes || '' };
}

/** World → volume-frame voxel index (continuous), the inverse of the box placement. */
export function voxelOf(geom, p) {
  return [0, 1, 2].map((a) => dot(geom.axes[a], p) / geom.spacing[a] + (geom.dims[a] - 1) / 2);
}

/** The basis of a look-at camera JSON as the server builds it (render/camera.py: Camera.basis). */
export function cameraBasis(cam) {
  const forward = normalize(sub(cam.target, cam.position));
  const right = normalize(cross(forward, cam.up));
  return { forward, right, up: cross(right, forward) };
}

/**
 * A camera JSON on the volume's centre from a standard view (capabilities.orientation.views[name]:
 * {direction, up}) whose box projection spans `fill` of a square view: the server's view_camera.
 */
export function viewCamera(geom, view, { projection = 'perspective', fov = 30, fill = 0.8 } = {}) {
  const w = normalize(view.direction);
  let u = view.up ? normalize(view.up) : [0, 0, 1];
  const right = normalize(cross(scale(w, -1), u));
  u = cross(right, scale(w, -1));
  const xs = geom.corners.map((c) => dot(c, right));
  const ys = geom.corners.map((c) => dot(c, u));
  const zs = geom.corners.map((c) => dot(c, w));
  const diag = Math.max(norm(geom.extent), 1e-9);
  const halfMax = Math.max(...xs.map((x, i) => Math.max(Math.abs(x), Math.abs(ys[i]))), 1e-9);
  if (projection === 'orthographic') {
    const dist = Math.max(...zs) + diag;
    return { position: scale(w, dist), target: [0, 0, 0], up: u, projection, fov, height: (2 * halfMax) / fill };
  }
  const t = Math.tan(fov * 0.5 * DEG);
  const ptp = (a) => Math.max(...a) - Math.min(...a);
  const span = (d) => Math.max(ptp(xs.map((x, i) => x / (d - zs[i]))), ptp(ys.map((y, i) => y / (d - zs[i]))));
  const near = Math.max(...zs) + 1e-9 * Math.max(diag, 1);
  let lo = near;
  let hi = near + halfMax / (t * fill) + 1;
  while (span(hi) > 2 * t * fill) hi = near + 2 * (hi - near);
  for (let i = 0; i < 60; i++) {
    const mid = 0.5 * (lo + hi);
    if (span(mid) > 2 * t * fill) lo = mid; else hi = mid;
  }
  return { position: scale(w, hi), target: [0, 0, 0], up: u, projection, fov, height: 2 * hi * t };
}

/** Canvas pixel [x, y] of world point `p` seen by camera JSON `cam` on a w×h canvas, or null behind it. */
export function projectPoint(cam, p, w, h) {
  const { forward, right, up } = cameraBasis(cam);
  const d = sub(p, cam.position);
  const aspect = w / h;
  let x;
  let y;
  if (cam.projection === 'orthographic') {
    x = dot(d, right) / (0.5 * cam.height * aspect);
    y = dot(d, up) / (0.5 * cam.height);
  } else {
    const z = dot(d, forward);
    if (z <= 1e-9) return null;
    const t = Math.tan(cam.fov * 0.5 * DEG);
    x = dot(d, right) / (z * t * aspect);
    y = dot(d, up) / (z * t);
  }
  return [((x + 1) / 2) * w, ((1 - y) / 2) * h];
}

/** A "nice" length (1, 2 or 5 × 10^k) at most `max`. */
export function niceLength(max) {
  if (!(max > 0)) return 0;
  const k = Math.floor(Math.log10(max));
  let best = 10 ** k;
  for (const m of NICE) if (m * 10 ** k <= max) best = m * 10 ** k;
  return best;
}

export function fmtMm(v) {
  if (!Number.isFinite(v)) return '–';
  if (Math.abs(v) >= 100) return `${v.toFixed(0)} mm`;
  if (Math.abs(v) >= 10) return `${v.toFixed(1)} mm`;
  return `${v.toFixed(2)} mm`;
}

/** Text with a dark outline, readable on bright voxels as on black. */
export function outlinedText(ctx, text, x, y, dpr = 1) {
  ctx.save();
  ctx.strokeStyle = 'rgba(0, 0, 0, 0.85)';
  ctx.lineWidth = 3 * dpr;
  ctx.lineJoin = 'round';
  ctx.strokeText(text, x, y);
  ctx.restore();
  ctx.fillText(text, x, y);
}

/** Draw a scale bar (bottom, centred at x) for `mmPerPx` world millimetres per canvas pixel. */
export function drawScaleBar(ctx, x, y, mmPerPx, maxPx, dpr = 1) {
  const len = niceLength(mmPerPx * maxPx);
  if (!len) return null;
  const px = len / mmPerPx;
  ctx.save();
  ctx.fillStyle = 'rgba(255,255,255,0.9)';
  ctx.beginPath();
  ctx.moveTo(x - px / 2, y); ctx.lineTo(x + px / 2, y);
  ctx.moveTo(x - px / 2, y - 5 * dpr); ctx.lineTo(x - px / 2, y + 1 * dpr);
  ctx.moveTo(x + px / 2, y - 5 * dpr); ctx.lineTo(x + px / 2, y + 1 * dpr);
  ctx.strokeStyle = 'rgba(0,0,0,0.8)';
  ctx.lineWidth = 4 * dpr;
  ctx.stroke();
  ctx.strokeStyle = 'rgba(255,255,255,0.9)';
  ctx.lineWidth = 2 * dpr;
  ctx.stroke();
  ctx.font = `${11 * dpr}px system-ui, sans-serif`;
  ctx.textAlign = 'center';
  ctx.textBaseline = 'bottom';
  outlinedText(ctx, len >= 1 ? `${len} mm` : `${len.toPrecision(1)} mm`, x, y - 6 * dpr, dpr);
  ctx.restore();
  return { mm: len, px };
}

/** The label of a world direction: the letter of the patient direction it points to most. */
export function directionLabel(labels, v) {
  const a = [0, 1, 2].reduce((best, i) => (Math.abs(v[i]) > Math.abs(v[best]) ? i : best), 0);
  const pair = labels[['x', 'y', 'z'][a]] || ['-', '+'];
  return v[a] > 0 ? pair[1] : pair[0];
}

export class OrientationOverlay {
  /**
   * @param {{stage: HTMLElement, viewbar: HTMLElement, view: HTMLCanvasElement,
   *          camera: () => object|null, onView: (cameraJson: object) => void}} deps
   *   camera(): the 3D view's camera JSON now; onView: a standard view was picked.
   */
  constructor({ stage, viewbar, view, camera, onView }) {
    this.view = view;
    this.cameraNow = camera;
    this.onView = onView;
    this.orientation = {};
    this.geom = null;
    this.planes = []; // [{color, point, normal}] the slice views' planes, drawn when showPlanes
    this.cursor = null; // the crosshair point (world)
    this.showPlanes = false;
    this.canvas = document.createElement('canvas');
    this.canvas.className = 'orientation-overlay';
    this.canvas.setAttribute('aria-hidden', 'true');
    stage.append(this.canvas);
    this.ctx = this.canvas.getContext('2d');
    this.buttons = document.createElement('div');
    this.buttons.className = 'seg views';
    this.buttons.setAttribute('role', 'group');
    this.buttons.setAttribute('aria-label', 'Standard views');
    viewbar.prepend(this.buttons);
    this.scaleBar = null; // what the last draw showed: {mm, px}
  }

  /** capabilities.orientation: labels and standard views (buttons). */
  setCapabilities(caps) {
    this.orientation = (caps.raw && caps.raw.orientation) || {};
    const views = this.orientation.views || {};
    this.buttons.replaceChildren(...Object.keys(views).map((name) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.dataset.view = name;
      b.textContent = name[0].toUpperCase();
      b.title = `View from the ${name} side`;
      b.setAttribute('aria-label', `${name} view`);
      b.addEventListener('click', () => this.pick(name));
      return b;
    }));
  }

  get labels() { return this.orientation.labels || { x: ['R', 'L'], y: ['A', 'P'], z: ['I', 'S'] }; }

  setVolume(info) {
    this.geom = volumeGeometry(info);
    this.draw();
  }

  /** The camera JSON of standard view `name` for the open volume (keeping the projection). */
  cameraFor(name, projection = 'perspective', fov = 30) {
    const view = (this.orientation.views || {})[name];
    if (!view || !this.geom) return null;
    return viewCamera(this.geom, view, { projection, fov, fill: this.orientation.fill || 0.8 });
  }

  pick(name) {
    const now = this.cameraNow();
    const cam = this.cameraFor(name, now ? now.projection : 'perspective', now ? now.fov : 30);
    if (cam) this.onView(cam);
  }

  _fit() {
    const r = this.view.getBoundingClientRect();
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    const w = Math.max(1, Math.round(r.width * dpr));
    const h = Math.max(1, Math.round(r.height * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) { this.canvas.width = w; this.canvas.height = h; }
    return dpr;
  }

  draw() {
    const dpr = this._fit();
    const ctx = this.ctx;
    const { width: W, height: H } = this.canvas;
    ctx.clearRect(0, 0, W, H);
    const cam = this.cameraNow();
    if (!cam || !this.geom) return;
    if (this.showPlanes) this._drawPlanes(ctx, cam, W, H, dpr);
    this._drawCube(ctx, cam, W, H, dpr);
    // Scale bar: millimetres per pixel at the camera's target (the volume's centre by default).
    const { forward } = cameraBasis(cam);
    const dist = Math.max(1e-9, dot(sub(cam.target, cam.position), forward));
    const worldH = cam.projection === 'orthographic' ? cam.height : 2 * dist * Math.tan(cam.fov * 0.5 * DEG);
    // Bottom right, left of the cube (the statistics sit bottom left).
    this.scaleBar = drawScaleBar(ctx, W - 170 * dpr, H - 14 * dpr, worldH / H, Math.min(W * 0.25, 180 * dpr), dpr);
  }

  _drawCube(ctx, cam, W, H, dpr) {
    const { forward, right, up } = cameraBasis(cam);
    const size = 34 * dpr;
    const cx = W - size - 16 * dpr;
    const cy = H - size - 16 * dpr;
    const proj = (v) => [cx + dot(v, right) * size * 0.62, cy - dot(v, up) * size * 0.62];
    const faces = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];
    ctx.save();
    ctx.font = `bold ${12 * dpr}px system-ui, sans-serif`;
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    // Faces toward the viewer, farthest first, each a square with its patient letter.
    const visible = faces.map((n) => ({ n, facing: -dot(n, forward) })).filter((f) => f.facing > 0.05)
      .sort((a, b) => a.facing - b.facing);
    for (const { n, facing } of visible) {
      // Two unit vectors spanning the face.
      const u1 = Math.abs(n[0]) ? [0, 1, 0] : [1, 0, 0];
      const u2 = cross(n, u1);
      const pts = [[1, 1], [1, -1], [-1, -1], [-1, 1]].map(([s, t]) => proj(add(n, add(scale(u1, s), scale(u2, t)))));
      ctx.beginPath();
      pts.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
      ctx.closePath();
      ctx.fillStyle = `rgba(60, 90, 130, ${0.35 + 0.45 * facing})`;
      ctx.strokeStyle = 'rgba(200, 220, 255, 0.8)';
      ctx.lineWidth = dpr;
      ctx.fill();
      ctx.stroke();
      const c = proj(n);
      ctx.fillStyle = `rgba(255, 255, 255, ${0.4 + 0.6 * facing})`;
      ctx.fillText(directionLabel(this.labels, n), c[0], c[1]);
    }
    ctx.restore();
  }

  /** The slice planes cut by the box, as outlines in each view's colour, and the crosshair point. */
  _drawPlanes(ctx, cam, W, H, dpr) {
    ctx.save();
    ctx.lineWidth = 1.5 * dpr;
    for (const plane of this.planes) {
      const poly = planeBoxPolygon(this.geom, plane.point, plane.normal);
      const pts = poly.map((p) => projectPoint(cam, p, W, H));
      if (pts.length < 3 || pts.some((p) => !p)) continue;
      ctx.strokeStyle = plane.color;
      ctx.beginPath();
      pts.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
      ctx.closePath();
      ctx.stroke();
    }
    if (this.cursor) {
      const p = projectPoint(cam, this.cursor, W, H);
      if (p) {
        ctx.strokeStyle = '#fff';
        ctx.beginPath();
        ctx.arc(p[0], p[1], 4 * dpr, 0, 2 * Math.PI);
        ctx.stroke();
      }
    }
    ctx.restore();
  }
}

/** The polygon where the plane (point, normal) cuts the volume's box (world), ordered around it. */
export function planeBoxPolygon(geom, point, normal) {
  const c = geom.corners;
  const edges = [];
  for (let i = 0; i < 8; i++) for (let a = 0; a < 3; a++) if (!((i >> a) & 1)) edges.push([i, i | (1 << a)]);
  const n = normalize(normal);
  const pts = [];
  for (const [i, j] of edges) {
    const di = dot(sub(c[i], point), n);
    const dj = dot(sub(c[j], point), n);
    if ((di <= 0 && dj > 0) || (di > 0 && dj <= 0)) {
      const t = di / (di - dj);
      pts.push(add(c[i], scale(sub(c[j], c[i]), t)));
    }
  }
  if (pts.length < 3) return pts;
  const mid = scale(pts.reduce((s, p) => add(s, p), [0, 0, 0]), 1 / pts.length);
  const e1 = normalize(sub(pts[0], mid));
  const e2 = cross(n, e1);
  return pts.sort((p, q) => Math.atan2(dot(sub(p, mid), e2), dot(sub(p, mid), e1))
    - Math.atan2(dot(sub(q, mid), e2), dot(sub(q, mid), e1)));
}
