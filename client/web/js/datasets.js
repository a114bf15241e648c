// The dataset picker (files and synthetic kinds from volume.list; the preset picker is presets.js).

import { fmtBytes } from './stats.js';

const $ = (id) => document.getElementById(id);

/** 'file:PATH' or 'synthetic:KIND' for a dataset {path} or {synthetic: {kind}}. */
export function datasetKey(ds) {
  if (!ds) return '';
  if (ds.path) return `file:${ds.path}`;
  if (ds.synthetic) return `synthetic:${ds.synthetic.kind}`;
  if (ds.upload) return `upload:${ds.upload.name}`;
  return '';
}

export function datasetFromKey(key) {
  if (key.startsWith('file:')) return { path: key.slice(5) };
  if (key.startsWith('synthetic:')) return { synthetic: { kind: key.slice(10) } };
  return null;
}

/** The name a person knows a dataset by. */
export const datasetName = (ds) => datasetKey(ds).replace(/^\w+:/, '');

export class DatasetPicker {
  /** @param {{onPick: (ds: object) => void}} handlers */
  constructor({ onPick }) {
    this.sel = $('dataset');
    this.files = [];
    this.synthetic = [];
    this.sel.addEventListener('change', (e) => {
      const ds = datasetFromKey(e.target.value);
      if (ds) onPick(ds);
    });
  }

  /** volume.list's answer: {datasets: [{path, name, bytes}], synthetic: [{kind, description}]}. */
  fill(list, current) {
    this.files = list.datasets || [];
    this.synthetic = list.synthetic || [];
    const sel = this.sel;
    sel.replaceChildren();
    const group = (label, items) => {
      if (!items.length) return;
      const g = document.createElement('optgroup');
      g.label = label;
      g.append(...items);
      sel.append(g);
    };
    group('Files', this.files.map((d) => {
      const o = new Option(`${d.name || d.path}${d.bytes ? ` (${fmtBytes(d.bytes)})` : ''}`, `file:${d.path}`);
      o.title = d.path;
      return o;
    }));
    group('Synthetic', this.synthetic.map((s) => new Option(`${s.kind}${s.description ? ' — ' + s.description : ''}`, `synthetic:${s.kind}`)));
    sel.disabled = !sel.options.length;
    if (current) this.select(current);
  }

  /** The first file, else the first synthetic kind, else null. */
  first() {
    if (this.files.length) return { path: this.files[0].path };
    if (this.synthetic.length) return { synthetic: { kind: this.synthetic[0].kind } };
    return null;
  }

  select(ds) {
    const key = datasetKey(ds);
    for (const o of [...this.sel.options]) if (o.value.startsWith('upload:') && o.value !== key) o.remove();
    if (![...this.sel.options].some((o) => o.value === key)) {
      this.sel.add(new Option(ds.upload ? `${ds.upload.name} (uploaded, only on this page)` : datasetName(ds), key));
    }
    this.sel.value = key;
  }

  /** Size in bytes of a listed file (volume.list), or undefined. */
  bytesOf(ds) {
    const f = ds && ds.path ? this.files.find((d) => d.path === ds.path) : null;
    return f ? f.bytes : undefined;
  }

  set busy(on) { this.sel.disabled = on || !this.sel.options.length; }
}

/** The one-line description of the open volume in the top bar. */
export function showVolumeInfo(info) {
  const parts = [];
  if (info.name) parts.push(info.name);
  if (info.dims) parts.push(info.dims.join('×'));
  if (info.dtype) parts.push(info.dtype);
  if (info.spacing) parts.push(`spacing ${info.spacing.map((s) => +Number(s).toPrecision(3)).join(', ')}`);
  if (info.value_range) parts.push(`range [${info.value_range.map((v) => +Number(v).toPrecision(4)).join(', ')}]`);
  if (info.bytes) parts.push(fmtBytes(info.bytes));
  $('volume-info').textContent = parts.join(' · ');
}
