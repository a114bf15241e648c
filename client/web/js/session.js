// The scene session on one connection: the open volume, the scene made from it, and the
// scene as the server holds it. scene.create answers with the whole normalised scene and
// scene.update with the normalised parts it changed (proto/README.md), so `scene` here is
// always the server's word: every default filled in, presets expanded, light ids assigned.

import { RpcError } from './rpc.js';

const STALE_ID_CODES = new Set([-32001]); // unknown id: the object died with a restarted server
const OPEN_TIMEOUT_MS = 120000; // a large file is read and described by the worker

const clone = (v) => JSON.parse(JSON.stringify(v));

export class SceneSession {
  /** @param {{onError: (e: Error, context: string) => void}} deps */
  constructor({ onError }) {
    this.onError = onError;
    this.rpc = null;
    this.volumeId = null;
    this.info = null;
    this.sceneId = null;
    this.scene = null; // {camera, tf, lights, render} as the server normalised them
    this.version = 0; // newest scene version an answer reported
    this.versions = null;
    this.generation = 0; // bumped when the scene goes away: answers for the old one are ignored
    this.openRequest = null; // id of the volume.open in flight (volume.cancel names it)
  }

  attach(rpc) {
    this.rpc = rpc;
    this.forget();
  }

  /** The connection is gone, and with it every id. */
  forget() {
    this.generation += 1;
    this.volumeId = null;
    this.sceneId = null;
    this.version = 0;
    this.versions = null;
  }

  get live() { return this.rpc !== null && this.sceneId !== null; }

  /** Close the current scene and volume; a failure other than "already gone" is reported. */
  async close() {
    const { rpc, sceneId, volumeId } = this;
    this.forget();
    if (!rpc) return;
    const quiet = (p) => p.catch((e) => {
      if (!(e instanceof RpcError && STALE_ID_CODES.has(e.code))) this.onError(e, 'Cleaning up the previous scene failed');
    });
    if (sceneId !== null) await quiet(rpc.call('scene.delete', { id: sceneId }));
    if (volumeId !== null) await quiet(rpc.call('volume.close', { id: volumeId }));
  }

  /**
   * Open a dataset ({path} or {synthetic}) and read its description (value range, histogram).
   * Returns the volume info, or null when a newer open overtook this one.
   */
  async openVolume(dataset, uploaded = null) {
    const rpc = this.rpc;
    if (dataset.upload && !uploaded) {
      throw new RpcError({ code: -32001, message: `${dataset.upload.name} was uploaded by another page or an earlier connection `
        + 'and belongs to it; upload the file again' }, 'volume.open');
    }
    await this.close();
    const gen = this.generation;
    let opened = uploaded;
    if (!opened) {
      const params = dataset.path ? { path: dataset.path, ...(dataset.orientation ? { orientation: dataset.orientation } : {}) }
        : { synthetic: dataset.synthetic };
      try {
        opened = await rpc.call('volume.open', params, { timeoutMs: OPEN_TIMEOUT_MS, onId: (id) => { this.openRequest = id; } });
      } finally {
        this.openRequest = null;
      }
    }
    if (gen !== this.generation) return null;
    this.volumeId = opened.id;
    let info = opened.info || {};
    try {
      const full = await rpc.call('volume.info', { id: opened.id });
      info = full.info || full;
    } catch (e) {
      this.onError(e, 'Could not read the volume information');
    }
    if (gen !== this.generation) return null;
    this.info = info;
    return info;
  }

  /** Stop the volume.open in flight (volume.cancel {request}); it then fails with −32008. */
  async cancelOpen() {
    if (this.rpc && this.openRequest !== null && this.openRequest !== undefined) {
      await this.rpc.call('volume.cancel', { request: this.openRequest });
    }
  }

  /** scene.create on the open volume with `parts` ({camera, tf, lights, render, preset}); returns the normalised scene. */
  async create(parts) {
    const gen = this.generation;
    const created = await this.rpc.call('scene.create', { volume: this.volumeId, ...parts });
    if (gen !== this.generation) return null;
    this.sceneId = created.id;
    this.scene = clone(created.scene);
    this.version = created.version || 0;
    this.versions = created.versions || null;
    return this.scene;
  }

  /**
   * scene.update with `patch`; merges the normalised parts of the answer into `scene`.
   * Returns {parts, version} (parts: {} when nothing changed), or null when the scene was
   * replaced meanwhile.
   */
  async update(patch) {
    const { rpc, sceneId } = this;
    if (!rpc || sceneId === null) return null;
    const gen = this.generation;
    const res = await rpc.call('scene.update', { id: sceneId, ...patch });
    if (gen !== this.generation) return null;
    if (Number.isInteger(res.version)) this.version = Math.max(this.version, res.version);
    if (res.versions) this.versions = res.versions;
    const parts = res.scene && typeof res.scene === 'object' ? res.scene : {};
    for (const [k, v] of Object.entries(parts)) this.scene[k] = clone(v);
    return { parts, version: res.version };
  }

  /** A still of the scene as a PNG, through scene.render. */
  async render({ width, height, format = 'png' }) {
    return this.rpc.call('scene.render', { scene: this.sceneId, width, height, format }, { frame: true, timeoutMs: 300000 });
  }

  /** tf.sample of `tf` over this volume's value range (the server normalises the TF). */
  sampleTf(tf, n) {
    if (!this.rpc) return Promise.reject(new Error('not connected'));
    const params = { tf, n };
    if (this.volumeId !== null) params.volume = this.volumeId;
    return this.rpc.call('tf.sample', params);
  }
}
