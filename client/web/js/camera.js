// Turntable camera: orbit, zoom and pan around a target, producing the protocol's
// camera JSON {position, target, up, projection, fov, height} (proto/README.md,
// world space = the volume's physical space, centred on the volume).

const DEG = Math.PI / 180;
const MAX_ELEVATION = 89 * DEG; // keep the view direction off the up axis (look-at is degenerate there)

export const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
export const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
export const norm = (a) => Math.hypot(a[0], a[1], a[2]);
export const normalize = (a) => { const n = norm(a); return n > 0 ? scale(a, 1 / n) : [0, 0, 0]; };

/** Two unit axes perpendicular to `up` (and to each other): the turntable's ground plane. */
function groundAxes(up) {
  const seed = Math.abs(up[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0];
  // e2 is the "front" axis (azimuth 0); for up = +Y it is +Z, so azimuth 0 looks down -Z.
  const e1 = normalize(cross(up, seed));
  const e2 = normalize(cross(e1, up));
  return [e1, e2];
}

export class OrbitCamera {
  constructor() {
    this.target = [0, 0, 0];
    this.up = [0, 1, 0];
    this.distance = 3;
    this.azimuth = 0; // radians about `up`
    this.elevation = 0; // radians above the ground plane
    this.projection = 'perspective';
    this.fov = 30;
    this.height = 2;
  }

  clone() {
    const c = new OrbitCamera();
    Object.assign(c, this, { target: [...this.target], up: [...this.up] });
    return c;
  }

  /** Frame a centred box of physical `extent` [x, y, z], seen from the front, a little from above and the side. */
  frame(extent, { azimuth = 25, elevation = 20 } = {}) {
    const radius = 0.5 * Math.max(norm(extent), 1e-6);
    this.target = [0, 0, 0];
    this.up = [0, 1, 0];
    this.azimuth = azimuth * DEG;
    this.elevation = elevation * DEG;
    this.distance = (radius / Math.sin(this.fov * 0.5 * DEG)) * 1.05;
    this.height = 2.1 * radius;
    return this;
  }

  get position() {
    const [e1, e2] = groundAxes(this.up);
    const ce = Math.cos(this.elevation);
    const dir = add(add(scale(e1, ce * Math.sin(this.azimuth)), scale(e2, ce * Math.cos(this.azimuth))),
      scale(this.up, Math.sin(this.elevation)));
    return add(this.target, scale(dir, this.distance));
  }

  /** Orthonormal view basis {forward, right, up} of the current view. */
  basis() {
    const forward = normalize(sub(this.target, this.position));
    const right = normalize(cross(forward, this.up));
    return { forward, right, up: cross(right, forward) };
  }

  /** Turntable orbit by screen-space pixel deltas; `speed` radians per pixel. */
  orbit(dx, dy, speed = 0.008) {
    this.azimuth -= dx * speed;
    this.elevation = Math.max(-MAX_ELEVATION, Math.min(MAX_ELEVATION, this.elevation + dy * speed));
    this.azimuth = Math.atan2(Math.sin(this.azimuth), Math.cos(this.azimuth));
  }

  /** Zoom by a factor (> 1 moves away / shows more). */
  zoom(factor) {
    const f = Math.max(0.05, Math.min(20, factor));
    if (this.projection === 'orthographic') this.height = Math.max(1e-6, this.height * f);
    else this.distance = Math.max(1e-6, this.distance * f);
  }

  /** World units covered by one pixel at the target, for a viewport `viewportHeight` pixels high. */
  worldPerPixel(viewportHeight) {
    const h = this.projection === 'orthographic' ? this.height : 2 * this.distance * Math.tan(this.fov * 0.5 * DEG);
    return h / Math.max(1, viewportHeight);
  }

  /** Pan: move the target (and the eye with it) so the scene follows the pointer. */
  pan(dx, dy, viewportHeight) {
    const { right, up } = this.basis();
    const s = this.worldPerPixel(viewportHeight);
    this.target = add(this.target, add(scale(right, -dx * s), scale(up, dy * s)));
  }

  /** Switch projection keeping the visible size at the target the same. */
  setProjection(projection) {
    if (projection === this.projection) return;
    if (projection === 'orthographic') this.height = 2 * this.distance * Math.tan(this.fov * 0.5 * DEG);
    else this.distance = this.height / (2 * Math.tan(this.fov * 0.5 * DEG));
    this.projection = projection;
  }

  toJSON() {
    const r = (v) => Math.round(v * 1e6) / 1e6;
    return {
      position: this.position.map(r),
      target: this.target.map(r),
      up: this.up.map(r),
      projection: this.projection,
      fov: r(this.fov),
      height: r(this.height),
    };
  }

  /** Adopt a protocol camera JSON; the orbit angles are recovered from position - target. */
  static fromJSON(cam) {
    const c = new OrbitCamera();
    if (!cam) return c;
    if (Array.isArray(cam.target) && cam.target.length === 3) c.target = cam.target.map(Number);
    if (Array.isArray(cam.up) && cam.up.length === 3 && norm(cam.up) > 0) c.up = normalize(cam.up.map(Number));
    if (cam.projection === 'orthographic' || cam.projection === 'perspective') c.projection = cam.projection;
    if (Number.isFinite(cam.fov) && cam.fov > 0 && cam.fov < 180) c.fov = cam.fov;
    if (Number.isFinite(cam.height) && cam.height > 0) c.height = cam.height;
    if (Array.isArray(cam.position) && cam.position.length === 3) {
      const off = sub(cam.position.map(Number), c.target);
      const d = norm(off);
      if (d > 0) {
        const [e1, e2] = groundAxes(c.up);
        const dir = scale(off, 1 / d);
        c.distance = d;
        c.elevation = Math.max(-MAX_ELEVATION, Math.min(MAX_ELEVATION, Math.asin(Math.max(-1, Math.min(1, dot(dir, c.up))))));
        c.azimuth = Math.atan2(dot(dir, e1), dot(dir, e2));
      }
    }
    return c;
  }
}
