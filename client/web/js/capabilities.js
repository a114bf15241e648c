// What this server offers, read from server.hello's capabilities (proto/README.md): the
// page's only source of enumerations (renderers and their compositing forms, compositing
// names, colormaps, basis forms and their parameters, presets, light types and spaces,
// illumination models and outputs) and
// of defaults (render options, the default light and lights, the first TF). Nothing in the
// page repeats a server table: a renderer or colormap the server adds shows up by itself.

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);
const names = (v) => (Array.isArray(v) ? v.filter((x) => typeof x === 'string') : []);
const clone = (v) => (v === undefined ? undefined : JSON.parse(JSON.stringify(v)));

// Parameter names as the thesis writes them (µ, σ); any other name is shown as it is.
const SYMBOLS = { mu: 'µ', sigma: 'σ' };
const paramLabel = (name) => name.split('.').map((part) => SYMBOLS[part] || part).join(' ');

export class Capabilities {
  /** @param {object} caps server.hello's `capabilities` */
  constructor(caps = {}) {
    this.raw = caps;
    this.compositing = names(caps.compositing);
    // [{name, description, compositing, features}]; a renderer that lists no forms takes every one.
    this.renderers = (Array.isArray(caps.renderers) ? caps.renderers : []).map((r) => (typeof r === 'string'
      ? { name: r, description: '', compositing: [...this.compositing] }
      : { name: String(r.name), description: r.description || '',
          compositing: Array.isArray(r.compositing) ? names(r.compositing) : [...this.compositing],
          ...(Array.isArray(r.features) ? { features: names(r.features) } : {}) }));
    this.colormaps = names(caps.colormaps);
    this.basis = isObject(caps.basis) ? caps.basis : {}; // kind -> {params: [{name, default, min, max}], ...}
    this.presets = names(caps.presets);
    this.synthetic = names(caps.synthetic);
    this.lightTypes = names(caps.light_types);
    this.lightSpaces = names(caps.light_spaces);
    this.illuminationModels = names(caps.illumination_models);
    this.outputs = names(caps.outputs);
    this.illumination = isObject(caps.illumination) ? caps.illumination : {}; // model -> {description, uses}
    this.formats = names(caps.formats);
    this.limits = isObject(caps.limits) ? caps.limits : {};
    this.defaults = isObject(caps.defaults) ? caps.defaults : {};
    this.gl = isObject(caps.gl) ? caps.gl : {};
  }

  renderer(name) { return this.renderers.find((r) => r.name === name) || null; }

  /** Whether renderer `name` implements `feature` (its table entry's features; true when unknown). */
  supports(name, feature) {
    const r = this.renderer(name);
    return !r || !Array.isArray(r.features) || r.features.includes(feature);
  }

  /** Names of the renderers that implement `feature`. */
  renderersWith(feature) {
    return this.renderers.filter((r) => Array.isArray(r.features) && r.features.includes(feature)).map((r) => r.name);
  }

  /** The compositing forms renderer `name` supports (all of them for an unknown renderer). */
  compositingFor(name) {
    const r = this.renderer(name);
    return r ? r.compositing : [...this.compositing];
  }

  /** A copy of the server's default render options (full RenderOptions JSON), or null. */
  defaultRender() { return isObject(this.defaults.render) ? clone(this.defaults.render) : null; }

  /** A copy of the default TF, or null. */
  defaultTf() { return isObject(this.defaults.tf) ? clone(this.defaults.tf) : null; }

  /** A copy of the lights a new scene gets, or null. */
  defaultLights() { return Array.isArray(this.defaults.lights) ? clone(this.defaults.lights) : null; }

  /**
   * A new light of `type` from the server's default light: its colour, intensity and space.
   * The default light is directional; other fields (a point's position) come from `extra`.
   */
  newLight(type, extra = {}) {
    const base = isObject(this.defaults.light) ? clone(this.defaults.light) : {};
    delete base.id; // the server assigns the lowest unused id
    if (base.type !== type) {
      delete base.direction;
      delete base.position;
    }
    return { ...base, type, ...extra };
  }

  /** The basis forms and their parameter specs: [{kind, label, params: [{name, label, default, min, max}]}]. */
  basisForms() {
    return Object.entries(this.basis).map(([kind, spec]) => ({
      kind,
      label: (spec && (spec.label || spec.title)) || kind.replace(/_/g, ' '),
      description: (spec && spec.description) || '',
      params: (spec && Array.isArray(spec.params) ? spec.params : []).map((p) => ({
        name: String(p.name), label: p.label || paramLabel(String(p.name)),
        default: Number(p.default), min: Number(p.min), max: Number(p.max),
      })),
    }));
  }

  get maxLights() {
    const n = Number(this.limits.max_lights);
    return Number.isInteger(n) && n >= 0 ? n : Infinity;
  }

  /** A named limit as a positive number, or `fallback` when the server names none. */
  limit(name, fallback = Infinity) {
    const n = Number(this.limits[name]);
    return Number.isFinite(n) && n > 0 ? n : fallback;
  }
}
