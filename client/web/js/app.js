// Wiring of the viewer page: connection and scene life cycle, frame stream with
// flow control, controls, stats, screenshot, shareable URL state and errors.

import { RpcClient, RpcError, websocketUrl } from './rpc.js';
import { OrbitCamera } from './camera.js';
import { FrameViewer, decodeFrame } from './viewer.js';
import { TFEditor } from './tfeditor.js';
import { UpdateScheduler } from './updates.js';
import { encodeHashState, decodeHashState } from './urlstate.js';
import { Messages } from './messages.js';
import { FrameStats, fmtBytes } from './stats.js';
import { ClipPanel, defaultClip } from './clipping.js';

const CLIENT_NAME = 'volserve-web/1';
const DEFAULT_MAX_SIDE = 2048; // screenshot cap when the server names none
const STREAM_MAX_SIDE = 1024; // cap on the streamed frame size (device pixels): bandwidth and server time
const FRAME_QUALITY = 85;
const RECONNECT_MIN_MS = 500;
const RECONNECT_MAX_MS = 10000;
const ERROR_CODES_FOR_STALE_IDS = new Set([-32001]);
// The render options this page edits, at the protocol's defaults (proto/README.md). The server
// echoes a scene as it was given, so the page cannot learn these from scene.create.
const DEFAULT_RENDER = Object.freeze({
  renderer: 'raycast', compositing: 'extinction', step: 0.5, shading: false, jitter: true, skip_empty: true,
  interactive: Object.freeze({ scale: 0.5, step: 2.0 }),
});
const renderWithDefaults = (r) => ({
  ...JSON.parse(JSON.stringify(DEFAULT_RENDER)),
  ...(r || {}),
  interactive: { ...DEFAULT_RENDER.interactive, ...((r && r.interactive) || {}) },
});

const $ = (id) => document.getElementById(id);

class App {
  constructor() {
    this.messages = new Messages($('messages'));
    this.stats = new FrameStats($);
    this.camera = new OrbitCamera();
    this.rpc = null;
    this.hello = null;
    this.limits = {};
    this.datasets = [];
    this.synthetic = [];
    this.presets = [];
    this.dataset = null; // {path} or {synthetic: {...}}
    this.volumeId = null;
    this.info = null;
    this.sceneId = null;
    this.subscription = null;
    this.render = null; // the scene's render options as the server holds them
    this.tf = null;
    this.presetName = '';
    this.decoding = false;
    this.nextFrame = null;
    this.reconnectDelay = RECONNECT_MIN_MS;
    this.reconnectTimer = null;
    this.connecting = false;
    this.everConnected = false;
    this.sceneVersion = 0; // newest version scene.update answered with
    this.seqAtUpdate = -1; // last frame seq seen when that answer came
    this.reconnects = 0;
    this.generation = 0; // bumped when the scene is re-created: stale answers are ignored
    this.shotUrl = null;
    this.restore = this._readHash();

    this.viewer = new FrameViewer($('view'), {
      onGesture: (g) => this._gesture(g),
      onGestureEnd: () => this._pushCamera(false),
    });
    this.viewer.maxSide = STREAM_MAX_SIDE;
    this.tfEditor = new TFEditor({
      canvas: $('tf-canvas'), mode: $('tf-mode'), color: $('tf-color'), colormap: $('tf-colormap'),
      basisBox: $('tf-basis'), basisSliders: $('tf-basis-sliders'), pointBox: $('tf-points'),
      opacityScale: $('tf-opacity-scale'), readout: $('tf-readout'),
    }, (tf, opts) => this._tfEdited(tf, opts));
    this.clipPanel = new ClipPanel($('clipping'), {
      onChange: (part, opts) => this._clipEdited(part, opts),
      viewDirection: () => this.camera.basis().forward,
    });
    this.scheduler = new UpdateScheduler((patch) => this._sendUpdate(patch));
    this._bindControls();
    window.addEventListener('error', (e) => this.messages.show(`Page error: ${e.message}`));
    window.addEventListener('unhandledrejection', (e) => this._error(e.reason, 'Unexpected failure'));
    window.addEventListener('hashchange', () => this._hashChanged());
  }

  // -- connection -------------------------------------------------------------------
  async start() {
    this.viewer.fit();
    await this._connect();
  }

  _setConnection(state, text) {
    const el = $('connection');
    el.dataset.state = state;
    el.textContent = text;
    el.title = text; // the badge is cut short on narrow screens
  }

  _busy(text) {
    const el = $('busy');
    el.hidden = !text;
    if (text) el.textContent = text;
  }

  async _connect() {
    if (this.connecting) return;
    this.connecting = true;
    clearTimeout(this.reconnectTimer);
    this._setConnection('connecting', 'connecting…');
    const rpc = new RpcClient(websocketUrl());
    try {
      await rpc.connect();
    } catch (e) {
      this.connecting = false;
      this._scheduleReconnect(e.message);
      return;
    }
    if (this.everConnected) this.reconnects += 1;
    this.everConnected = true;
    this.rpc = rpc;
    rpc.onclose = (ev) => this._connectionLost(ev);
    rpc.onprotocolerror = (e) => this._error(e, 'Server sent a bad message');
    rpc.onNotification('frames.error', (p) => {
      if (p && String(p.subscription) !== String(this.subscription)) return;
      this._error(new RpcError(p && p.error ? p.error : { code: -32006, message: 'render failed' }), 'A frame could not be rendered');
    });
    try {
      this.hello = await rpc.call('server.hello', { client: CLIENT_NAME });
      const caps = this.hello.capabilities || {};
      this.limits = caps.limits || {};
      $('stat-gl').textContent = (caps.gl && caps.gl.renderer) || 'unknown';
      $('stat-gl').title = caps.gl ? `${caps.gl.vendor || ''} ${caps.gl.version || ''}`.trim() : '';
      this._applyCapabilities(caps);
      this._setConnection('open', `connected · ${this.hello.server || 'volserve'} · protocol ${this.hello.protocol}`);
      const [list, presets] = await Promise.all([rpc.call('volume.list', {}), rpc.call('tf.presets', {})]);
      this.datasets = list.datasets || [];
      this.synthetic = list.synthetic || [];
      this.presets = presets.presets || [];
      this._fillDatasetPicker();
      this._fillPresets();
      this.reconnectDelay = RECONNECT_MIN_MS;
      const target = this.dataset || (this.restore && this.restore.dataset) || this._defaultDataset();
      if (!target) {
        this._busy('');
        this.messages.show('The server has no datasets and no synthetic kinds to show.', 'warn');
        return;
      }
      await this._openDataset(target, { keepView: Boolean(this.dataset || this.restore) });
    } catch (e) {
      this._error(e, 'Could not start the viewer');
    } finally {
      this.connecting = false;
    }
  }

  _connectionLost(ev) {
    this.rpc = null;
    this.sceneId = null;
    this.subscription = null;
    this.volumeId = null;
    this.scheduler.reset();
    this.generation += 1;
    this._setConnection('closed', 'disconnected');
    this._scheduleReconnect(`connection lost (code ${ev.code}${ev.reason ? ': ' + ev.reason : ''})`);
  }

  _scheduleReconnect(reason) {
    const s = (this.reconnectDelay / 1000).toFixed(1);
    this._setConnection('closed', `disconnected — retrying in ${s} s`);
    this.messages.show(`Connection to the server lost: ${reason}. Reconnecting…`, 'error', { key: 'connection' });
    this._busy('Reconnecting…');
    clearTimeout(this.reconnectTimer);
    this.reconnectTimer = setTimeout(() => this._connect(), this.reconnectDelay);
    this.reconnectDelay = Math.min(RECONNECT_MAX_MS, this.reconnectDelay * 2);
  }

  _applyCapabilities(caps) {
    const fill = (sel, values, labels = {}) => {
      if (!Array.isArray(values) || !values.length) return;
      const cur = sel.value;
      sel.replaceChildren(...values.map((v) => new Option(labels[v] || v, v)));
      if (values.includes(cur)) sel.value = cur;
    };
    const names = typeof caps.renderers === 'object' && !Array.isArray(caps.renderers) ? Object.keys(caps.renderers || {}) : caps.renderers;
    fill($('renderer'), names);
    const compLabels = Object.fromEntries([...$('compositing').options].map((o) => [o.value, o.text]));
    fill($('compositing'), caps.compositing, compLabels);
    if (Array.isArray(caps.colormaps)) this.tfEditor.setColormaps(caps.colormaps);
    const maxSide = this._maxImageSide();
    for (const id of ['shot-width', 'shot-height']) $(id).max = String(maxSide);
    this.viewer.maxSide = Math.min(STREAM_MAX_SIDE, maxSide);
    const maxPixels = Number(this.limits.max_image_pixels);
    if (maxPixels > 0) this.viewer.maxPixels = maxPixels;
  }

  _maxImageSide() {
    const m = Number(this.limits.max_image_side);
    return Number.isFinite(m) && m > 0 ? m : DEFAULT_MAX_SIDE;
  }

  // -- datasets ---------------------------------------------------------------------
  _datasetKey(ds) {
    if (!ds) return '';
    if (ds.path) return `file:${ds.path}`;
    if (ds.synthetic) return `synthetic:${ds.synthetic.kind}`;
    return '';
  }

  _datasetFromKey(key) {
    if (key.startsWith('file:')) return { path: key.slice(5) };
    if (key.startsWith('synthetic:')) return { synthetic: { kind: key.slice(10) } };
    return null;
  }

  _defaultDataset() {
    if (this.datasets.length) return { path: this.datasets[0].path };
    if (this.synthetic.length) return { synthetic: { kind: this.synthetic[0].kind } };
    return null;
  }

  _fillDatasetPicker() {
    const sel = $('dataset');
    sel.replaceChildren();
    if (this.datasets.length) {
      const g = document.createElement('optgroup');
      g.label = 'Files';
      for (const d of this.datasets) {
        const o = new Option(`${d.name || d.path}${d.bytes ? ` (${fmtBytes(d.bytes)})` : ''}`, `file:${d.path}`);
        o.title = d.path;
        g.append(o);
      }
      sel.append(g);
    }
    if (this.synthetic.length) {
      const g = document.createElement('optgroup');
      g.label = 'Synthetic';
      for (const s of this.synthetic) {
        const o = new Option(`${s.kind}${s.description ? ' — ' + s.description : ''}`, `synthetic:${s.kind}`);
        g.append(o);
      }
      sel.append(g);
    }
    sel.disabled = !sel.options.length;
    if (this.dataset) this._selectDatasetOption(this.dataset);
  }

  _selectDatasetOption(ds) {
    const sel = $('dataset');
    const key = this._datasetKey(ds);
    if (![...sel.options].some((o) => o.value === key)) sel.add(new Option(key.replace(/^\w+:/, ''), key));
    sel.value = key;
  }

  _fillPresets() {
    const sel = $('preset');
    sel.replaceChildren(new Option('(custom)', ''), ...this.presets.map((p) => {
      const o = new Option(p.name, p.name);
      if (p.description) o.title = p.description;
      return o;
    }));
    sel.value = this.presetName;
  }

  /** Open a dataset and (re)create the scene and the frame subscription for it. */
  async _openDataset(ds, { keepView = false } = {}) {
    const rpc = this.rpc;
    if (!rpc) return;
    const gen = ++this.generation;
    this.scheduler.reset();
    this._busy(`Opening ${this._datasetKey(ds).replace(/^\w+:/, '')}…`);
    $('dataset').disabled = true;
    await this._teardownScene(rpc);
    try {
      let opened;
      try {
        opened = await rpc.call('volume.open', ds.path ? { path: ds.path } : { synthetic: ds.synthetic }, { timeoutMs: 120000 });
      } catch (e) {
        const fallback = this._defaultDataset();
        if (!this.restore || !(e instanceof RpcError) || !fallback || this._datasetKey(fallback) === this._datasetKey(ds)) throw e;
        // The linked dataset is gone or unreadable here: say so, and show something that works.
        this._error(e, `The dataset in this link (${this._datasetKey(ds).replace(/^\w+:/, '')}) could not be opened`);
        this.restore = null;
        if (gen === this.generation) this._openDataset(fallback, { keepView: false });
        return;
      }
      if (gen !== this.generation) return;
      this.dataset = ds;
      this.volumeId = opened.id;
      let info = opened.info || {};
      try {
        const full = await rpc.call('volume.info', { id: opened.id });
        info = full.info || full;
      } catch (e) {
        this._error(e, 'Could not read the volume information');
      }
      if (gen !== this.generation) return;
      this.info = info;
      this._showInfo(info);
      this.tfEditor.setHistogram(info.histogram, info.value_range);
      this.clipPanel.setVolume(info);
      this._selectDatasetOption(ds);

      const restore = this.restore;
      this.restore = null;
      const params = { volume: opened.id };
      if (keepView && restore && restore.camera) this.camera = OrbitCamera.fromJSON(restore.camera);
      else if (!keepView || !this.sceneCameraValid) this._frameCamera();
      params.camera = this.camera.toJSON();
      let tf = keepView ? (restore && restore.tf) || this.tf : null;
      let render = keepView ? (restore && restore.render) || this.render : null;
      // The clip plane's axis, flip and offset: from the link, kept over a reconnect, reset for a new dataset.
      if (keepView && restore && restore.clip) this.clipPanel.setClip(restore.clip);
      else if (!keepView) this.clipPanel.setClip(defaultClip());
      if (restore && restore.preset) this.presetName = restore.preset;
      if (!tf) {
        // Keep the chosen preset across datasets only where it suits the new one; a preset made
        // for this kind of data (e.g. Hounsfield units) comes next.
        const kept = this._presetByName(this.presetName);
        const preset = (kept && (keepView || presetFits(kept, info)) ? kept : null) || this._fittingPreset(info);
        if (preset) {
          this.presetName = preset.name;
          tf = { preset: preset.name };
          // A restored or kept render state wins over the preset's suggestion.
          if (!render) render = { ...(preset.render || {}) };
        } else {
          // Otherwise the server picks a first TF from the histogram (server tf/auto.py) and
          // returns it, normalised, in the created scene, which the editor then adopts.
          this.presetName = '';
          if (!render) render = { shading: true };
        }
      }
      if (tf) params.tf = tf;
      if (render && Object.keys(render).length) params.render = render;
      let created;
      try {
        created = await rpc.call('scene.create', params);
      } catch (e) {
        if (!(restore && e instanceof RpcError && e.code === -32602)) throw e;
        // A shared link from another server version (or edited by hand): say so and show the default view.
        this._error(e, 'The view in this link could not be restored; showing the default view');
        this.presetName = '';
        this.tf = null;
        this.render = null;
        if (gen === this.generation) this._openDataset(ds, { keepView: false });
        return;
      }
      if (gen !== this.generation) return;
      this.sceneId = created.id;
      this.sceneVersion = 0;
      this.seqAtUpdate = -1;
      this._adoptScene(created.scene, tf);
      this.sceneCameraValid = true;
      await this._subscribe(rpc, gen);
      this.messages.dismiss('connection');
      this._writeHashSoon();
    } catch (e) {
      if (gen === this.generation) {
        this._error(e, `Could not open ${this._datasetKey(ds).replace(/^\w+:/, '')}`);
        this._busy('');
      }
    } finally {
      if (gen === this.generation) $('dataset').disabled = false;
    }
  }

  async _teardownScene(rpc) {
    const { subscription, sceneId, volumeId } = this;
    this.subscription = null;
    this.sceneId = null;
    this.volumeId = null;
    this.decoding = false;
    this.nextFrame = null;
    // Best effort: the old ids may already be gone (server restart); that is not the person's problem.
    const quiet = (p) => p.catch((e) => { if (!(e instanceof RpcError && ERROR_CODES_FOR_STALE_IDS.has(e.code))) this._error(e, 'Cleaning up the previous scene failed'); });
    if (subscription !== null) { rpc.offSubscription(subscription); await quiet(rpc.call('frames.unsubscribe', { subscription })); }
    if (sceneId !== null) await quiet(rpc.call('scene.delete', { id: sceneId }));
    if (volumeId !== null) await quiet(rpc.call('volume.close', { id: volumeId }));
  }

  _frameCamera() {
    const info = this.info || {};
    const dims = info.dims || [2, 2, 2];
    const sp = info.spacing || [1, 1, 1];
    const extent = dims.map((n, i) => (n - 1) * (sp[i] || 1));
    const projection = this.camera.projection;
    this.camera = new OrbitCamera();
    this.camera.fov = 30;
    this.camera.frame(extent);
    this.camera.setProjection(projection);
  }

  _presetByName(name) { return this.presets.find((p) => p.name === name) || null; }

  /** A preset with a fixed domain (e.g. Hounsfield units) that this volume's values span, if any. */
  _fittingPreset(info) {
    return this.presets.find((p) => p.tf && p.tf.domain && presetFits(p, info)) || null;
  }

  /** Take the scene as the server holds it: the render options and the resolved TF. */
  _adoptScene(scene, sentTf) {
    if (!scene) return;
    this.render = renderWithDefaults(scene.render); // what the server holds: given parts over defaults
    if (scene.camera) this.camera = OrbitCamera.fromJSON(scene.camera);
    const tf = scene.tf && (scene.tf.points || scene.tf.basis) ? scene.tf : null;
    if (tf) this.tf = tf;
    else if (sentTf && (sentTf.points || sentTf.basis)) this.tf = sentTf;
    else if (sentTf && sentTf.preset) this.tf = this._presetByName(sentTf.preset)?.tf || this.tf;
    if (this.tf) this.tfEditor.setTF(this.tf);
    this._syncRenderControls();
    this._syncCameraControls();
    $('preset').value = this.presetName;
  }

  _showInfo(info) {
    const parts = [];
    if (info.name) parts.push(info.name);
    if (info.dims) parts.push(info.dims.join('×'));
    if (info.dtype) parts.push(info.dtype);
    if (info.spacing) parts.push(`spacing ${info.spacing.map((s) => +Number(s).toPrecision(3)).join(', ')}`);
    if (info.value_range) parts.push(`range [${info.value_range.map((v) => +Number(v).toPrecision(4)).join(', ')}]`);
    if (info.bytes) parts.push(fmtBytes(info.bytes));
    $('volume-info').textContent = parts.join(' · ');
  }

  // -- frames -----------------------------------------------------------------------
  async _subscribe(rpc, gen) {
    this.viewer.fit();
    const { width, height } = this.viewer.size;
    this._defaultShotSize();
    const res = await rpc.call('frames.subscribe', { scene: this.sceneId, width, height, format: 'jpeg', quality: FRAME_QUALITY });
    if (gen !== this.generation) {
      rpc.call('frames.unsubscribe', { subscription: res.subscription }).catch(() => {});
      return;
    }
    this.subscription = res.subscription;
    this.stats.newStream();
    rpc.onSubscription(res.subscription, (h, p) => this._onFrame(h, p));
  }

  async _resubscribe() {
    const rpc = this.rpc;
    if (!rpc || this.sceneId === null || this.subscription === null) return;
    const gen = this.generation;
    const old = this.subscription;
    this.subscription = null;
    rpc.offSubscription(old);
    this.nextFrame = null;
    try {
      await rpc.call('frames.unsubscribe', { subscription: old });
      if (gen !== this.generation) return;
      await this._subscribe(rpc, gen);
    } catch (e) {
      this._error(e, 'Could not resize the frame stream');
    }
  }

  _onFrame(header, payload) {
    if (String(header.subscription) !== String(this.subscription)) return;
    this.stats.arrived(header);
    if (this.decoding) {
      // Latest wins: the frame waiting to be drawn is replaced, but acknowledged so the server keeps sending.
      if (this.nextFrame) { this._ack(this.nextFrame.header); this.stats.skipped(); }
      this.nextFrame = { header, payload };
      return;
    }
    this._drawFrame(header, payload);
  }

  async _drawFrame(header, payload) {
    this.decoding = true;
    const sub0 = this.subscription;
    try {
      const image = await decodeFrame(header, payload);
      if (this.subscription === sub0) {
        this.viewer.draw(image);
        this._frameDrawn(header, payload);
      }
      if (image.close) image.close();
    } catch (e) {
      this._error(e, `Could not show frame ${header.seq}`);
    } finally {
      this._ack(header);
      this.decoding = false;
      const next = this.nextFrame;
      this.nextFrame = null;
      if (next && String(next.header.subscription) === String(this.subscription)) this._drawFrame(next.header, next.payload);
    }
  }

  _ack(header) {
    const rpc = this.rpc;
    if (!rpc) return;
    rpc.call('frames.ack', { subscription: header.subscription, seq: header.seq }).catch((e) => {
      // Acks for a stream we just replaced may name a subscription that is gone.
      if (String(header.subscription) === String(this.subscription)) this._error(e, 'Frame acknowledgement failed');
    });
  }

  _frameDrawn(header, payload) {
    this.stats.drawn(header, payload.byteLength);
    this._busy('');
    document.body.dataset.frames = String(this.stats.framesDrawn);
  }

  // -- scene updates ----------------------------------------------------------------
  _gesture(g) {
    if (this.sceneId === null) return;
    const { height } = this.viewer.size;
    if (g.kind === 'orbit') this.camera.orbit(g.dx, g.dy);
    else if (g.kind === 'pan') this.camera.pan(g.dx, g.dy, height);
    else if (g.kind === 'zoom') this.camera.zoom(g.factor);
    this._pushCamera(true);
  }

  _pushCamera(interacting) {
    if (this.sceneId === null) return;
    this.scheduler.push({ camera: this.camera.toJSON(), interacting });
    if (!interacting) this._writeHashSoon();
  }

  _tfEdited(tf, { interacting = false } = {}) {
    this.tf = tf;
    if (this.presetName) { this.presetName = ''; $('preset').value = ''; }
    if (this.sceneId === null) return;
    // While a point or slider is dragged, interactive frames keep up; the release asks for a still.
    this.scheduler.push({ tf, interacting });
    if (!interacting) this._writeHashSoon();
  }

  /** A crop or clip plane edit: `part` is {crop} or {clip_planes}, sent as a partial render update. */
  _clipEdited(part, { interacting = false } = {}) {
    if (!this.render) return;
    Object.assign(this.render, part);
    if (this.sceneId === null) return;
    this.scheduler.push({ render: JSON.parse(JSON.stringify(part)), interacting });
    if (!interacting) this._writeHashSoon();
  }

  _pushRender() {
    if (this.sceneId === null || !this.render) return;
    this.scheduler.push({ render: JSON.parse(JSON.stringify(this.render)) });
    this._writeHashSoon();
  }

  async _sendUpdate(patch) {
    const rpc = this.rpc;
    if (!rpc || this.sceneId === null) return;
    const gen = this.generation;
    const probe = this.stats.probe();
    try {
      const res = await rpc.call('scene.update', { id: this.sceneId, ...patch });
      if (res && Number.isInteger(res.version)) {
        probe.version = res.version;
        this.sceneVersion = Math.max(this.sceneVersion, res.version);
      }
      this.seqAtUpdate = this.stats.lastSeq;
      return res;
    } catch (e) {
      if (gen === this.generation) this._error(e, 'Scene update refused');
      throw e;
    }
  }

  async _applyPreset(name) {
    const preset = this._presetByName(name);
    if (!preset || this.sceneId === null) return;
    this.presetName = name;
    const rpc = this.rpc;
    const gen = this.generation;
    const render = renderWithDefaults({ ...(this.render || {}), ...(preset.render || {}) });
    this.render = render;
    this._syncRenderControls();
    // Let the server resolve the preset against this volume, then show what it made of it.
    this.scheduler.push({ tf: { preset: name }, render: JSON.parse(JSON.stringify(render)) });
    await this._waitForScheduler();
    if (gen !== this.generation || !rpc) return;
    try {
      const got = await rpc.call('scene.get', { id: this.sceneId });
      if (gen !== this.generation) return;
      this._adoptScene(got.scene, preset.tf);
    } catch (e) {
      this._error(e, 'Could not read back the scene');
    }
    this._writeHashSoon();
  }

  /**
   * True when every edit was answered and the frame on screen shows the newest scene state
   * (by the frame's scene version when the server sends one) at full quality.
   */
  get inSync() {
    const h = this.stats.last;
    if (!h || !this.scheduler.idle || this.decoding || this.nextFrame || h.quality !== 'still') return false;
    if (String(h.subscription) !== String(this.subscription)) return false;
    if (Number.isInteger(h.version)) return h.version >= this.sceneVersion;
    return h.seq > this.seqAtUpdate;
  }

  _waitForScheduler() {
    return new Promise((resolve) => {
      const check = () => (this.scheduler.idle ? resolve() : setTimeout(check, 20));
      check();
    });
  }

  // -- controls ---------------------------------------------------------------------
  _bindControls() {
    $('dataset').addEventListener('change', (e) => {
      const ds = this._datasetFromKey(e.target.value);
      if (ds) this._openDataset(ds, { keepView: false });
    });
    $('preset').addEventListener('change', (e) => { if (e.target.value) this._applyPreset(e.target.value); });
    for (const r of document.querySelectorAll('input[name="projection"]')) {
      r.addEventListener('change', () => {
        if (!r.checked) return;
        this.camera.setProjection(r.value);
        this._pushCamera(false);
      });
    }
    $('reset-view').addEventListener('click', () => { this._frameCamera(); this._pushCamera(false); });
    $('copy-link').addEventListener('click', async () => {
      this._writeHash();
      try {
        await navigator.clipboard.writeText(location.href);
        this.messages.show('Link to this view copied to the clipboard.', 'info');
      } catch (e) {
        this.messages.show(`Copy this link to share the view: ${location.href}`, 'info', { timeoutMs: 15000 });
      }
    });

    const renderInput = (id, apply, event = 'input') => $(id).addEventListener(event, (e) => {
      if (!this.render) return;
      apply(e.target);
      this._syncRenderControls();
      this._pushRender();
    });
    renderInput('renderer', (el) => { this.render.renderer = el.value; }, 'change');
    renderInput('compositing', (el) => { this.render.compositing = el.value; }, 'change');
    renderInput('step', (el) => { this.render.step = Number(el.value); });
    renderInput('interactive-scale', (el) => {
      this.render.interactive = { ...(this.render.interactive || {}), scale: Number(el.value) };
    });
    renderInput('shading', (el) => { this.render.shading = el.checked; }, 'change');
    renderInput('jitter', (el) => { this.render.jitter = el.checked; }, 'change');
    renderInput('skip-empty', (el) => { this.render.skip_empty = el.checked; }, 'change');
    $('tf-opacity-scale').addEventListener('input', (e) => { $('tf-opacity-scale-out').value = Number(e.target.value).toFixed(2); });

    $('screenshot').addEventListener('click', () => this._screenshot());
    new ResizeObserver(() => {
      clearTimeout(this.resizeTimer);
      this.resizeTimer = setTimeout(() => {
        if (this.viewer.fit()) {
          this._defaultShotSize();
          this._resubscribe();
        }
      }, 200);
    }).observe(document.querySelector('.stage'));
  }

  _syncRenderControls() {
    const r = this.render;
    if (!r) return;
    const setSel = (id, v) => {
      const sel = $(id);
      if (v === undefined) return;
      if (![...sel.options].some((o) => o.value === v)) sel.add(new Option(v, v));
      sel.value = v;
    };
    setSel('renderer', r.renderer);
    setSel('compositing', r.compositing);
    if (Number.isFinite(r.step)) { $('step').value = String(r.step); $('step-out').value = r.step.toFixed(2); }
    const sc = r.interactive && r.interactive.scale;
    if (Number.isFinite(sc)) { $('interactive-scale').value = String(sc); $('interactive-scale-out').value = sc.toFixed(2); }
    $('shading').checked = Boolean(r.shading);
    $('jitter').checked = Boolean(r.jitter);
    $('skip-empty').checked = Boolean(r.skip_empty);
    $('tf-opacity-scale-out').value = Number($('tf-opacity-scale').value).toFixed(2);
    this.clipPanel.setRender(r);
  }

  _syncCameraControls() {
    for (const r of document.querySelectorAll('input[name="projection"]')) r.checked = r.value === this.camera.projection;
  }

  _defaultShotSize() {
    const { width, height } = this.viewer.size;
    const max = this._maxImageSide();
    const maxPixels = Number(this.limits.max_image_pixels) || Infinity;
    const s = Math.min(1, max / Math.max(2 * width, 2 * height), Math.sqrt(maxPixels / (4 * width * height)));
    $('shot-width').value = String(Math.max(16, Math.floor(2 * width * s)));
    $('shot-height').value = String(Math.max(16, Math.floor(2 * height * s)));
  }

  async _screenshot() {
    const rpc = this.rpc;
    if (!rpc || this.sceneId === null) { this.messages.show('No scene to take a screenshot of yet.', 'warn'); return; }
    const max = this._maxImageSide();
    const w = Math.round(Number($('shot-width').value));
    const h = Math.round(Number($('shot-height').value));
    if (!(w >= 16 && h >= 16 && w <= max && h <= max)) {
      this.messages.show(`Screenshot size must be between 16 and ${max} pixels per side (got ${w}×${h}).`, 'error');
      return;
    }
    const maxPixels = Number(this.limits.max_image_pixels);
    if (maxPixels > 0 && w * h > maxPixels) {
      this.messages.show(`Screenshot of ${w}×${h} has more than the server's ${maxPixels} pixels; make it smaller.`, 'error');
      return;
    }
    const btn = $('screenshot');
    btn.disabled = true;
    btn.textContent = 'Rendering…';
    try {
      await this._waitForScheduler(); // the still should show the latest edits
      const { result, frame } = await rpc.call('render', { scene: this.sceneId, width: w, height: h, format: 'png' }, { frame: true, timeoutMs: 300000 });
      if (!frame) throw new Error('the server answered without sending the image');
      const blob = new Blob([frame.payload], { type: 'image/png' });
      if (this.shotUrl) URL.revokeObjectURL(this.shotUrl);
      this.shotUrl = URL.createObjectURL(blob);
      const name = `volserve-${(this._datasetKey(this.dataset).replace(/^\w+:/, '') || 'view').replace(/[^\w.-]+/g, '_')}-${w}x${h}.png`;
      const a = $('shot-link');
      a.href = this.shotUrl;
      a.download = name;
      a.hidden = false;
      a.textContent = `download again (${fmtBytes(blob.size)})`;
      a.click();
      this.messages.show(`Screenshot ${w}×${h} rendered in ${Number(result.render_ms || 0).toFixed(0)} ms.`, 'info');
    } catch (e) {
      this._error(e, 'Screenshot failed');
    } finally {
      btn.disabled = false;
      btn.textContent = 'Save PNG';
    }
  }

  // -- URL state --------------------------------------------------------------------
  _viewState() {
    return {
      v: 1,
      dataset: this.dataset,
      camera: this.camera.toJSON(),
      tf: this.presetName ? undefined : this.tf,
      preset: this.presetName || undefined,
      render: this.render || undefined,
      clip: this.clipPanel.clip, // the plane's axis, flip and offset, also while it is off
    };
  }

  _writeHash() {
    if (!this.dataset) return;
    const hash = '#' + encodeHashState(this._viewState());
    this.lastHash = hash;
    if (location.hash !== hash) history.replaceState(null, '', hash);
  }

  _writeHashSoon() {
    clearTimeout(this.hashTimer);
    this.hashTimer = setTimeout(() => this._writeHash(), 300);
  }

  _readHash() {
    if (!location.hash || location.hash.length < 2) return null;
    try {
      return decodeHashState(location.hash);
    } catch (e) {
      this.messages.show(`The view in this link could not be read (${e.message}); showing the default view.`, 'warn');
      return null;
    }
  }

  _hashChanged() {
    if (location.hash === this.lastHash) return;
    const state = this._readHash();
    if (!state || !this.rpc) return;
    this.restore = state;
    this.presetName = state.preset || '';
    this.tf = null;
    this.render = null;
    this._openDataset(state.dataset || this.dataset, { keepView: true });
  }

  // -- errors -----------------------------------------------------------------------
  _error(e, context) {
    let text;
    if (e instanceof RpcError) {
      const extra = e.data && e.data.error_id ? ` [error id ${e.data.error_id}]` : '';
      text = `${context}: ${e.message}${e.code !== undefined ? ` (code ${e.code})` : ''}${extra}`;
    } else {
      text = `${context}: ${e && e.message ? e.message : String(e)}`;
    }
    console.error(text, e);
    this.messages.show(text, 'error');
  }
}

/** A preset suits a volume when it follows the value range, or the data spans most of its fixed domain. */
function presetFits(preset, info) {
  const d = preset.tf && preset.tf.domain;
  if (!d) return true;
  const [lo, hi] = info.value_range || [0, 1];
  const overlap = Math.min(hi, d[1]) - Math.max(lo, d[0]);
  return overlap > 0.5 * (d[1] - d[0]) && overlap > 0.5 * (hi - lo);
}

const app = new App();
window.volserve = app; // for the browser test and for poking at it from the console
app.start();
