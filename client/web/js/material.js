// The material of Blinn–Phong shading (render.material: ambient, diffuse, specular, shininess),
// under the lights. The values shown are the scene's as the server normalised them; the sliders
// are off while shading is (the material only acts on shaded samples).

const el = (tag, props = {}, ...children) => {
  const node = Object.assign(document.createElement(tag), props);
  node.append(...children.filter(Boolean));
  return node;
};

//: The sliders: render.material's fields, their ranges (the schema's: [0, 1], shininess (0, 4096]
//: of which 1–128 is what people use) and how they are labelled.
const FIELDS = [
  { key: 'ambient', label: 'Ambient', min: 0, max: 1, step: 0.01 },
  { key: 'diffuse', label: 'Diffuse', min: 0, max: 1, step: 0.01 },
  { key: 'specular', label: 'Specular', min: 0, max: 1, step: 0.01 },
  { key: 'shininess', label: 'Shininess', min: 1, max: 128, step: 1 },
];

export class MaterialPanel {
  /** @param {{box: HTMLElement, onChange: (patch: {material: object}, opts: {interacting: boolean}) => void}} deps */
  constructor({ box, onChange }) {
    this.onChange = onChange;
    this.material = null;
    this.inputs = new Map();
    const rows = FIELDS.map((f) => {
      const id = `material-${f.key}`;
      const input = el('input', { type: 'range', id, min: f.min, max: f.max, step: f.step });
      const out = el('output', { htmlFor: id });
      const send = (interacting) => {
        if (!this.material) return;
        this.material = { ...this.material, [f.key]: Number(input.value) };
        out.value = fmt(Number(input.value));
        this.onChange({ material: { [f.key]: Number(input.value) } }, { interacting });
      };
      input.addEventListener('input', () => send(true));
      input.addEventListener('change', () => send(false));
      this.inputs.set(f.key, { input, out });
      return el('div', { className: 'row slider' }, el('label', { htmlFor: id, textContent: f.label }), input, out);
    });
    this.hint = el('p', { className: 'readout', id: 'material-hint' });
    box.append(el('h3', { textContent: 'Material' }), ...rows, this.hint);
  }

  /** Show the scene's render options (does not call onChange). */
  show(render) {
    if (!render || !render.material) return;
    this.material = { ...render.material };
    for (const [key, { input, out }] of this.inputs) {
      const v = Number(this.material[key]);
      if (!Number.isFinite(v)) continue;
      if (v > Number(input.max)) input.max = String(v); // a value the server holds stays reachable
      input.value = String(v);
      out.value = fmt(v);
    }
    const shaded = Boolean(render.shading);
    for (const { input } of this.inputs.values()) input.disabled = !shaded;
    this.hint.textContent = shaded ? '' : 'Turn shading on (Rendering) for the material to act.';
  }
}

const fmt = (v) => (Math.abs(v) >= 10 ? v.toFixed(0) : v.toFixed(2));
