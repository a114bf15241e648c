// The "Axes" picker beside the dataset: where a file's voxel axes point in patient space, for
// files that carry no orientation (read as LPS) or a wrong one. The codes come from
// server.hello (capabilities.orientation.axes_codes); choosing one re-opens the file with
// volume.open {path, orientation}, and the choice travels in the dataset of the shared link.

const FROM_FILE = '';

export class AxesPicker {
  /** `onPick(codeOrNull)` re-opens the current file with those axes (null: as the file says). */
  constructor(select, onPick) {
    this.sel = select;
    this.onPick = onPick;
    this.sel.addEventListener('change', () => this.onPick(this.sel.value === FROM_FILE ? null : this.sel.value));
  }

  setCapabilities(caps) {
    const codes = ((caps.raw && caps.raw.orientation) || {}).axes_codes || [];
    const keep = this.sel.value;
    this.sel.replaceChildren(new Option('from file', FROM_FILE), ...codes.map((c) => new Option(c, c)));
    this.sel.value = codes.includes(keep) ? keep : FROM_FILE;
  }

  /** After an open: enabled for files only; the tooltip says what the file itself gave. */
  show(dataset, info) {
    const isFile = Boolean(dataset && dataset.path);
    this.sel.disabled = !isFile;
    this.sel.value = (isFile && dataset.orientation) || FROM_FILE;
    const o = (info && info.orientation) || {};
    this.sel.title = isFile
      ? `Voxel axes i, j, k in patient space (${o.axes || '?'}, ${o.source || 'unknown'}). `
        + 'Files without orientation open as LPS: pick their real axes here.'
      : 'Only files carry an orientation';
  }
}
