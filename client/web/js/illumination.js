// The illumination model and its light cache (render.illumination, render.output; thesis ch. 4):
// none / phong / phong_shadows / extinction from server.hello's illumination_models, ambient
// occlusion (enabled, radius, shells) and colour bleeding, the soft-shadow cone's sampling, the
// shadow rays' sampling and the light-cache resolution, and what the frame shows (outputs: the
// colour, or the first light's shadow factor, or the AO factor alone). Values shown are the
// scene's as the server normalised them; every edit is a partial render patch.

const el = (tag, props = {}, ...children) => {
  const node = Object.assign(document.createElement(tag), props);
  node.append(...children.filter(Boolean));
  return node;
};

//: Sliders: [path in render.illumination, label, min, max, step, title]. A row shows while the model in
//: use reads its first field (server.hello capabilities.illumination[model].uses).
const SLIDERS = [
  [['ao', 'radius'], 'AO radius', 0.5, 32, 0.5, 'Ambient-occlusion neighbourhood radius, voxels'],
  [['ao', 'shells'], 'AO shells', 1, 16, 1, 'Cube shells of the summed-area table (thesis Fig. 4.4)'],
  [['soft_shadows', 'samples_per_unit'], 'Cone cuboids', 2, 200, 1, 'Soft-shadow cuboids per unit length (the volume\'s longest edge), before growth'],
  [['soft_shadows', 'growth'], 'Cone growth', 0, 0.5, 0.01, 'Each next cuboid is 1 + growth times longer'],
  [['shadow_rays', 'samples_per_unit'], 'Ray samples', 10, 1000, 10, 'Shadow-ray samples per unit length (the volume\'s longest edge)'],
  [['cache_scale'], 'Cache scale', 0.05, 1, 0.05, 'Light-cache cells per voxel (resolution of the SAT and the caches)'],
];

const get = (obj, path) => path.reduce((o, k) => (o && typeof o === 'object' ? o[k] : undefined), obj);
const nest = (path, v) => path.reduceRight((acc, k) => ({ [k]: acc }), v);
const fmt = (v) => (Math.abs(v) >= 10 ? v.toFixed(0) : v.toFixed(2));

export class IlluminationPanel {
  /** @param {{box: HTMLElement, onChange: (patch: object, opts: {interacting: boolean}) => void}} deps */
  constructor({ box, onChange }) {
    this.onChange = onChange;
    this.render = null;
    this.model = el('select', { id: 'illum-model' });
    this.output = el('select', { id: 'render-output', title: 'color, or one lighting term alone: the first light\'s shadow factor, or the ambient occlusion factor' });
    this.about = el('p', { className: 'readout', id: 'illum-about' });
    this.ao = el('input', { type: 'checkbox', id: 'ao-enabled' });
    this.bleeding = el('input', { type: 'checkbox', id: 'bleeding' });
    this.checks = el('div', { className: 'row checks' },
      el('label', {}, this.ao, ' ambient occlusion'), el('label', {}, this.bleeding, ' colour bleeding'));
    this.info = {};
    this.sliders = SLIDERS.map(([path, label, min, max, step, title]) => {
      const id = `illum-${path.join('-').replace(/_/g, '-')}`;
      const input = el('input', { type: 'range', id, min, max, step });
      const out = el('output', { htmlFor: id });
      const row = el('div', { className: 'row slider', title }, el('label', { htmlFor: id, textContent: label }), input, out);
      const send = (interacting) => {
        out.value = fmt(Number(input.value));
        this._send({ illumination: nest(path, Number(input.value)) }, interacting);
      };
      input.addEventListener('input', () => send(true));
      input.addEventListener('change', () => send(false));
      return { path, input, out, row };
    });
    // The server turns shading on when a lit model is chosen without saying shading.
    this.model.addEventListener('change', () => this._send({ illumination: { model: this.model.value } }, false));
    this.output.addEventListener('change', () => this._send({ output: this.output.value }, false));
    this.ao.addEventListener('change', () => this._send({ illumination: { ao: { enabled: this.ao.checked } } }, false));
    this.bleeding.addEventListener('change', () => this._send({ illumination: { bleeding: this.bleeding.checked } }, false));
    box.append(el('h3', { textContent: 'Illumination' }),
      el('div', { className: 'row' }, el('label', { htmlFor: 'illum-model', textContent: 'Model' }), this.model),
      this.about, this.checks, ...this.sliders.map((s) => s.row),
      el('div', { className: 'row' }, el('label', { htmlFor: 'render-output', textContent: 'Show' }), this.output));
  }

  /** The models and outputs the server offers (server.hello). */
  setCapabilities(caps) {
    this.info = caps.illumination;
    this.model.replaceChildren(...caps.illuminationModels.map((m) => {
      const o = new Option(m.replace('_', ' + '), m);
      o.title = (this.info[m] && this.info[m].description) || '';
      return o;
    }));
    this.output.replaceChildren(...caps.outputs.map((o) => new Option(o, o)));
    if (!this.render && caps.defaultRender()) this.show(caps.defaultRender());
  }

  /** Show the scene's render options (does not call onChange). */
  show(render) {
    if (!render || !render.illumination) return;
    this.render = JSON.parse(JSON.stringify(render));
    const ill = this.render.illumination;
    const model = ill.model;
    const info = this.info[model] || { description: '', uses: [] };
    const uses = render.shading ? info.uses : [];
    this._select(this.model, model);
    if (render.output !== undefined) this._select(this.output, render.output);
    this.about.textContent = render.shading ? info.description : 'Shading is off: nothing is lit.';
    this.ao.checked = Boolean(ill.ao && ill.ao.enabled);
    this.bleeding.checked = Boolean(ill.bleeding);
    this.ao.parentElement.hidden = !uses.includes('ao');
    this.bleeding.parentElement.hidden = !uses.includes('bleeding');
    for (const s of this.sliders) {
      const v = Number(get(ill, s.path));
      s.row.hidden = !uses.includes(s.path[0]);
      if (!Number.isFinite(v)) continue;
      if (v > Number(s.input.max)) s.input.max = String(v);
      if (v < Number(s.input.min)) s.input.min = String(v);
      s.input.value = String(v);
      s.out.value = fmt(v);
    }
  }

  _send(patch, interacting) {
    if (!this.render) return;
    const r = this.render;
    const ill = { ...r.illumination, ...(patch.illumination || {}) };
    for (const k of ['ao', 'soft_shadows', 'shadow_rays']) {
      if (patch.illumination && patch.illumination[k]) ill[k] = { ...r.illumination[k], ...patch.illumination[k] };
    }
    this.show({ ...r, ...patch, illumination: ill });   // sliders and rows follow at once; the server's answer wins
    this.onChange(patch, { interacting });
  }

  _select(sel, v) {
    if (![...sel.options].some((o) => o.value === v)) sel.add(new Option(v, v));
    sel.value = v;
  }
}
