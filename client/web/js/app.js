// The viewer page, composed: the connection (connection.js) brings server.hello's
// capabilities (capabilities.js) to the controls; the scene session (session.js) opens the
// volume and creates the scene; the frame stream (frames.js) shows it; edits from the canvas,
// the TF editor, the lights, render and clipping panels go out through one update scheduler
// (updates.js), and the server's normalised answer comes back to the panels; the view lives
// in the URL (urlstate.js). This file holds no defaults and no option lists of its own.

import { RpcError } from './rpc.js';
import { Connection } from './connection.js';
import { Capabilities } from './capabilities.js';
import { SceneSession } from './session.js';
import { FrameStream } from './frames.js';
import { OrbitCamera } from './camera.js';
import { FrameViewer } from './viewer.js';
import { TFEditor } from './tfeditor.js';
import { UpdateScheduler, mergeRender } from './updates.js';
import { ViewLink, renderDiff } from './urlstate.js';
import { Messages, describeError, errorDetails } from './messages.js';
import { FrameStats } from './stats.js';
import { ClipPanel, defaultClip, halfDiagonal } from './clipping.js';
import { LightsPanel } from './lights.js';
import { RenderControls, CameraControls } from './controls.js';
import { DatasetPicker, datasetKey, datasetName, showVolumeInfo } from './datasets.js';
import { PresetPicker } from './presets.js';
import { ScreenshotPanel } from './screenshot.js';
import { UploadPanel } from './upload.js';
import { MaterialPanel } from './material.js';
import { IlluminationPanel } from './illumination.js';
import { LightDrag } from './lightdrag.js';
import { CropHandles } from './cropbox.js';
import { Shortcuts } from './shortcuts.js';
import { SliceViews } from './slices.js';
import { OrientationOverlay } from './orientation.js';
import { foldableSections } from './panels.js';
import { JobsPanel } from './jobs.js';
import { AxesPicker } from './axes.js';

const STREAM_MAX_SIDE = 1024; // cap on the streamed frame size (device pixels): bandwidth and server time
const RESIZE_SETTLE_MS = 200;

const $ = (id) => document.getElementById(id);
/** Physical size of the box the voxel centres span: (dims − 1) · spacing (proto/README.md, world space). */
const volumeExtent = (info) => (info && Array.isArray(info.dims) && Array.isArray(info.spacing)
  ? info.dims.map((n, k) => (n - 1) * info.spacing[k]) : null);
const clone = (v) => (v === undefined || v === null ? v : JSON.parse(JSON.stringify(v)));
const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);


class App {
  constructor() {
    this.messages = new Messages($('messages'));
    this.stats = new FrameStats($);
    this.caps = new Capabilities({});
    this.camera = new OrbitCamera();
    this.home = null; // the camera the server framed the volume with
    this.dataset = null; // {path} or {synthetic: {...}}
    this.render = null; // the scene's render options: the server's, with local edits on top
    this.tf = null;
    this.presetName = '';
    this.seqAtUpdate = -1; // last frame seq seen when the newest update was answered
    this.openings = 0;

    this.viewer = new FrameViewer($('view'), {
      onGesture: (g) => this._gesture(g),
      onGestureEnd: () => this._cameraEdited(false),
    });
    this.viewer.maxSide = STREAM_MAX_SIDE;
    // Orientation cube, scale bar, standard views and slice planes over the 3D view; the slice views beside it.
    this.orientation = new OrientationOverlay({ stage: document.querySelector('.stage'), viewbar: document.querySelector('.viewbar'),
      view: $('view'), camera: () => (this.session.live ? this.camera.toJSON() : null), onView: (cam) => this._standardView(cam) });
    this.slices = new SliceViews({ root: $('slice-views'), toolbar: $('slice-bar'), onError: (e, context) => this._error(e, context),
      onCursor: (point, planes) => Object.assign(this.orientation, { cursor: point, planes, showPlanes: planes.length > 0 }).draw(),
      onProjectionWindow: (window, interacting) => this._renderEdited({ window }, { interacting }) });
    // Files without orientation open as LPS; the person names their axes (re-opens the file).
    this.axes = new AxesPicker($('axes'), (code) => {
      if (!this.dataset || !this.dataset.path) return;
      const { orientation, ...ds } = this.dataset;
      this._openDataset(code ? { ...ds, orientation: code } : ds, { keepView: false });
    });
    const onError = (e, context) => this._error(e, context);
    this.session = new SceneSession({ onError });
    this.frames = new FrameStream({ viewer: this.viewer, stats: this.stats, onError, onDrawn: () => this._drawn() });
    this.scheduler = new UpdateScheduler((patch) => this._send(patch));
    this.link = new ViewLink({
      state: () => this._viewState(),
      onLink: (state) => this._linkOpened(state),
      onBadLink: (text) => this.messages.show(text, 'warn'),
    });
    this.restore = this.link.read();

    this.tfEditor = new TFEditor({
      canvas: $('tf-canvas'), mode: $('tf-mode'), color: $('tf-color'), colormap: $('tf-colormap'),
      basisBox: $('tf-basis'), basisSliders: $('tf-basis-sliders'), pointBox: $('tf-points'),
      opacityScale: $('tf-opacity-scale'), readout: $('tf-readout'),
      gradient: { canvas: $('go-canvas'), enabled: $('go-enabled'), readout: $('go-readout') },
    }, {
      onChange: (tf, opts) => this._tfEdited(tf, opts),
      sample: (tf, n) => this.session.sampleTf(tf, n),
      onError: (e) => this._error(e, 'Could not draw the transfer function'),
    });
    this.clipPanel = new ClipPanel($('clipping'), {
      onChange: (part, opts) => this._renderEdited(part, opts),
      viewDirection: () => this.camera.basis().forward,
    });
    this.lights = new LightsPanel($('lights'), {
      onChange: (lights, opts) => this._edit({ lights }, opts),
      view: () => ({ basis: this.camera.basis(), eye: this.camera.position }),
      size: () => halfDiagonal(this.session.info),
    });
    this.renderControls = new RenderControls({ onChange: (patch, opts) => this._renderEdited(patch, opts) });
    this.cameraControls = new CameraControls({
      onProjection: (p) => { this.camera.setProjection(p); this._cameraEdited(false); },
      onReset: () => this._resetView(),
      onCopyLink: () => this._copyLink(),
    });
    this.datasets = new DatasetPicker({ onPick: (ds) => this._openDataset(ds, { keepView: false }) });
    this.presetPicker = new PresetPicker({
      onPick: (name) => this._applyPreset(name), box: $('preset-tools'),
      thumbnail: (preset, size) => this.rpc.call('tf.thumbnail', { volume: this.session.volumeId, preset, size },
        { timeoutMs: 120000 }),
      onLoadFile: (text, name) => this._loadTfFile(text, name),
      onSave: (format) => this._saveTf(format),
      onError: (e, context) => this._error(e, context),
    });
    this.screenshot = new ScreenshotPanel({
      render: (size) => this.session.render(size),
      ready: async () => { await this._settled(); return this.session.live; },
      name: () => datasetName(this.dataset),
      onInfo: (text) => this.messages.show(text, 'info'),
      onError: (e, context) => (context ? this._error(e, context) : this.messages.show(String(e), 'error')),
    });
    this.jobsPanel = new JobsPanel({
      root: $('jobs'), rpc: () => this.connection.rpc, dataset: () => this.dataset,
      apply: (tf, ds) => this._applyFoundTf(tf, ds),
      onError: (e, context) => this._error(e, context),
      onInfo: (text) => this.messages.show(text, 'info'),
    });
    this.material = new MaterialPanel({ box: $('material'), onChange: (patch, opts) => this._renderEdited(patch, opts) });
    this.illumination = new IlluminationPanel({ box: $('illumination'), onChange: (patch, opts) => this._renderEdited(patch, opts) });
    this.lightDrag = new LightDrag({ stage: document.querySelector('.stage'), view: $('view'), panel: this.lights,
      camera: () => this.camera });
    this.cropHandles = new CropHandles({
      stage: document.querySelector('.stage'), view: $('view'), camera: () => this.camera, button: $('crop-handles'),
      extent: () => volumeExtent(this.session.info), crop: () => this.clipPanel.cropBox,
      onChange: (crop, opts) => { this._renderEdited({ crop }, opts); this.clipPanel.setRender(this.render); },
    });
    this.upload = new UploadPanel({
      slot: $('upload-slot'), stage: document.querySelector('.stage'), rpc: () => this.connection.rpc,
      onOpened: (opened, name) => this._openDataset({ upload: { name } }, { opened }),
      onError: (e, context) => this._error(e, context),
      onInfo: (text) => this.messages.show(text, 'info'),
    });
    this.connection = new Connection({
      onOpen: (rpc, hello) => this._opened(rpc, hello),
      onLost: (reason) => this._lost(reason),
      onStatus: (state, text) => this._status(state, text),
      onProtocolError: (e) => this._error(e, 'Server sent a bad message'),
      onError: (e) => this._error(e, 'Could not start the viewer'),
    });
    this.shortcuts = new Shortcuts({
      statsBox: $('stats'), statsButton: $('stats-toggle'), helpButton: $('shortcuts-help'),
      actions: {
        r: () => this._resetView(),
        o: () => {
          this.camera.setProjection(this.camera.projection === 'perspective' ? 'orthographic' : 'perspective');
          this.cameraControls.show(this.camera);
          this._cameraEdited(false);
        },
        c: () => this.cropHandles.toggle(),
        u: () => this.upload.button.click(),
        t: () => this.presetPicker.toggleGallery(),
        p: () => this.screenshot.take(),
        l: () => this._copyLink(),
        Escape: () => { this.upload.menu.hidden = true; },
      },
    });
    foldableSections(document.querySelector('.panel'));
    $('tf-opacity-scale').addEventListener('input', (e) => { $('tf-opacity-scale-out').value = Number(e.target.value).toFixed(2); });
    new ResizeObserver(() => {
      clearTimeout(this.resizeTimer);
      this.resizeTimer = setTimeout(() => this._resized(), RESIZE_SETTLE_MS);
    }).observe(document.querySelector('.stage'));
    window.addEventListener('error', (e) => this.messages.show(`Page error: ${e.message}`));
    window.addEventListener('unhandledrejection', (e) => this._error(e.reason, 'Unexpected failure'));
  }

  // What the browser tests and the console look at.
  get rpc() { return this.connection.rpc; }
  get sceneId() { return this.session.sceneId; }
  get presets() { return this.presetPicker.presets; }
  get reconnects() { return this.connection.reconnects; }

  /**
   * True when every edit was answered and the frame on screen shows the newest scene state
   * (by the frame's scene version when the server sends one) at full quality.
   */
  get inSync() {
    const h = this.stats.last;
    if (!h || !this.scheduler.idle || !this.frames.settled || h.quality !== 'still') return false;
    if (String(h.subscription) !== String(this.frames.subscription)) return false;
    if (Number.isInteger(h.version)) return h.version >= this.session.version;
    return h.seq > this.seqAtUpdate;
  }

  start() {
    this.viewer.fit();
    this.connection.connect();
  }

  // -- connection -------------------------------------------------------------------
  _status(state, text) {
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

  _lost(reason) {
    this.session.forget();
    this.frames.forget();
    this.slices.forget();
    this.scheduler.reset();
    this.messages.show(`Connection to the server lost: ${reason}. Reconnecting…`, 'error', { key: 'connection' });
    this._busy('Reconnecting…');
  }

  async _opened(rpc, hello) {
    rpc.onNotification('frames.error', (p) => {
      if (p && String(p.subscription) !== String(this.frames.subscription)) return;
      this._error(new RpcError(p && p.error ? p.error : { code: -32006, message: 'render failed' }), 'A frame could not be rendered');
    });
    this.caps = new Capabilities(hello.capabilities || {});
    this._applyCapabilities(this.caps);
    this.session.attach(rpc);
    this.jobsPanel.attach(rpc).catch((e) => this._error(e, 'Could not list the searches'));
    const [list, presets] = await Promise.all([rpc.call('volume.list', {}), rpc.call('tf.presets', {})]);
    this.datasets.fill(list, this.dataset);
    this.presetPicker.fill(presets.presets || [], this.presetName);
    let target = this.dataset || (this.restore && this.restore.dataset) || this.datasets.first();
    if (target && target.upload && this.dataset === target) {
      // Uploaded volumes die with their connection (proto/README.md): say so, show something that exists.
      this.messages.show(`The uploaded volume ${target.upload.name} went away with the connection; upload it again.`, 'warn');
      target = this.datasets.first();
      this.dataset = null;
      if (!target) return;
    }
    if (!target) {
      this._busy('');
      this.messages.show('The server has no datasets and no synthetic kinds to show.', 'warn');
      return;
    }
    await this._openDataset(target, { keepView: Boolean(this.dataset || this.restore) });
  }

  _applyCapabilities(caps) {
    const gl = caps.gl;
    $('stat-gl').textContent = gl.renderer || 'unknown';
    $('stat-gl').title = `${gl.vendor || ''} ${gl.version || ''}`.trim();
    this.renderControls.setCapabilities(caps);
    this.orientation.setCapabilities(caps);
    this.axes.setCapabilities(caps);
    this.slices.setCapabilities(caps);
    this.tfEditor.setCapabilities(caps);
    this.lights.setCapabilities(caps);
    this.illumination.setCapabilities(caps);
    this.screenshot.setLimits(caps);
    this.jobsPanel.setCapabilities(caps);
    this.upload.setCapabilities(caps);
    this.viewer.maxSide = Math.min(STREAM_MAX_SIDE, caps.limit('max_image_side'));
    this.viewer.maxPixels = caps.limit('max_image_pixels');
    if (!this.render) this.renderControls.show(caps.defaultRender());
  }

  // -- datasets and scenes ----------------------------------------------------------
  /** Open a dataset and (re)create the scene and the frame subscription for it. */
  async _openDataset(ds, { keepView = false, opened = null } = {}) {
    if (!this.connection.rpc) return;
    this.scheduler.reset();
    await this.frames.stop();
    await this.slices.close();
    this._busy(`Opening ${datasetName(ds)}…`);
    this.datasets.busy = true;
    const opening = ++this.openings; // a newer open makes this one's failure moot
    try {
      let info;
      try {
        const loading = this.upload.trackLoad(datasetName(ds), this.datasets.bytesOf(ds),
          () => this.session.cancelOpen());
        try {
          info = await this.session.openVolume(ds, opened);
        } finally {
          loading();
        }
      } catch (e) {
        const fallback = this.datasets.first();
        if (!this.restore || !(e instanceof RpcError) || !fallback || datasetKey(fallback) === datasetKey(ds)) throw e;
        // The linked dataset is gone or unreadable here: say so, and show something that works.
        this._error(e, `The dataset in this link (${datasetName(ds)}) could not be opened`);
        this.restore = null;
        this._openDataset(fallback, { keepView: false });
        return;
      }
      if (!info) return;
      this.dataset = ds;
      this.jobsPanel.datasetChanged();
      showVolumeInfo(info);
      this.axes.show(ds, info);
      await this._presetsFor(info);
      this.tfEditor.setHistogram(info.histogram, info.value_range);
      this.clipPanel.setVolume(info);
      this.datasets.select(ds);
      const restore = this.restore;
      this.restore = null;
      const parts = this._createParts(info, keepView, restore);
      let scene;
      try {
        scene = await this.session.create(parts);
      } catch (e) {
        if (!(restore && e instanceof RpcError && e.code === -32602)) throw e;
        // A shared link from another server version (or edited by hand): say so and show the default view.
        this._error(e, 'The view in this link could not be restored; showing the default view');
        this.presetName = '';
        this.tf = null;
        this.render = null;
        this._openDataset(ds, { keepView: false });
        return;
      }
      if (!scene) return;
      this.seqAtUpdate = -1;
      if (!parts.camera) this.home = OrbitCamera.fromJSON(scene.camera);
      else if (!this.home) this.home = OrbitCamera.fromJSON(scene.camera);
      this.camera = OrbitCamera.fromJSON(scene.camera);
      this._adoptScene(scene);
      await this.frames.start(this.connection.rpc, this.session.sceneId);
      this.orientation.setVolume(info);
      this.slices.open(this.connection.rpc, this.session.volumeId, info).catch((e) => this._error(e, 'Could not open the slice views'));
      this.screenshot.fitTo(this.viewer.size);
      this.link.writeSoon();
      this.messages.dismiss('connection');
    } catch (e) {
      if (opening === this.openings) {
        if (e instanceof RpcError && e.code === -32008) this.messages.show(`Opening ${datasetName(ds)} was cancelled.`, 'info');
        else this._error(e, `Could not open ${datasetName(ds)}`);
        this._busy('');
      }
    } finally {
      if (opening === this.openings) this.datasets.busy = false;
    }
  }

  /**
   * What scene.create gets: the link's view, the view kept over a reconnect, or for a new
   * dataset a preset that suits it (kept from before when it does) or else nothing, so the
   * server picks the first TF from the histogram and every default is its own.
   */
  _createParts(info, keepView, restore) {
    const parts = {};
    if (keepView && restore) {
      if (restore.camera) parts.camera = restore.camera;
      if (restore.clip) this.clipPanel.setClip(restore.clip);
      if (restore.preset) { this.presetName = restore.preset; parts.preset = restore.preset; } else if (restore.tf) parts.tf = restore.tf;
      if (restore.render) parts.render = restore.render;
      if (Array.isArray(restore.lights)) parts.lights = restore.lights;
      return parts;
    }
    if (keepView && this.render) {
      // A reconnect: the scene as it was, lights with their ids.
      parts.camera = this.camera.toJSON();
      if (this.tf) parts.tf = this.tf;
      parts.render = renderDiff(this.render, this.caps.defaultRender());
      if (this.session.scene && Array.isArray(this.session.scene.lights)) parts.lights = this.lights.lights;
      return parts;
    }
    this.clipPanel.setClip(defaultClip());
    if (this.camera.projection !== 'perspective') parts.camera = { projection: this.camera.projection };
    const kept = this.presetPicker.byName(this.presetName);
    const preset = (kept && this.presetPicker.fits(kept.name) ? kept : null) || this.presetPicker.fitting(info);
    this.presetName = preset ? preset.name : '';
    if (preset) parts.preset = preset.name;
    return parts;
  }

  /** Take the scene as the server holds it (normalised): render options, TF, lights, camera controls. */
  _adoptScene(scene) {
    this.render = clone(scene.render);
    this.tf = clone(scene.tf);
    this._showRender();
    if (this.tf) this.tfEditor.setTF(this.tf);
    this.lights.setLights(scene.lights);
    this.cameraControls.show(this.camera);
    this.presetPicker.show(this.presetName);
  }

  _showRender() {
    this.renderControls.show(this.render);
    this._gradientSupport();
    this.material.show(this.render);
    this.illumination.show(this.render);
    this.clipPanel.setRender(this.render);
    this.lights.setShading(Boolean(this.render && this.render.shading));
  }

  /** The gradient-opacity curve only where the scene's renderer implements it (server.hello features). */
  _gradientSupport() {
    const go = this.tfEditor && this.tfEditor.gradient;
    if (!go || !this.caps || !this.render) return;
    const name = this.render.renderer;
    const ok = this.caps.supports(name, 'gradient_opacity');
    const having = this.caps.renderersWith('gradient_opacity');
    go.setUnsupported(ok ? null : `off — the ${name} renderer has no gradient opacity${having.length ? ` (${having.join(', ')} have)` : ''}`);
  }

  // -- frames -----------------------------------------------------------------------
  _drawn() {
    this._busy('');
    this.orientation.draw();
    document.body.dataset.frames = String(this.stats.framesDrawn);
  }

  async _resized() {
    if (!this.viewer.fit()) return;
    this.screenshot.fitTo(this.viewer.size);
    this.orientation.draw();
    try {
      await this.frames.restart();
    } catch (e) {
      this._error(e, 'Could not resize the frame stream');
    }
  }

  // -- edits ------------------------------------------------------------------------
  _edit(patch, { interacting = false } = {}) {
    if (!this.session.live) return;
    // While something is dragged, interactive frames keep up; the release asks for a still.
    this.scheduler.push({ ...patch, interacting });
    if (!interacting) this.link.writeSoon();
  }

  _gesture(g) {
    if (!this.session.live) return;
    const { height } = this.viewer.size;
    if (g.kind === 'orbit') this.camera.orbit(g.dx, g.dy);
    else if (g.kind === 'pan') this.camera.pan(g.dx, g.dy, height);
    else if (g.kind === 'zoom') this.camera.zoom(g.factor);
    this._cameraEdited(true);
  }

  _cameraEdited(interacting) {
    this.lights.cameraMoved();
    this._edit({ camera: this.camera.toJSON() }, { interacting });
    this.orientation.draw();
  }

  /** A standard view (orientation.js): its camera, framed by the server's rule. */
  _standardView(cam) {
    this.camera = OrbitCamera.fromJSON(cam);
    this.cameraControls.show(this.camera);
    this._cameraEdited(false);
  }

  _resetView() {
    if (!this.home) return;
    const projection = this.camera.projection;
    this.camera = this.home.clone();
    this.camera.setProjection(projection);
    this._cameraEdited(false);
  }

  _tfEdited(tf, opts) {
    this.tf = tf;
    if (this.presetName) { this.presetName = ''; this.presetPicker.show(''); }
    this._edit({ tf }, opts);
  }

  /** A partial render patch from the render controls or the clipping panel. */
  _renderEdited(patch, opts) {
    if (!this.render) return;
    this.render = mergeRender(this.render, clone(patch));
    if (patch.shading !== undefined) this.lights.setShading(patch.shading);
    if (patch.renderer !== undefined) this._gradientSupport();
    this._edit({ render: clone(patch) }, opts);
  }

  /** The presets that fit the open volume (tf.presets {volume}: the server judges its modality). */
  async _presetsFor(info) {
    try {
      const res = await this.rpc.call('tf.presets', { volume: this.session.volumeId });
      this.presetPicker.fill(res.presets || [], this.presetName, { modality: info.modality || null, volumeKey: this.session.volumeId });
    } catch (e) {
      this._error(e, 'Could not list the presets for this volume');
    }
  }

  /** A TF file (volserve, ParaView, Slicer): tf.import reads it; its TF and render options go to the scene. */
  async _loadTfFile(text, name) {
    if (!this.session.live) throw new Error('no scene to apply the TF to yet');
    const res = await this.rpc.call('tf.import', { text, volume: this.session.volumeId });
    this.presetName = '';
    this.presetPicker.show('');
    this.tf = clone(res.tf);
    this.tfEditor.setTF(this.tf);
    const patch = { tf: res.tf };
    if (res.render && Object.keys(res.render).length) {
      patch.render = res.render;
      this.render = mergeRender(this.render, clone(res.render));
      this._showRender();
    }
    this._edit(patch);
    const notes = (res.notes || []).length ? ` (${res.notes.join('; ')})` : '';
    this.messages.show(`Loaded ${res.name || name} from a ${res.format} file${notes}.`, 'info', { timeoutMs: 8000 });
  }

  /** The scene's TF as a file (tf.export), downloaded. */
  async _saveTf(format) {
    if (!this.tf) throw new Error('no TF to save yet');
    await this._settled();
    const name = `${datasetName(this.dataset) || 'volume'}-${this.presetName || 'tf'}`;
    const res = await this.rpc.call('tf.export', { tf: this.tf, format, volume: this.session.volumeId,
      render: this.render, name });
    const url = URL.createObjectURL(new Blob([res.text], { type: res.media_type }));
    const a = document.createElement('a');
    a.href = url;
    a.download = res.filename;
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 60000);
    this.messages.show(`Saved the TF as ${res.filename}.`, 'info');
  }

  /** A TF a search found (jobs.js), on the dataset it was found for (opened first if another one is shown). */
  async _applyFoundTf(tf, ds) {
    if (ds && (ds.path || ds.synthetic) && datasetKey(ds) !== datasetKey(this.dataset)) {
      await this._openDataset(ds, { keepView: false });
    }
    if (!this.session.live) return;
    this.presetName = '';
    this.presetPicker.show('');
    this.tfEditor.setTF(clone(tf));
    this._tfEdited(clone(tf), {});
  }

  /** scene.update with one preset: the server expands its TF and render options and answers with them. */
  _applyPreset(name) {
    this.presetName = name;
    this._edit({ preset: name });
  }

  async _send(patch) {
    const gen = this.session.generation;
    const probe = this.stats.probe();
    try {
      const res = await this.session.update(patch);
      if (!res) return;
      if (Number.isInteger(res.version)) probe.version = res.version;
      this.seqAtUpdate = this.stats.lastSeq;
      this._adoptParts(res.parts, patch);
    } catch (e) {
      if (gen === this.session.generation) {
        this._error(e, 'Scene update refused');
        this._revert(patch);
      }
      throw e;
    }
  }

  /**
   * The normalised parts scene.update answered with. A part with a newer edit waiting to go
   * out is left alone (that edit's answer will bring it); a TF the editor sent itself is not
   * pushed back into the editor (the drag in progress keeps its selection).
   */
  _adoptParts(parts, patch) {
    const s = this.scheduler;
    if (parts.render && !s.waiting('render') && !s.waiting('preset')) {
      this.render = clone(parts.render);
      this._showRender();
    }
    if (parts.tf && !s.waiting('tf') && !s.waiting('preset')) {
      this.tf = clone(parts.tf);
      if (patch.preset !== undefined || patch.tf === undefined) this.tfEditor.setTF(this.tf);
    }
    if (parts.lights && !s.waiting('lights')) this.lights.setLights(parts.lights);
    if (patch.preset !== undefined) this.presetPicker.show(this.presetName);
  }

  /** A refused edit: the panels show the scene as the server still holds it. */
  _revert(patch) {
    const scene = this.session.scene;
    if (!scene) return;
    if (patch.lights && !this.scheduler.waiting('lights')) this.lights.setLights(scene.lights);
    if (patch.tf && !this.scheduler.waiting('tf') && scene.tf) {   // e.g. a gradient opacity the renderer refuses
      this.tf = clone(scene.tf);
      this.tfEditor.setTF(this.tf);
    }
    if (patch.render && !this.scheduler.waiting('render')) {
      this.render = clone(scene.render);
      this._showRender();
    }
  }

  /** Resolves once every edit was answered. */
  _settled() {
    return new Promise((resolve) => {
      const check = () => (this.scheduler.idle ? resolve() : setTimeout(check, 20));
      check();
    });
  }

  // -- the link ---------------------------------------------------------------------
  _viewState() {
    if (!this.dataset) return null;
    return {
      v: 2,
      dataset: this.dataset,
      camera: this.camera.toJSON(),
      tf: this.presetName ? undefined : this.tf || undefined,
      preset: this.presetName || undefined,
      render: renderDiff(this.render, this.caps.defaultRender()),
      lights: same(this.lights.lights, this.caps.defaultLights()) ? undefined : this.lights.lights,
      clip: this.clipPanel.clip, // the plane's axis, flip and offset, also while it is off
    };
  }

  _linkOpened(state) {
    if (!this.connection.rpc) return;
    this.restore = state;
    this.presetName = state.preset || '';
    this.tf = null;
    this.render = null;
    this._openDataset(state.dataset || this.dataset, { keepView: true });
  }

  async _copyLink() {
    this.link.write();
    try {
      await navigator.clipboard.writeText(this.link.href);
      this.messages.show('Link to this view copied to the clipboard.', 'info');
    } catch (e) {
      this.messages.show(`Copy this link to share the view: ${this.link.href}`, 'info', { timeoutMs: 15000 });
    }
  }

  // -- errors -----------------------------------------------------------------------
  _error(e, context) {
    const text = describeError(e, context);
    console.error(text, e);
    this.messages.show(text, 'error', { details: errorDetails(e) });
  }
}

const app = new App();
window.volserve = app; // for the browser test and for poking at it from the console
app.start();
