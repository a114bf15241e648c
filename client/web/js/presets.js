// The preset library: the server's presets (tf.presets) grouped CT / MR / Generic, of which the
// picker offers only those that fit the open volume (tf.presets {volume}: the server decides from
// volume.info.modality whether the values are Hounsfield units), a gallery of thumbnails the
// server renders of each fitting preset on this volume (tf.thumbnail, cached by the server), and
// TF files: load (tf.import: volserve, ParaView JSON, Slicer .vp) and save (tf.export).

import { RpcError } from './rpc.js';

const THUMB_SIZE = 96;
const THUMB_PARALLEL = 2; // thumbnails in flight: the still lane renders them one after another anyway
const el = (tag, props = {}, ...children) => {
  const node = Object.assign(document.createElement(tag), props);
  node.append(...children.filter(Boolean));
  return node;
};

/** What the server says of a preset for this volume; a preset listed without a volume fits. */
export const fitsVolume = (preset) => preset.fits !== false;

export class PresetPicker {
  /**
   * @param {{onPick: (name: string) => void, box: HTMLElement, thumbnail: (name: string, size: number) => Promise<object>,
   *          onLoadFile: (text: string, name: string) => Promise<void>, onSave: (format: string) => Promise<void>,
   *          onError: (e: Error, context: string) => void}} deps
   */
  constructor({ onPick, box, thumbnail, onLoadFile, onSave, onError }) {
    Object.assign(this, { onPick, box, thumbnail, onLoadFile, onSave, onError });
    this.sel = document.getElementById('preset');
    this.presets = []; // every preset of the library, with fits/why for the open volume
    this.modality = null;
    this.volumeKey = null;
    this.thumbs = new Map(); // preset name -> object URL, for this volume
    this.sel.addEventListener('change', (e) => { if (e.target.value) onPick(e.target.value); });
    this._build();
  }

  _build() {
    this.note = el('p', { id: 'preset-note', className: 'readout' });
    this.galleryButton = el('button', { type: 'button', id: 'preset-gallery-toggle', className: 'small',
      textContent: 'Thumbnails', title: 'Each fitting preset rendered by the server on this volume' });
    this.galleryButton.setAttribute('aria-expanded', 'false');
    this.fileInput = el('input', { type: 'file', id: 'tf-file', hidden: true, accept: '.json,.vp,.vstf.json,.txt' });
    this.loadButton = el('button', { type: 'button', id: 'tf-load', className: 'small', textContent: 'Load…',
      title: 'Load a TF file: volserve (.vstf.json), ParaView colour map/opacity (.json) or Slicer volume property (.vp)' });
    this.saveFormat = el('select', { id: 'tf-save-format', title: 'File format to save the TF in' },
      new Option('volserve', 'volserve'), new Option('ParaView', 'paraview'), new Option('Slicer', 'slicer'));
    this.saveButton = el('button', { type: 'button', id: 'tf-save', className: 'small', textContent: 'Save',
      title: 'Save the TF (and shading, material) as a file of the chosen format' });
    this.gallery = el('div', { id: 'preset-gallery', className: 'preset-gallery', hidden: true });
    this.gallery.setAttribute('role', 'listbox');
    this.gallery.setAttribute('aria-label', 'Presets that fit this volume');
    this.box.append(this.note,
      el('div', { className: 'row buttons preset-buttons' }, this.galleryButton, this.loadButton, this.saveButton,
        this.saveFormat, this.fileInput),
      this.gallery);
    this.galleryButton.addEventListener('click', () => this.toggleGallery());
    this.loadButton.addEventListener('click', () => this.fileInput.click());
    this.fileInput.addEventListener('change', async () => {
      const f = this.fileInput.files[0];
      this.fileInput.value = '';
      if (!f) return;
      try {
        await this.onLoadFile(await f.text(), f.name);
      } catch (e) {
        this.onError(e, `Could not load ${f.name}`);
      }
    });
    this.saveButton.addEventListener('click', async () => {
      this.saveButton.disabled = true;
      try {
        await this.onSave(this.saveFormat.value);
      } catch (e) {
        this.onError(e, 'Could not save the TF');
      } finally {
        this.saveButton.disabled = false;
      }
    });
  }

  /** tf.presets' answer: [{name, description, group, modality, tf, render, fits?, why?}]. */
  fill(presets, current = '', { modality = null, volumeKey = null } = {}) {
    this.presets = presets;
    this.modality = modality;
    if (volumeKey !== this.volumeKey) {
      for (const url of this.thumbs.values()) URL.revokeObjectURL(url);
      this.thumbs.clear();
      this.volumeKey = volumeKey;
    }
    const groups = new Map();
    for (const p of presets.filter(fitsVolume)) {
      const g = p.group || 'Presets';
      if (!groups.has(g)) groups.set(g, []);
      groups.get(g).push(p);
    }
    this.sel.replaceChildren(new Option('(custom)', ''), ...[...groups].map(([g, items]) => {
      const og = el('optgroup', { label: g });
      og.append(...items.map((p) => Object.assign(new Option(p.name, p.name), { title: p.description || '' })));
      return og;
    }));
    const hidden = presets.filter((p) => !fitsVolume(p));
    if (hidden.length && modality) {
      this.note.textContent = `${hidden.length} presets hidden: ${hidden[0].why}.`;
      this.note.title = (modality.evidence || []).join('; ');
    } else if (modality && modality.hounsfield) {
      this.note.textContent = 'CT in Hounsfield units: the CT presets apply.';
      this.note.title = (modality.evidence || []).join('; ');
    } else {
      this.note.textContent = '';
      this.note.title = '';
    }
    this.show(current);
    if (!this.gallery.hidden) this._fillGallery();
  }

  /** Select `name` in the picker; a preset not offered here (a link's) is added so it shows. */
  show(name) {
    if (name && ![...this.sel.options].some((o) => o.value === name)) this.sel.add(new Option(name, name));
    this.sel.value = name || '';
    for (const b of this.gallery.querySelectorAll('button')) b.setAttribute('aria-selected', String(b.dataset.preset === name));
  }

  byName(name) { return this.presets.find((p) => p.name === name) || null; }

  /** Whether a preset may be kept for the open volume (the server's fits). */
  fits(name) { const p = this.byName(name); return Boolean(p && fitsVolume(p)); }

  /**
   * The preset a new volume starts from: for CT in Hounsfield units the first CT preset, otherwise
   * none (the server's first TF from the histogram, tf/auto.py).
   */
  fitting(info) {
    const hu = info && info.modality && info.modality.hounsfield;
    if (!hu) return null;
    return this.presets.find((p) => p.group === 'CT' && fitsVolume(p)) || null;
  }

  // -- the gallery ----------------------------------------------------------------------
  toggleGallery(open = this.gallery.hidden) {
    this.gallery.hidden = !open;
    this.galleryButton.setAttribute('aria-expanded', String(open));
    if (open) this._fillGallery();
  }

  async _fillGallery() {
    const key = this.volumeKey;
    const items = this.presets.filter(fitsVolume);
    this.gallery.replaceChildren(...items.map((p) => {
      const img = el('img', { alt: '', width: THUMB_SIZE, height: THUMB_SIZE });
      if (this.thumbs.has(p.name)) img.src = this.thumbs.get(p.name);
      const b = el('button', { type: 'button', className: 'thumb', title: `${p.name}: ${p.description || ''}` },
        img, el('span', { textContent: p.name }));
      b.dataset.preset = p.name;
      b.setAttribute('role', 'option');
      b.setAttribute('aria-selected', String(this.sel.value === p.name));
      b.addEventListener('click', () => { this.show(p.name); this.onPick(p.name); });
      return b;
    }));
    const todo = items.filter((p) => !this.thumbs.has(p.name));
    const next = async () => {
      while (todo.length && key === this.volumeKey && !this.gallery.hidden) {
        const p = todo.shift();
        try {
          const res = await this.thumbnail(p.name, THUMB_SIZE);
          if (key !== this.volumeKey) return;
          const bytes = Uint8Array.from(atob(res.data), (c) => c.charCodeAt(0));
          const url = URL.createObjectURL(new Blob([bytes], { type: `image/${res.format}` }));
          this.thumbs.set(p.name, url);
          const img = this.gallery.querySelector(`button[data-preset="${CSS.escape(p.name)}"] img`);
          if (img) img.src = url;
        } catch (e) {
          if (!(e instanceof RpcError && e.code === -32001)) this.onError(e, `Could not render the thumbnail of ${p.name}`);
          return;
        }
      }
    };
    await Promise.all(Array.from({ length: THUMB_PARALLEL }, next));
    this.gallery.dataset.loaded = String(this.thumbs.size);
  }
}
