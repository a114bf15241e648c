// Upload a person's own volume: a file picker, a folder picker and drag-and-drop onto the view
// (files, several DICOM slices, or a whole folder), a small form for headerless raw files, and a
// progress bar with bytes and a cancel button while the bytes go up and while the server reads
// them. The formats offered are server.hello's capabilities.upload; the server parses the files
// with the readers of volume.open (proto/README.md, volume.upload {files}).

import { RpcError } from './rpc.js';
import { fmtBytes } from './stats.js';

const WINDOW_CHUNKS = 4; // chunks in the socket's send buffer at most: the bar shows bytes that left
const CANCELLED = -32008;

/** The name a volume gets from its file or folder: without the (double) extension. */
export function volumeName(name) {
  const base = String(name).split(/[\\/]/).filter(Boolean).pop() || 'upload';
  const m = base.match(/^(.+?)(\.nii\.gz|\.[A-Za-z0-9]{1,5})$/);
  return (m ? m[1] : base).slice(0, 128);
}

const lower = (s) => String(s).toLowerCase();
export function extensionOf(name) {
  const n = lower(name);
  if (n.endsWith('.nii.gz')) return '.nii.gz';
  const i = n.lastIndexOf('.');
  return i > 0 ? n.slice(i) : '';
}

/**
 * Guess a raw file's layout from a name like vol_64x64x32_uint16.raw (the form starts from it).
 * Returns {dims?, dtype?}.
 */
export function guessRaw(name) {
  const out = {};
  const d = String(name).match(/(\d+)[x×](\d+)[x×](\d+)/i);
  if (d) out.dims = [Number(d[1]), Number(d[2]), Number(d[3])];
  const words = { uint8: 'u1', u8: 'u1', ubyte: 'u1', uint16: 'u2', u16: 'u2', ushort: 'u2', int16: 'i2',
    i16: 'i2', short: 'i2', float32: 'f4', float: 'f4', f32: 'f4' };
  const t = lower(name).match(/(uint8|u8|ubyte|uint16|u16|ushort|int16|i16|short|float32|float|f32)/);
  if (t) out.dtype = words[t[1]];
  return out;
}

/** Every file in a dropped directory entry (top level only: a series is one folder). */
function readDirectory(entry) {
  return new Promise((resolve, reject) => {
    const reader = entry.createReader();
    const all = [];
    const next = () => reader.readEntries((batch) => {
      if (!batch.length) {
        Promise.all(all.filter((e) => e.isFile).map((e) => new Promise((res, rej) => e.file(res, rej))))
          .then(resolve, reject);
        return;
      }
      all.push(...batch);
      next();
    }, reject);
    next();
  });
}

export class UploadPanel {
  /**
   * @param {{slot: HTMLElement, stage: HTMLElement, rpc: () => object|null,
   *          onOpened: (opened: {id: string, info: object}, name: string) => Promise<void>,
   *          onError: (e: Error, context: string) => void, onInfo: (text: string) => void}} deps
   *   onOpened gets volume.commit's result: the uploaded volume, open on this connection.
   */
  constructor({ slot, stage, rpc, onOpened, onError, onInfo }) {
    Object.assign(this, { slot, stage, rpc, onOpened, onError, onInfo });
    this.caps = { extensions: [], folders: [], raw_dtypes: [], endian: [] };
    this.chunkBytes = 1 << 20;
    this.loadTimeoutMs = 120000;
    this.job = null; // {upload, name, phase, cancelled}
    this._build();
  }

  setCapabilities(caps) {
    const up = caps.raw.upload || {};
    this.caps = {
      extensions: Array.isArray(up.extensions) ? up.extensions : [],
      folders: Array.isArray(up.folders) ? up.folders : [],
      raw_dtypes: Array.isArray(up.raw_dtypes) ? up.raw_dtypes : [],
      endian: Array.isArray(up.endian) ? up.endian : [],
    };
    this.chunkBytes = caps.limit('upload_chunk_bytes', 1 << 20);
    this.maxFiles = caps.limit('max_upload_files');
    this.loadTimeoutMs = caps.limit('load_timeout_s', 60) * 1000 + 30000;
    this.fileInput.accept = [...this.caps.extensions, '.bin', '.img', '.vol'].join(',');
    this.button.disabled = !this.caps.extensions.length;
    this.dtype.replaceChildren(...this.caps.raw_dtypes.map((t) => new Option(t, t)));
    this.endian.replaceChildren(...this.caps.endian.map((t) => new Option(t, t)));
    this.folderButton.hidden = !this.caps.folders.length;
  }

  get busy() { return this.job !== null; }

  // -- DOM ------------------------------------------------------------------------------
  _build() {
    const el = (tag, props = {}, ...children) => {
      const node = Object.assign(document.createElement(tag), props);
      node.append(...children.filter(Boolean));
      return node;
    };

    this.fileInput = el('input', { type: 'file', multiple: true, hidden: true, id: 'upload-files' });
    this.folderInput = el('input', { type: 'file', hidden: true, id: 'upload-folder' });
    this.folderInput.webkitdirectory = true;
    this.button = el('button', { type: 'button', id: 'upload-button', textContent: 'Upload…', disabled: true,
      title: 'Open a volume of your own: a file, several DICOM slices or a folder (or drop them on the view)' });
    this.button.setAttribute('aria-haspopup', 'menu');
    this.filesButton = el('button', { type: 'button', id: 'upload-pick-files', textContent: 'Volume file or slices…' });
    this.folderButton = el('button', { type: 'button', id: 'upload-pick-folder', textContent: 'DICOM or image folder…' });
    this.menu = el('div', { id: 'upload-menu', className: 'upload-menu', hidden: true },
      this.filesButton, this.folderButton,
      el('p', { className: 'readout', textContent: 'or drop files or a folder on the view. Uploads stay private to this page.' }));
    this.menu.setAttribute('role', 'menu');
    this.slot.append(this.button, this.menu, this.fileInput, this.folderInput);

    this.drop = el('div', { id: 'drop-zone', className: 'drop-zone', hidden: true,
      textContent: 'Drop a volume file, DICOM slices or a folder to upload it' });
    this.bar = el('progress', { id: 'upload-bar', max: 1, value: 0 });
    this.label = el('span', { id: 'upload-label', className: 'label' });
    this.bytes = el('span', { id: 'upload-bytes', className: 'bytes' });
    this.cancelButton = el('button', { type: 'button', id: 'upload-cancel', textContent: 'Cancel' });
    this.progress = el('div', { id: 'upload-progress', className: 'upload-progress', hidden: true },
      el('div', { className: 'line' }, this.label, this.bytes), el('div', { className: 'line' }, this.bar, this.cancelButton));
    this.progress.setAttribute('role', 'status');
    this.stage.append(this.drop, this.progress);

    // The raw form: a file without a header needs its layout.
    const num = (id, value, min = 1) => el('input', { type: 'number', id, min, step: 'any', value, required: true });
    this.dims = [num('raw-x', 64, 2), num('raw-y', 64, 2), num('raw-z', 64, 2)];
    this.dims.forEach((d) => { d.step = 1; });
    this.spacing = [num('raw-sx', 1, 0), num('raw-sy', 1, 0), num('raw-sz', 1, 0)];
    this.dtype = el('select', { id: 'raw-dtype' });
    this.endian = el('select', { id: 'raw-endian' });
    this.offset = el('input', { type: 'number', id: 'raw-offset', min: 0, step: 1, value: 0 });
    this.rawInfo = el('p', { className: 'readout', id: 'raw-info' });
    const row = (text, ...inputs) => el('div', { className: 'row raw-row' }, el('span', { className: 'label', textContent: text }), ...inputs);
    this.rawOk = el('button', { type: 'submit', id: 'raw-ok', textContent: 'Upload' });
    this.rawCancel = el('button', { type: 'button', id: 'raw-cancel', textContent: 'Cancel' });
    this.rawForm = el('form', { method: 'dialog' },
      el('h3', { textContent: 'Raw voxels: describe the layout' }), this.rawInfo,
      row('Size x·y·z', ...this.dims), row('Type', this.dtype, this.endian), row('Header bytes', this.offset),
      row('Spacing', ...this.spacing), el('div', { className: 'row buttons' }, this.rawOk, this.rawCancel));
    this.dialog = el('dialog', { id: 'raw-form', className: 'raw-form' }, this.rawForm);
    document.body.append(this.dialog);
    this._bind();
  }

  _bind() {
    this.button.addEventListener('click', () => { this.menu.hidden = !this.menu.hidden; });
    document.addEventListener('pointerdown', (e) => {
      if (!this.menu.hidden && !this.menu.contains(e.target) && e.target !== this.button) this.menu.hidden = true;
    });
    this.filesButton.addEventListener('click', () => { this.menu.hidden = true; this.fileInput.click(); });
    this.folderButton.addEventListener('click', () => { this.menu.hidden = true; this.folderInput.click(); });
    this.fileInput.addEventListener('change', () => { this._chosen([...this.fileInput.files], null); this.fileInput.value = ''; });
    this.folderInput.addEventListener('change', () => {
      const files = [...this.folderInput.files];
      const folder = files.length && files[0].webkitRelativePath ? files[0].webkitRelativePath.split('/')[0] : null;
      this._chosen(files, folder);
      this.folderInput.value = '';
    });
    this.cancelButton.addEventListener('click', () => this.cancel());

    let depth = 0;
    const hasFiles = (e) => e.dataTransfer && [...e.dataTransfer.types].includes('Files');
    this.stage.addEventListener('dragenter', (e) => {
      if (!hasFiles(e) || this.busy) return;
      depth += 1;
      this.drop.hidden = false;
      e.preventDefault();
    });
    this.stage.addEventListener('dragover', (e) => { if (hasFiles(e) && !this.busy) { e.preventDefault(); e.dataTransfer.dropEffect = 'copy'; } });
    this.stage.addEventListener('dragleave', () => { depth = Math.max(0, depth - 1); if (!depth) this.drop.hidden = true; });
    this.stage.addEventListener('drop', (e) => {
      depth = 0;
      this.drop.hidden = true;
      if (!hasFiles(e) || this.busy) return;
      e.preventDefault();
      this._dropped(e.dataTransfer).catch((err) => this.onError(err, 'Could not read what was dropped'));
    });
  }

  async _dropped(dt) {
    const entries = [...dt.items].map((i) => (i.webkitGetAsEntry ? i.webkitGetAsEntry() : null)).filter(Boolean);
    const dir = entries.find((e) => e.isDirectory);
    if (dir) {
      this._chosen(await readDirectory(dir), dir.name);
      return;
    }
    this._chosen([...dt.files], null);
  }

  // -- choosing --------------------------------------------------------------------------
  /** Files chosen (a folder's when `folder` names it): upload them, asking for a raw layout when needed. */
  async _chosen(files, folder) {
    this.menu.hidden = true;
    files = files.filter((f) => !f.name.startsWith('.') && f.size > 0);
    if (!files.length) return;
    if (this.busy) { this.onInfo('An upload is already running; cancel it first.'); return; }
    if (files.length > this.maxFiles) {
      this.onError(new Error(`${files.length} files are more than the server takes in one upload (${this.maxFiles})`), 'Upload refused');
      return;
    }
    const name = volumeName(folder || files[0].name);
    const params = { name, files: files.map((f) => ({ name: f.name, bytes: f.size })) };
    if (files.length === 1 && !folder) {
      const ext = extensionOf(files[0].name);
      // A lone slice (.dcm, .png) goes up as it is: the server says in words what to do instead.
      const known = (this.caps.extensions.includes(ext) && ext !== '.raw') || ext === '.dcm' || ext === '.png';
      if (!known) {
        const layout = await this._askRaw(files[0]);
        if (!layout) return;
        Object.assign(params, layout);
      }
    }
    await this.upload(files, params);
  }

  /** The raw form for `file`: {raw: {dims, dtype, endian, offset}, spacing}, or null when cancelled. */
  _askRaw(file) {
    const guess = guessRaw(file.name);
    if (guess.dims) guess.dims.forEach((v, i) => { this.dims[i].value = String(v); });
    if (guess.dtype && this.caps.raw_dtypes.includes(guess.dtype)) this.dtype.value = guess.dtype;
    this.rawInfo.textContent = `${file.name}: ${fmtBytes(file.size)} (${file.size} bytes) without a header the server reads.`;
    const check = () => {
      const size = { u1: 1, u2: 2, i2: 2, f4: 4 }[this.dtype.value] || 1;
      const need = this.dims.reduce((p, d) => p * Math.max(0, Math.round(Number(d.value))), 1) * size + Number(this.offset.value || 0);
      const ok = need === file.size;
      this.rawOk.disabled = !ok;
      this.rawOk.title = ok ? '' : `size × type + header is ${need} bytes, the file has ${file.size}`;
    };
    for (const i of [...this.dims, this.dtype, this.offset]) i.oninput = check;
    check();
    return new Promise((resolve) => {
      const done = (value) => { this.dialog.close(); resolve(value); };
      this.rawCancel.onclick = () => done(null);
      this.dialog.oncancel = () => resolve(null);
      this.rawForm.onsubmit = (e) => {
        e.preventDefault();
        done({
          raw: { dims: this.dims.map((d) => Math.round(Number(d.value))), dtype: this.dtype.value,
            endian: this.endian.value || 'little', offset: Math.round(Number(this.offset.value || 0)) },
          spacing: this.spacing.map((s) => Number(s.value) || 1),
        });
      };
      this.dialog.showModal();
    });
  }

  // -- sending ---------------------------------------------------------------------------
  /** volume.upload {files}, the chunks (at most WINDOW_CHUNKS buffered), volume.commit; then onOpened. */
  async upload(files, params) {
    const rpc = this.rpc();
    if (!rpc) { this.onError(new Error('not connected to the server'), 'Upload failed'); return; }
    const job = { upload: null, name: params.name, phase: 'upload', cancelled: false, t0: performance.now() };
    this.job = job;
    const total = files.reduce((s, f) => s + f.size, 0);
    this._show(`Uploading ${params.name}`, 0, total);
    try {
      const up = await rpc.call('volume.upload', params);
      job.upload = up.upload;
      const chunk = Number(up.chunk_bytes) || this.chunkBytes;
      const blob = new Blob(files); // the files one after the other, as the server expects them
      let sent = 0;
      for (let offset = 0; offset < up.bytes; offset += chunk) {
        if (job.cancelled) break;
        while (rpc.bufferedAmount > WINDOW_CHUNKS * chunk && !job.cancelled) await new Promise((r) => setTimeout(r, 10));
        if (job.cancelled) break;
        const data = new Uint8Array(await blob.slice(offset, Math.min(offset + chunk, up.bytes)).arrayBuffer());
        rpc.sendBinary({ type: 'upload', upload: up.upload, offset }, data);
        sent = offset + data.length;
        this._show(`Uploading ${params.name}`, Math.max(0, sent - rpc.bufferedAmount), total);
      }
      // Every chunk left before the commit (or the cancel) does: the server handles them in order.
      while (rpc.bufferedAmount > 0 && rpc.connected) {
        this._show(job.cancelled ? `Cancelling ${params.name}` : `Uploading ${params.name}`, sent - rpc.bufferedAmount, total);
        await new Promise((r) => setTimeout(r, 20));
      }
      if (job.cancelled) {
        await rpc.call('volume.cancel', { upload: up.upload });
        this.onInfo(`Upload of ${params.name} cancelled.`);
        return;
      }
      job.phase = 'loading';
      this._show(`Reading ${params.name} on the server`, null, total);
      const timer = setInterval(() => this._show(`Reading ${params.name} on the server`, null, total), 500);
      let opened;
      try {
        opened = await rpc.call('volume.commit', { upload: up.upload }, { timeoutMs: this.loadTimeoutMs });
      } finally {
        clearInterval(timer);
      }
      this._hide();
      this.job = null;
      await this.onOpened(opened, params.name);
    } catch (e) {
      if (e instanceof RpcError && e.code === CANCELLED) this.onInfo(`Reading ${params.name} was cancelled.`);
      else this.onError(e, `Could not upload ${params.name}`);
    } finally {
      if (this.job === job) this.job = null;
      this._hide();
    }
  }

  /** Stop the running upload: the bytes stop going out, or the server stops reading them. */
  async cancel() {
    const job = this.job;
    if (!job || job.cancelled) return;
    job.cancelled = true;
    this.cancelButton.disabled = true;
    if (job.open) {
      try {
        await job.open();
      } catch (e) {
        this.onError(e, 'Could not cancel opening the volume');
      }
      return;
    }
    if (job.phase === 'loading' && job.upload) {
      try {
        await this.rpc().call('volume.cancel', { upload: job.upload });
      } catch (e) {
        if (!(e instanceof RpcError && e.code === -32001)) this.onError(e, 'Could not cancel the upload');
      }
    }
  }

  /**
   * Show a volume.open in flight with a cancel button, once it has taken longer than a moment;
   * returns the function that ends it.
   */
  trackLoad(name, bytes, cancel, afterMs = 600) {
    if (this.busy) return () => {};
    const job = { name, phase: 'loading', cancelled: false, t0: performance.now(), open: cancel };
    let timer = null;
    const show = () => this._show(`Reading ${name} on the server`, null, bytes);
    const start = setTimeout(() => {
      if (this.job) return;
      this.job = job;
      show();
      timer = setInterval(show, 500);
    }, afterMs);
    return () => {
      clearTimeout(start);
      clearInterval(timer);
      if (this.job === job) { this.job = null; this._hide(); }
    };
  }

  _show(text, done, total) {
    this.progress.hidden = false;
    this.cancelButton.disabled = Boolean(this.job && this.job.cancelled);
    this.label.textContent = text;
    if (done === null) {
      this.bar.removeAttribute('value'); // indeterminate: the reader does not say how far it is
      const s = this.job ? (performance.now() - this.job.t0) / 1000 : 0;
      this.bytes.textContent = `${Number.isFinite(total) ? `${fmtBytes(total)} · ` : ''}${s.toFixed(0)} s`;
    } else {
      this.bar.max = Math.max(1, total);
      this.bar.value = Math.min(done, total);
      this.bytes.textContent = `${fmtBytes(done)} of ${fmtBytes(total)}`;
    }
    this.progress.dataset.phase = this.job ? this.job.phase : '';
  }

  _hide() {
    this.progress.hidden = true;
    this.cancelButton.disabled = false;
    delete this.progress.dataset.phase;
  }
}
