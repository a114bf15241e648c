// "Find transfer functions": TF-search jobs (proto/README.md, Jobs; thesis ch. 3, Fig. 3.5).
// The form submits jobs.submit for the open dataset (basis, algorithm and defaults from
// server.hello's capabilities.jobs); the job list is the server's (jobs.list), so it survives a
// page reload; the selected job is watched (jobs.subscribe → job.progress / job.finished) with a
// progress bar and ETA; its results come as a gallery grouped by similarity (the server's groups
// from thumbnail histograms), each card a thumbnail (jobs.thumbnail, PNG), the score and the
// basis parameters. Clicking a card applies its TF to the scene.

const STORE_KEY = 'volserve.job';     // the job the page last showed (per browser)
const el = (tag, props = {}, ...children) => {
  const e = Object.assign(document.createElement(tag), props);
  e.append(...children.filter((c) => c !== null && c !== undefined));
  return e;
};
const SYMBOLS = { mu: 'µ', sigma: 'σ' };
const paramName = (name) => name.split('/').map((p) => SYMBOLS[p] || p).join(' ');
const fmtEta = (s) => {
  if (s === null || s === undefined || !Number.isFinite(s)) return '';
  if (s < 90) return `≤ ${Math.ceil(s)} s`;
  return `≤ ${Math.ceil(s / 60)} min`;
};
// Offsets are small opacities per step (hazes across the volume): two significant digits, not 0.00.
const fmtParam = (v) => (v === 0 || Math.abs(v) >= 0.01 ? v.toFixed(2) : v.toPrecision(2));
const isDone = (state) => state === 'finished' || state === 'failed' || state === 'cancelled';

/** The dataset fields of jobs.submit for the page's dataset ({path} or {synthetic}); null for an upload. */
export function jobDataset(ds) {
  if (!ds) return null;
  if (ds.path) return { path: ds.path };
  if (ds.synthetic) return { synthetic: ds.synthetic };
  return null;
}

export class JobsPanel {
  /**
   * @param {{root: HTMLElement, rpc: () => object, dataset: () => object|null,
   *          apply: (tf: object, dataset: object) => Promise<void>|void,
   *          onError: (e: any, context: string) => void, onInfo: (text: string) => void}} opts
   */
  constructor({ root, rpc, dataset, apply, onError, onInfo }) {
    this.root = root;
    this.rpc = rpc;
    this.dataset = dataset;
    this.applyTf = apply;
    this.onError = onError;
    this.onInfo = onInfo;
    this.jobs = new Map();         // id -> job JSON
    this.selected = null;          // job id shown
    this.results = [];
    this.thumbs = new Map();       // `${id}:${rank}` -> object URL
    this.watching = new Set();
    this.caps = null;
    this._build();
  }

  _build() {
    this.basis = el('select', { id: 'job-basis' });
    this.algorithm = el('select', { id: 'job-algorithm' });
    this.budget = el('input', { id: 'job-budget', type: 'number', min: '1', step: '100', placeholder: 'full search',
      title: 'Evaluations at most (empty: the whole search of thesis Table 3.1)' });
    this.seed = el('input', { id: 'job-seed', type: 'number', min: '0', step: '1', value: '1',
      title: 'Same seed and budget: the same results' });
    this.submitButton = el('button', { id: 'job-submit', type: 'button', textContent: 'Find' });
    this.note = el('p', { className: 'readout', id: 'job-note' });
    this.list = el('select', { id: 'job-list', title: 'Jobs on this server (they survive reloads and restarts)' });
    this.cancelButton = el('button', { id: 'job-cancel', type: 'button', textContent: 'Cancel', hidden: true });
    this.bar = el('progress', { id: 'job-progress', max: 1, value: 0 });
    this.status = el('p', { className: 'readout', id: 'job-status', role: 'status' });
    this.gallery = el('div', { id: 'job-gallery', className: 'job-gallery', role: 'list',
      ariaLabel: 'Transfer functions found, grouped by similarity; click one to apply it' });
    const row = (label, input) => el('div', { className: 'row' }, el('label', { htmlFor: input.id, textContent: label }), input);
    this.root.append(
      row('Basis', this.basis), row('Algorithm', this.algorithm),
      el('div', { className: 'row size' }, el('label', { htmlFor: 'job-budget', textContent: 'Budget' }), this.budget,
        el('label', { htmlFor: 'job-seed', textContent: 'Seed' }), this.seed),
      el('div', { className: 'row buttons' }, this.submitButton), this.note,
      row('Job', this.list), el('div', { className: 'row job-run' }, this.bar, this.cancelButton), this.status,
      this.gallery);
    this.submitButton.addEventListener('click', () => this.submit().catch((e) => this.onError(e, 'Could not start the search')));
    this.cancelButton.addEventListener('click', () => this.cancel().catch((e) => this.onError(e, 'Could not cancel the search')));
    this.list.addEventListener('change', () => this.select(this.list.value).catch((e) => this.onError(e, 'Could not show the job')));
  }

  /** server.hello's capabilities: the basis kinds, algorithms and defaults jobs.submit takes. */
  setCapabilities(caps) {
    const jobs = caps && caps.raw ? caps.raw.jobs : null;
    this.caps = jobs || null;
    this.root.hidden = !jobs;
    if (!jobs) return;
    const fill = (sel, values, value) => {
      sel.replaceChildren(...values.map((v) => new Option(v.replace(/_/g, ' '), v)));
      if (value) sel.value = value;
    };
    fill(this.basis, jobs.basis || [], jobs.defaults && jobs.defaults.basis);
    fill(this.algorithm, jobs.algorithms || [], jobs.defaults && jobs.defaults.algorithm);
    if (jobs.workers === 0) this.note.textContent = 'This server queues searches but runs none (no job workers).';
  }

  /** A new connection: watch for job notifications, list the server's jobs, show the last one again. */
  async attach(rpc) {
    rpc.onNotification('job.progress', (p) => this._notified(p));
    rpc.onNotification('job.finished', (p) => this._notified(p, true));
    this.watching.clear();
    const res = await rpc.call('jobs.list', {});
    this.jobs = new Map((res.jobs || []).map((j) => [j.id, j]));
    let last = null;
    try { last = localStorage.getItem(STORE_KEY); } catch (e) { /* private mode */ }
    const pick = (last && this.jobs.has(last)) ? last : ([...this.jobs.keys()].pop() || null);
    this._fillList();
    if (pick) await this.select(pick);
  }

  datasetChanged() {
    const ds = jobDataset(this.dataset());
    this.submitButton.disabled = !ds || !this.caps;
    if (!ds && this.caps) this.note.textContent = 'Searches need a dataset of the server (uploads end with the connection).';
    else if (this.caps && this.caps.workers !== 0) this.note.textContent = '';
  }

  async submit() {
    const ds = jobDataset(this.dataset());
    if (!ds) throw new Error('open a dataset of the server first');
    const params = { kind: 'tf_search', ...ds, basis: this.basis.value, algorithm: this.algorithm.value };
    const seed = Number(this.seed.value);
    if (this.seed.value !== '' && Number.isInteger(seed) && seed >= 0) params.seed = seed;
    const budget = Number(this.budget.value);
    if (this.budget.value !== '' && Number.isInteger(budget) && budget > 0) params.budget = { evaluations: budget };
    const res = await this.rpc().call('jobs.submit', params);
    this.jobs.set(res.id, res.job);
    this._fillList();
    await this.select(res.id);
    this.onInfo(`Search ${res.id} queued.`);
  }

  async cancel() {
    if (!this.selected) return;
    const job = await this.rpc().call('jobs.cancel', { id: this.selected });
    this._update(job);
  }

  /** Show a job: watch it, its progress, and (partial or final) results. */
  async select(id) {
    if (!id) return;
    this.selected = id;
    try { localStorage.setItem(STORE_KEY, id); } catch (e) { /* private mode */ }
    this.list.value = id;
    this.results = [];
    this.gallery.replaceChildren();
    const rpc = this.rpc();
    if (!this.watching.has(id)) {
      const res = await rpc.call('jobs.subscribe', { id });
      this.watching.add(id);
      this._update(res.job);
    } else {
      this._update(await rpc.call('jobs.get', { id }));
    }
    await this._loadResults();
  }

  _notified(p, finished = false) {
    if (!p || !p.id) return;
    const job = { ...(this.jobs.get(p.id) || { id: p.id, params: {} }), state: p.state, progress: p.progress };
    if (p.error) job.error = p.error;
    this._update(job);
    if (p.id === this.selected && finished) this._loadResults().catch((e) => this.onError(e, 'Could not load the results'));
  }

  _update(job) {
    this.jobs.set(job.id, { ...(this.jobs.get(job.id) || {}), ...job });
    this._fillList();
    if (job.id !== this.selected) return;
    const p = job.progress || {};
    this.bar.value = Number(p.fraction) || 0;
    this.cancelButton.hidden = isDone(job.state);
    const best = p.best_score === null || p.best_score === undefined ? '–' : p.best_score.toFixed(3);
    const eta = job.state === 'running' ? fmtEta(p.eta_s) : '';
    let text = `${job.state} · ${p.evaluations || 0} evaluations · best ${best}`;
    if (eta) text += ` · ETA ${eta}`;
    if (job.error) text += ` · ${job.error}`;
    this.status.textContent = text;
    this.root.dataset.state = job.state;
  }

  _fillList() {
    const keep = this.selected;
    const label = (j) => {
      const data = j.params && (j.params.path || (j.params.synthetic && `synthetic:${j.params.synthetic.kind}`)) || '';
      const pct = j.progress ? ` ${Math.round(100 * (j.progress.fraction || 0))}%` : '';
      return `${data} · ${(j.params && j.params.basis || '').replace(/_/g, ' ')} · ${j.state}${j.state === 'running' ? pct : ''}`;
    };
    this.list.replaceChildren(...[...this.jobs.values()].reverse().map((j) => new Option(label(j), j.id)));
    this.list.disabled = !this.jobs.size;
    if (keep && this.jobs.has(keep)) this.list.value = keep;
  }

  async _loadResults() {
    const id = this.selected;
    if (!id) return;
    const res = await this.rpc().call('jobs.results', { id });
    if (id !== this.selected) return;
    this.results = res.results || [];
    await this._drawGallery(id, res.state);
  }

  /** Thesis Fig. 3.5: the results by similarity group, best group first; thumbnails once the job finished. */
  async _drawGallery(id, state) {
    const groups = new Map();
    for (const r of this.results) {
      const g = r.group === null || r.group === undefined ? -1 : r.group;
      if (!groups.has(g)) groups.set(g, []);
      groups.get(g).push(r);
    }
    const job = this.jobs.get(id) || {};
    const sections = [];
    for (const [g, rows] of groups) {
      const cards = rows.map((r) => this._card(id, r, job));
      const title = g < 0 ? (state === 'running' ? 'Best so far (groups come at the end)' : 'Results') : `Group ${g + 1}`;
      sections.push(el('section', { className: 'job-group', role: 'group', ariaLabel: title },
        el('h3', { textContent: title }), el('div', { className: 'job-cards' }, ...cards)));
    }
    if (!this.results.length) {
      sections.push(el('p', { className: 'readout', textContent: isDone(state) ? 'No results.' : 'No results yet.' }));
    }
    this.gallery.replaceChildren(...sections);
    if (isDone(state)) await this._loadThumbnails(id);
  }

  _card(id, r, job) {
    const img = el('img', { alt: `result ${r.rank}`, width: 72, height: 72 });
    img.dataset.rank = String(r.rank);
    const params = Object.entries(r.params || {}).map(([k, v]) => `${paramName(k)} ${fmtParam(Number(v))}`).join(' ');
    const card = el('button', { type: 'button', className: 'job-card', role: 'listitem',
      title: `Apply result ${r.rank}: ${params}` },
    img, el('span', { className: 'score', textContent: `#${r.rank} · ${Number(r.score).toFixed(3)}` }),
    el('span', { className: 'params', textContent: params }));
    card.dataset.rank = String(r.rank);
    card.addEventListener('click', () => {
      const ds = { ...(job.params && job.params.path ? { path: job.params.path } : {}),
        ...(job.params && job.params.synthetic ? { synthetic: job.params.synthetic } : {}) };
      for (const c of this.gallery.querySelectorAll('.job-card.applied')) c.classList.remove('applied');
      card.classList.add('applied');
      Promise.resolve(this.applyTf(r.tf, ds)).catch((e) => this.onError(e, 'Could not apply the transfer function'));
    });
    return card;
  }

  async _loadThumbnails(id) {
    const rpc = this.rpc();
    for (const img of this.gallery.querySelectorAll('img[data-rank]')) {
      const rank = Number(img.dataset.rank);
      const key = `${id}:${rank}`;
      if (!this.thumbs.has(key)) {
        try {
          const { frame } = await rpc.call('jobs.thumbnail', { id, rank }, { frame: true });
          if (!frame) continue;
          this.thumbs.set(key, URL.createObjectURL(new Blob([frame.payload], { type: 'image/png' })));
        } catch (e) {
          this.onError(e, `Could not load thumbnail ${rank}`);
          continue;
        }
      }
      if (id !== this.selected) return;
      img.src = this.thumbs.get(key);
    }
    this.gallery.dataset.thumbnails = 'loaded';
  }
}
