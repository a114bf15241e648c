// DOM wiring of the "Rendering" and "Camera" panels. The option lists come from the server
// (Capabilities): the renderer selector lists server.hello's renderers, and the compositing
// selector only the forms the chosen renderer supports. Values shown are the scene's render
// options as the server normalised them; before a scene exists, the server's defaults.

const $ = (id) => document.getElementById(id);

export class RenderControls {
  /** @param {{onChange: (patch: object, opts: {interacting: boolean}) => void}} handlers a partial render patch */
  constructor({ onChange }) {
    this.onChange = onChange;
    this.caps = null;
    this.render = null;
    this._bind();
  }

  setCapabilities(caps) {
    this.caps = caps;
    const sel = $('renderer');
    sel.replaceChildren(...caps.renderers.map((r) => {
      const o = new Option(r.name, r.name);
      if (r.description) o.title = r.description;
      return o;
    }));
    sel.disabled = !caps.renderers.length;
    const defaults = caps.defaultRender();
    if (!this.render && defaults) this.show(defaults);
  }

  /** Show render options (the scene's, normalised); does not call onChange. */
  show(render) {
    if (!render) return;
    this.render = JSON.parse(JSON.stringify(render));
    const r = this.render;
    this._select('renderer', r.renderer);
    this._fillCompositing(r.renderer);
    this._select('compositing', r.compositing);
    const entry = this.caps && this.caps.renderer(r.renderer);
    $('renderer-about').textContent = entry && entry.description ? entry.description : '';
    this._slider('step', r.step);
    this._slider('interactive-scale', r.interactive && r.interactive.scale);
    $('shading').checked = Boolean(r.shading);
    $('jitter').checked = Boolean(r.jitter);
    $('skip-empty').checked = Boolean(r.skip_empty);
  }

  _fillCompositing(renderer) {
    const forms = this.caps ? this.caps.compositingFor(renderer) : [];
    const sel = $('compositing');
    const now = [...sel.options].map((o) => o.value);
    if (now.length !== forms.length || now.some((v, i) => v !== forms[i])) sel.replaceChildren(...forms.map((f) => new Option(f, f)));
  }

  _select(id, v) {
    const sel = $(id);
    if (v === undefined) return;
    if (![...sel.options].some((o) => o.value === v)) sel.add(new Option(v, v));
    sel.value = v;
  }

  _slider(id, v) {
    if (!Number.isFinite(v)) return;
    const el = $(id);
    // Widen the slider when the server's value lies outside the range the page offers.
    if (v < Number(el.min)) el.min = String(v);
    if (v > Number(el.max)) el.max = String(v);
    el.value = String(v);
    $(`${id}-out`).value = v.toFixed(2);
  }

  /** The compositing form to use after switching to `renderer`: the current one if it supports it. */
  _compositingFor(renderer) {
    const forms = this.caps.compositingFor(renderer);
    const cur = this.render && this.render.compositing;
    if (forms.includes(cur)) return cur;
    const d = this.caps.defaultRender();
    return d && forms.includes(d.compositing) ? d.compositing : forms[0];
  }

  _bind() {
    const edit = (patch, interacting = false) => {
      if (!this.render) return;
      Object.assign(this.render, patch);
      this.show(this.render);
      this.onChange(patch, { interacting });
    };
    $('renderer').addEventListener('change', (e) => {
      const renderer = e.target.value;
      const compositing = this._compositingFor(renderer);
      edit(compositing === undefined ? { renderer } : { renderer, compositing });
    });
    $('compositing').addEventListener('change', (e) => edit({ compositing: e.target.value }));
    const slider = (id, patch) => {
      $(id).addEventListener('input', (e) => edit(patch(Number(e.target.value)), true));
      $(id).addEventListener('change', (e) => edit(patch(Number(e.target.value)), false));
    };
    slider('step', (v) => ({ step: v }));
    slider('interactive-scale', (v) => ({ interactive: { ...(this.render.interactive || {}), scale: v } }));
    $('shading').addEventListener('change', (e) => edit({ shading: e.target.checked }));
    $('jitter').addEventListener('change', (e) => edit({ jitter: e.target.checked }));
    $('skip-empty').addEventListener('change', (e) => edit({ skip_empty: e.target.checked }));
  }
}

export class CameraControls {
  /** @param {{onProjection: (p: string) => void, onReset: () => void, onCopyLink: () => void}} handlers */
  constructor({ onProjection, onReset, onCopyLink }) {
    for (const r of document.querySelectorAll('input[name="projection"]')) {
      r.addEventListener('change', () => { if (r.checked) onProjection(r.value); });
    }
    $('reset-view').addEventListener('click', onReset);
    $('copy-link').addEventListener('click', onCopyLink);
  }

  show(camera) {
    for (const r of document.querySelectorAll('input[name="projection"]')) r.checked = r.value === camera.projection;
  }
}
