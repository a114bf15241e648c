// The "Lights" panel: the scene's lights as the server holds them (ids from the server), add
// one of each type the server offers up to limits.max_lights, select one to move it (a
// directional light by two angles or on the sphere, a point light by its position, a spot by
// both), colour it, set its intensity and space (world or camera), whether it casts shadows and
// its soft-shadow cone (half aperture), a spot's beam and falloff, an area light's size, or
// delete it. Every edit hands the whole list to onChange: scene.update replaces `lights` whole
// (proto/README.md).

import { DirectionSphere, anglesOfDirection, directionFromAngles, toView, fromView,
  cameraToWorldPoint, worldToCameraPoint } from './lightsphere.js';
import { normalize } from './camera.js';

const clone = (v) => JSON.parse(JSON.stringify(v));
const r6 = (v) => Math.round(v * 1e6) / 1e6 + 0;
const toHex = (rgb) => '#' + rgb.slice(0, 3).map((c) => Math.round(Math.min(1, Math.max(0, c)) * 255).toString(16).padStart(2, '0')).join('');
const fromHex = (hex) => [1, 3, 5].map((i) => r6(parseInt(hex.slice(i, i + 2), 16) / 255));
// Where a new light goes, in camera space, so that adding one visibly changes the picture: a
// directional light from the upper left (the default light is the headlight), a point light
// above and right of the eye at the volume's half diagonal.
const NEW_FROM = normalize([-0.6, 0.6, 0.5]);
const NEW_POINT = [1, 1, 0];

/** A coordinate short enough for its box: 3 significant digits, at most 2 decimals. */
const fmtCoord = (v) => String(+v.toFixed(Math.max(0, Math.min(2, 2 - Math.floor(Math.log10(Math.abs(v) || 1))))));

export class LightsPanel {
  /**
   * @param {HTMLElement} root the panel's section
   * @param {{onChange: (lights: object[], opts: {interacting: boolean}) => void,
   *          view: () => {basis: object, eye: number[]}, size: () => number}} deps
   *   view gives the camera's basis {forward, right, up} and position; size the volume's half diagonal.
   */
  constructor(root, { onChange, view, size }) {
    this.root = root;
    this.onChange = onChange;
    this.view = view;
    this.size = size;
    this.q = (sel) => root.querySelector(sel);
    this.lights = [];
    this.items = new Map(); // light id -> its list item
    this.selectedId = null;
    this.pendingAdd = null; // ids before an add: the new light is the one the server adds
    this.maxLights = Infinity;
    this.types = [];
    this.spaces = [];
    this.sphere = new DirectionSphere(this.q('#light-sphere'), {
      onDrag: (viewDir, interacting) => this._edit((l) => {
        l.direction = normalize(fromView(viewDir, l.space, this.view().basis)).map(r6);
      }, interacting),
    });
    this._bind();
    this._render();
  }

  /** The light types and spaces the server offers, and how many lights a scene may have. */
  setCapabilities(caps) {
    this.types = caps.lightTypes;
    this.spaces = caps.lightSpaces;
    this.maxLights = caps.maxLights;
    this.caps = caps;
    const add = this.q('#light-add');
    add.replaceChildren(...this.types.map((t) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.dataset.lightType = t;
      b.textContent = `+ ${t}`;
      b.addEventListener('click', () => this.add(t));
      return b;
    }));
    const space = this.q('#light-space');
    space.replaceChildren(...this.spaces.map((s) => new Option(s, s)));
    this._render();
  }

  /** Adopt the scene's lights (normalised by the server: ids, defaults). Does not call onChange. */
  setLights(lights) {
    const before = this.pendingAdd;
    this.lights = Array.isArray(lights) ? clone(lights) : [];
    if (before) {
      const added = this.lights.find((l) => !before.has(l.id));
      if (added) this.selectedId = added.id;
      this.pendingAdd = null;
    }
    if (!this.lights.some((l) => l.id === this.selectedId)) this.selectedId = this.lights.length ? this.lights[0].id : null;
    this._render();
  }

  /** Lights shade only with render.shading on: say so beside them. */
  setShading(on) {
    this.q('#light-note').textContent = on ? '' : 'Shading is off: lights change nothing until it is on (Rendering).';
    this.root.classList.toggle('unlit', !on);
  }

  get selected() { return this.lights.find((l) => l.id === this.selectedId) || null; }

  /** The camera moved: a world-space light moves on the sphere. */
  cameraMoved() {
    const l = this.selected;
    if (l && l.type === 'directional' && l.space === 'world') this._showSphere(l);
  }

  add(type) {
    if (this.lights.length >= this.maxLights) return;
    const { basis, eye } = this.view();
    const light = this.caps.newLight(type);
    const space = light.space || 'camera';
    if (type === 'directional') {
      light.direction = normalize(fromView(NEW_FROM.map((c) => -c), space, basis)).map(r6);
    } else {
      // point, spot, area: above and right of the eye; a spot aims at the volume's centre, an area
      // light faces the eye (its edges along the view's right and up), both set up in camera space.
      const p = NEW_POINT.map((c) => c * this.size());
      const made = { ...light, space: 'camera', position: p.map(r6) };
      if (type === 'spot') made.direction = normalize(worldToCameraPoint([0, 0, 0], eye, basis).map((c, i) => c - p[i])).map(r6);
      if (type === 'area') {
        const e = 0.3 * this.size();
        made.edge_u = [r6(e), 0, 0];
        made.edge_v = [0, r6(e), 0];
      }
      this._setSpace(made, space);
      Object.assign(light, made);
    }
    this.pendingAdd = new Set(this.lights.map((l) => l.id));
    this.lights.push(light);
    this._emit(false);
  }

  remove(id) {
    this.lights = this.lights.filter((l) => l.id !== id);
    if (this.selectedId === id) this.selectedId = this.lights.length ? this.lights[0].id : null;
    this._emit(false);
  }

  _edit(fn, interacting) {
    const l = this.selected;
    if (!l) return;
    fn(l);
    this._emit(interacting);
  }

  _emit(interacting) {
    this._render();
    this.onChange(clone(this.lights), { interacting });
  }

  /** Change a light's space keeping it where it is now (by the camera as it looks now). */
  _setSpace(l, space) {
    if (l.space === space) return;
    const { basis, eye } = this.view();
    if (Array.isArray(l.direction)) {
      const v = toView(l.direction, l.space, basis); // view frame = camera space
      l.direction = normalize(fromView(v, space, basis)).map(r6);
    }
    if (Array.isArray(l.position)) {
      l.position = (space === 'world' ? cameraToWorldPoint(l.position, eye, basis) : worldToCameraPoint(l.position, eye, basis)).map(r6);
    }
    for (const k of ['edge_u', 'edge_v']) {
      if (Array.isArray(l[k])) l[k] = fromView(toView(l[k], l.space, basis), space, basis).map(r6);
    }
    l.space = space;
  }

  _bind() {
    const num = (id) => this.q(id);
    const angles = () => this._edit((l) => {
      const az = Number(num('#light-azimuth').value);
      const el = Number(num('#light-elevation').value);
      if (Number.isFinite(az) && Number.isFinite(el)) l.direction = directionFromAngles(az, Math.max(-90, Math.min(90, el)));
    }, false);
    num('#light-azimuth').addEventListener('change', angles);
    num('#light-elevation').addEventListener('change', angles);
    for (const [k, id] of ['#light-x', '#light-y', '#light-z'].entries()) {
      num(id).addEventListener('change', () => this._edit((l) => {
        const v = Number(num(id).value);
        if (Number.isFinite(v)) l.position = l.position.map((c, i) => (i === k ? r6(v) : c));
      }, false));
    }
    this.q('#light-color').addEventListener('input', (e) => this._edit((l) => { l.color = fromHex(e.target.value); }, false));
    const intensity = this.q('#light-intensity');
    intensity.addEventListener('input', () => this._edit((l) => { l.intensity = r6(Number(intensity.value)); }, true));
    intensity.addEventListener('change', () => this._edit((l) => { l.intensity = r6(Number(intensity.value)); }, false));
    this.q('#light-space').addEventListener('change', (e) => this._edit((l) => this._setSpace(l, e.target.value), false));
    this.q('#light-shadows').addEventListener('change', (e) => this._edit((l) => { l.shadows = e.target.checked; }, false));
    const slider = (id, set) => {
      const input = this.q(id);
      input.addEventListener('input', () => this._edit((l) => set(l, Number(input.value)), true));
      input.addEventListener('change', () => this._edit((l) => set(l, Number(input.value)), false));
    };
    slider('#light-cone', (l, v) => { l.cone_angle = r6(v); });
    slider('#light-spot-angle', (l, v) => { l.spot_angle = r6(v); });
    slider('#light-spot-falloff', (l, v) => { l.spot_falloff = r6(v); });
    slider('#light-area-size', (l, v) => {
      const len = v * this.size();
      for (const k of ['edge_u', 'edge_v']) {
        if (Array.isArray(l[k])) l[k] = normalize(l[k]).map((c) => r6(c * len));
      }
    });
  }

  _showSphere(l) {
    this.sphere.set(toView(l.direction, l.space, this.view().basis), l.color);
  }

  /**
   * One list item per light, kept across renders (keyed by id): an item rebuilt under the
   * pointer would swallow the click that a blur-triggered edit (typing, then clicking ×) starts.
   */
  _item(l, i) {
    const key = l.id || `new-${i}`;
    let li = this.items.get(key);
    if (!li) {
      li = document.createElement('li');
      li.className = 'light-item';
      li.innerHTML = '<button type="button" class="light-pick"><span class="swatch"></span><span class="light-name"></span>'
        + '<span class="light-what"></span></button><button type="button" class="light-delete small">×</button>';
      const id = () => li.dataset.lightId;
      li.querySelector('.light-pick').addEventListener('click', () => {
        if (!id()) return;
        this.selectedId = id();
        this._render();
      });
      li.querySelector('.light-delete').addEventListener('click', () => { if (id()) this.remove(id()); });
      this.items.set(key, li);
    }
    li.dataset.lightId = l.id || '';
    li.setAttribute('aria-selected', String(l.id !== undefined && l.id === this.selectedId));
    const sw = li.querySelector('.swatch');
    sw.style.background = toHex(l.color || [1, 1, 1]);
    sw.style.opacity = String(Math.min(1, 0.35 + 0.65 * Math.min(1, (l.intensity ?? 1) / 1.5)));
    li.querySelector('.light-name').textContent = l.id || 'new';
    li.querySelector('.light-what').textContent =
      `${l.type} · ${l.space || ''}${l.intensity !== undefined ? ` · ${Number(l.intensity).toFixed(2)}` : ''}`;
    li.querySelector('.light-pick').title = `Edit light ${l.id || i + 1}`;
    const del = li.querySelector('.light-delete');
    del.setAttribute('aria-label', `Delete light ${l.id || i + 1}`);
    del.title = 'Delete this light';
    del.disabled = !l.id;
    return li;
  }

  _render() {
    const list = this.q('#light-list');
    const items = this.lights.map((l, i) => this._item(l, i));
    const keep = new Set(items);
    for (const [key, li] of this.items) if (!keep.has(li)) this.items.delete(key);
    if (items.length !== list.children.length || items.some((li, i) => list.children[i] !== li)) list.replaceChildren(...items);
    const full = this.lights.length >= this.maxLights;
    for (const b of this.q('#light-add').querySelectorAll('button')) {
      b.disabled = full || this.pendingAdd !== null;
      b.title = full ? `A scene has at most ${this.maxLights} lights (server limit)` : `Add a ${b.dataset.lightType} light`;
    }
    const limit = Number.isFinite(this.maxLights) ? ` / ${this.maxLights}` : '';
    this.q('#light-count').textContent = `${this.lights.length}${limit}`;
    this.q('#light-empty').hidden = this.lights.length > 0;

    const l = this.selected;
    const edit = this.q('#light-edit');
    edit.hidden = !l;
    if (!l) { this.sphere.disable(); return; }
    this.q('#light-edit-title').textContent = `Light ${l.id}`;
    const dir = l.type === 'directional' || Array.isArray(l.direction);
    this.q('#light-direction').hidden = !dir;
    this.q('#light-position').hidden = !Array.isArray(l.position);
    if (dir && Array.isArray(l.direction)) {
      const { azimuth, elevation } = anglesOfDirection(l.direction);
      this._setValue('#light-azimuth', azimuth.toFixed(1));
      this._setValue('#light-elevation', elevation.toFixed(1));
      this.q('#light-angles-hint').textContent = l.space === 'world'
        ? 'Where it comes from; 0°, 0° is +z of the volume.'
        : 'Where it comes from; 0°, 0° is the eye (a headlight).';
      this._showSphere(l);
    }
    if (Array.isArray(l.position)) {
      const step = String(+(this.size() / 20).toPrecision(2));
      ['#light-x', '#light-y', '#light-z'].forEach((id, k) => {
        this.q(id).step = step;
        this._setValue(id, fmtCoord(Number(l.position[k])));
      });
    }
    this.q('#light-color').value = toHex(l.color || [1, 1, 1]);
    const intensity = Number(l.intensity ?? 1);
    this.q('#light-intensity').value = String(intensity);
    this.q('#light-intensity-out').value = intensity.toFixed(2);
    const space = this.q('#light-space');
    if (l.space && ![...space.options].some((o) => o.value === l.space)) space.add(new Option(l.space, l.space));
    space.value = l.space || '';
    this.q('#light-shadows').checked = Boolean(l.shadows);
    this._out('#light-cone', Number(l.cone_angle ?? 0));
    this.q('#light-cone-row').hidden = !l.shadows;
    this.q('#light-spot').hidden = l.type !== 'spot';
    if (l.type === 'spot') {
      this._out('#light-spot-angle', Number(l.spot_angle ?? 30));
      this._out('#light-spot-falloff', Number(l.spot_falloff ?? 0.25));
    }
    this.q('#light-area').hidden = l.type !== 'area';
    if (l.type === 'area' && Array.isArray(l.edge_u)) this._out('#light-area-size', Math.hypot(...l.edge_u) / (this.size() || 1));
    if (l.type === 'spot') this.q('#light-angles-hint').textContent = 'Where the beam comes from (it points the opposite way).';
  }

  /** A slider and its readout. */
  _out(sel, v) {
    if (!Number.isFinite(v)) return;
    this._setValue(sel, String(v));
    this.q(`${sel}-out`).value = v.toFixed(v >= 10 ? 0 : 2);
  }

  /** Set an input's value unless the person is typing in it. */
  _setValue(sel, v) {
    const el = this.q(sel);
    if (document.activeElement !== el) el.value = v;
  }
}
