// The "Clipping" panel: a crop box (render.crop, box coordinates in [0, 1]) and one clip
// plane through the volume centre (render.clip_planes, world space), proto/README.md.
//
// Clip plane model: a unit base normal n (an axis, or the camera's forward vector when
// "view direction" was pressed), a flip sign f (±1) and an offset o in world units along n.
// The plane sent is [f·n, −f·o]: it passes through o·n and keeps the side f·n points to.

export const AXES = Object.freeze({ x: [1, 0, 0], y: [0, 1, 0], z: [0, 0, 1] });
export const CROP_GAP = 0.01; // smallest crop extent per axis (the server wants min < max)
const AXIS_INDEX = { x: 0, y: 1, z: 2 };
const EPS = 1e-5;

const r6 = (v) => Math.round(v * 1e6) / 1e6 + 0; // + 0: no -0 in JSON or readouts
const clamp01 = (v) => Math.min(1, Math.max(0, v));
const unit = (v) => {
  const n = Math.hypot(v[0], v[1], v[2]);
  return n > 0 ? v.map((c) => c / n) : null;
};

export function defaultClip() {
  return { enabled: false, axis: 'x', normal: [1, 0, 0], flip: false, offset: 0 };
}

/** Half the diagonal of the volume's physical size (dims × spacing) in world units. */
export function halfDiagonal(info) {
  const dims = (info && info.dims) || [2, 2, 2];
  const sp = (info && info.spacing) || [1, 1, 1];
  return 0.5 * Math.hypot(...dims.map((n, i) => Number(n) * Number(sp[i] || 1))) || 1;
}

/** A valid {min, max} crop, or null for none / the whole box. */
export function normalizeCrop(crop) {
  if (!crop || !Array.isArray(crop.min) || !Array.isArray(crop.max)) return null;
  const min = [0, 1, 2].map((k) => clamp01(Number(crop.min[k]) || 0));
  const max = [0, 1, 2].map((k) => clamp01(Number.isFinite(Number(crop.max[k])) ? Number(crop.max[k]) : 1));
  for (let k = 0; k < 3; k++) if (!(min[k] < max[k])) return null;
  if (min.every((v) => v === 0) && max.every((v) => v === 1)) return null;
  return { min, max };
}

/** The render.clip_planes list for a clip state. */
export function clipPlanes(clip) {
  if (!clip || !clip.enabled) return [];
  const f = clip.flip ? -1 : 1;
  return [[...clip.normal.map((c) => r6(f * c)), r6(-f * clip.offset)]];
}

/** A clip state from untrusted JSON (a link), or null. */
export function sanitizeClip(obj) {
  if (!obj || typeof obj !== 'object') return null;
  const axis = ['x', 'y', 'z', 'view'].includes(obj.axis) ? obj.axis : null;
  const normal = axis && axis !== 'view' ? AXES[axis]
    : Array.isArray(obj.normal) && obj.normal.length === 3 && obj.normal.every(Number.isFinite) ? unit(obj.normal) : null;
  if (!axis || !normal) return null;
  return { enabled: Boolean(obj.enabled), axis, normal: normal.map(r6), flip: Boolean(obj.flip),
           offset: Number.isFinite(obj.offset) ? obj.offset : 0 };
}

const samePlanes = (a, b) => a.length === b.length
  && a.every((p, i) => p.length === 4 && p.every((c, k) => Math.abs(c - b[i][k]) < EPS));

/**
 * The clip state that shows `planes` (render.clip_planes as the server holds it): `prev` when it
 * already does (it keeps the person's axis, flip and offset), else one derived from the first plane.
 */
export function clipFromPlanes(planes, prev) {
  const base = prev || defaultClip();
  const list = Array.isArray(planes) ? planes : [];
  if (!list.length) return { ...base, enabled: false };
  if (prev && samePlanes(clipPlanes({ ...prev, enabled: true }), [list[0]])) return { ...prev, enabled: true };
  const [a, b, c, d] = list[0].map(Number);
  const len = Math.hypot(a, b, c) || 1;
  const m = [a / len, b / len, c / len];
  const dn = d / len;
  for (const [axis, e] of Object.entries(AXES)) {
    const s = m[AXIS_INDEX[axis]];
    if (Math.abs(Math.abs(s) - 1) < EPS && e.every((v, k) => k === AXIS_INDEX[axis] || Math.abs(m[k]) < EPS)) {
      return { enabled: true, axis, normal: [...e], flip: s < 0, offset: r6(s < 0 ? dn : -dn) };
    }
  }
  return { enabled: true, axis: 'view', normal: m.map(r6), flip: false, offset: r6(-dn) };
}

/**
 * Binds the panel's controls. `onChange(part, {interacting})` gets `{crop}` or `{clip_planes}`
 * (a render patch) for every edit; `interacting` is true while a slider is being dragged.
 * `viewDirection()` gives the camera's forward vector for the "view direction" button.
 */
export class ClipPanel {
  constructor(root, { onChange, viewDirection }) {
    this.root = root;
    this.onChange = onChange;
    this.viewDirection = viewDirection;
    this.crop = null;
    this.clip = defaultClip();
    this.halfDiagonal = 1;
    this.q = (sel) => root.querySelector(sel);
    this.cropInputs = [];
    for (const axis of ['x', 'y', 'z']) {
      for (const end of ['min', 'max']) this.cropInputs.push({ axis, end, k: AXIS_INDEX[axis], el: this.q(`#crop-${axis}-${end}`) });
    }
    this._bind();
    this._sync();
  }

  /** Size the offset slider for a volume: ± half its diagonal. */
  setVolume(info) {
    const h = halfDiagonal(info);
    this.halfDiagonal = h;
    const el = this.q('#clip-offset');
    el.min = String(-h);
    el.max = String(h);
    el.step = String(h / 200);
    this._sync();
  }

  /** Adopt the render options as the server holds them (does not call onChange). */
  setRender(render) {
    this.crop = normalizeCrop(render && render.crop);
    this.clip = clipFromPlanes(render && render.clip_planes, this.clip);
    this._sync();
  }

  /** Replace the clip state (a restored link, or the default for a new dataset); no onChange. */
  setClip(clip) {
    this.clip = sanitizeClip(clip) || defaultClip();
    this._sync();
  }

  get cropBox() { return this.crop || { min: [0, 0, 0], max: [1, 1, 1] }; }

  _emitCrop(interacting) {
    this._sync();
    this.onChange({ crop: this.crop && { min: [...this.crop.min], max: [...this.crop.max] } }, { interacting });
  }

  _emitClip(interacting) {
    this._sync();
    this.onChange({ clip_planes: clipPlanes(this.clip) }, { interacting });
  }

  _bind() {
    for (const c of this.cropInputs) {
      const edit = (interacting) => {
        const box = this.cropBox;
        const min = [...box.min];
        const max = [...box.max];
        let v = clamp01(Number(c.el.value));
        // min < max: the slider being moved stops short of the other end of its axis.
        if (c.end === 'min') { v = Math.min(v, max[c.k] - CROP_GAP); min[c.k] = Math.max(0, v); }
        else { v = Math.max(v, min[c.k] + CROP_GAP); max[c.k] = Math.min(1, v); }
        this.crop = normalizeCrop({ min: min.map(r6), max: max.map(r6) });
        this._emitCrop(interacting);
      };
      c.el.addEventListener('input', () => edit(true));
      c.el.addEventListener('change', () => edit(false));
    }
    this.q('#crop-reset').addEventListener('click', () => {
      this.crop = null;
      this._emitCrop(false);
    });

    this.q('#clip-enabled').addEventListener('change', (e) => {
      this.clip = { ...this.clip, enabled: e.target.checked };
      this._emitClip(false);
    });
    for (const b of this.root.querySelectorAll('[data-clip-axis]')) {
      b.addEventListener('click', () => {
        const axis = b.dataset.clipAxis;
        let normal = AXES[axis];
        if (axis === 'view') {
          normal = unit(this.viewDirection() || []) || this.clip.normal;
          normal = normal.map(r6);
        }
        this.clip = { ...this.clip, axis, normal: [...normal] };
        this._emitClip(false);
      });
    }
    this.q('#clip-flip').addEventListener('click', () => {
      this.clip = { ...this.clip, flip: !this.clip.flip };
      this._emitClip(false);
    });
    const offset = this.q('#clip-offset');
    const move = (interacting) => {
      const v = Number(offset.value);
      const snap = Math.abs(v) < 0.25 * Number(offset.step) ? 0 : v; // the centre stays reachable
      this.clip = { ...this.clip, offset: r6(snap) };
      this._emitClip(interacting);
    };
    offset.addEventListener('input', () => move(true));
    offset.addEventListener('change', () => move(false));
  }

  _sync() {
    const box = this.cropBox;
    for (const c of this.cropInputs) {
      const v = box[c.end][c.k];
      c.el.value = String(v); // also puts back a slider that was pushed past the other end
      c.el.nextElementSibling.value = v.toFixed(2);
    }
    this.q('#crop-reset').disabled = this.crop === null;
    this.q('#crop-readout').textContent = this.crop
      ? `keeps x ${fmtRange(box, 0)}, y ${fmtRange(box, 1)}, z ${fmtRange(box, 2)} of the box`
      : 'whole volume';

    const clip = this.clip;
    this.q('#clip-enabled').checked = clip.enabled;
    for (const b of this.root.querySelectorAll('[data-clip-axis]')) {
      b.setAttribute('aria-pressed', String(b.dataset.clipAxis === clip.axis));
      b.disabled = !clip.enabled;
    }
    const flip = this.q('#clip-flip');
    flip.disabled = !clip.enabled;
    flip.setAttribute('aria-pressed', String(clip.flip));
    const offset = this.q('#clip-offset');
    offset.disabled = !clip.enabled;
    const h = this.halfDiagonal;
    offset.value = String(Math.max(-h, Math.min(h, clip.offset)));
    offset.nextElementSibling.value = fmtNum(clip.offset);
    this.q('#clip-controls').classList.toggle('off', !clip.enabled);
    const p = clipPlanes({ ...clip, enabled: true })[0];
    this.q('#clip-readout').textContent = clip.enabled
      ? `keeps n·p + d ≥ 0, n = (${p.slice(0, 3).map(fmtNum).join(', ')}), d = ${fmtNum(p[3])}`
      : 'off';
  }
}

function fmtNum(v) {
  const a = Math.abs(v);
  const s = a >= 100 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(2);
  return Number(s) === 0 ? s.replace('-', '') : s;
}

const fmtRange = (box, k) => `${box.min[k].toFixed(2)}–${box.max[k].toFixed(2)}`;
