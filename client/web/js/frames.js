// The frame stream of one scene: frames.subscribe at the canvas size, decode and draw with
// "latest wins" (a frame that arrives while one is decoding replaces the waiting one), and
// acknowledge every frame so the server's flow control keeps sending.

import { decodeFrame } from './viewer.js';

const FRAME_FORMAT = 'jpeg';
const FRAME_QUALITY = 85;

export class FrameStream {
  /**
   * @param {{viewer: import('./viewer.js').FrameViewer, stats: import('./stats.js').FrameStats,
   *          onDrawn: (header: object) => void, onError: (e: Error, context: string) => void}} deps
   */
  constructor({ viewer, stats, onDrawn, onError, format = FRAME_FORMAT, quality = FRAME_QUALITY }) {
    this.format = format;
    this.quality = quality;
    this.viewer = viewer;
    this.stats = stats;
    this.onDrawn = onDrawn;
    this.onError = onError;
    this.rpc = null;
    this.scene = null;
    this.subscription = null;
    this.decoding = false;
    this.next = null;
    this.token = 0; // bumped by every (un)subscribe: answers to older calls are ignored
  }

  /** Subscribe to `scene`'s frames at the canvas size (replaces any stream this had). */
  async start(rpc, scene) {
    await this.stop();
    this.rpc = rpc;
    this.scene = scene;
    await this._subscribe();
  }

  /** Same scene, new canvas size. */
  async restart() {
    if (!this.rpc || this.scene === null || this.subscription === null) return;
    const { rpc, scene } = this;
    await this.stop();
    this.rpc = rpc;
    this.scene = scene;
    await this._subscribe();
  }

  /** Unsubscribe (best effort: the id may be gone with a restarted server). */
  async stop() {
    const { rpc, subscription } = this;
    this.forget();
    if (rpc && subscription !== null) {
      rpc.offSubscription(subscription);
      await rpc.call('frames.unsubscribe', { subscription }).catch(() => {});
    }
  }

  /** Drop every reference to the stream without telling the server (the connection is gone). */
  forget() {
    this.token += 1;
    this.subscription = null;
    this.scene = null;
    this.rpc = null;
    this.decoding = false;
    this.next = null;
  }

  /** True when nothing is waiting to be drawn. */
  get settled() { return !this.decoding && !this.next; }

  async _subscribe() {
    const token = ++this.token;
    const { rpc } = this;
    this.viewer.fit();
    const { width, height } = this.viewer.size;
    const res = await rpc.call('frames.subscribe', { scene: this.scene, width, height, format: this.format, quality: this.quality });
    if (token !== this.token) {
      rpc.call('frames.unsubscribe', { subscription: res.subscription }).catch(() => {});
      return;
    }
    this.subscription = res.subscription;
    this.stats.newStream();
    rpc.onSubscription(res.subscription, (h, p) => this._arrived(h, p));
  }

  _arrived(header, payload) {
    if (String(header.subscription) !== String(this.subscription)) return;
    this.stats.arrived(header);
    if (this.decoding) {
      // Latest wins: the frame waiting to be drawn is replaced, but acknowledged so the server keeps sending.
      if (this.next) { this._ack(this.next.header); this.stats.skipped(); }
      this.next = { header, payload };
      return;
    }
    this._draw(header, payload);
  }

  async _draw(header, payload) {
    this.decoding = true;
    const sub = this.subscription;
    try {
      const image = await decodeFrame(header, payload);
      if (this.subscription === sub) {
        this.viewer.draw(image);
        this.stats.drawn(header, payload.byteLength);
        this.onDrawn(header);
      }
      if (image.close) image.close();
    } catch (e) {
      this.onError(e, `Could not show frame ${header.seq}`);
    } finally {
      this._ack(header);
      this.decoding = false;
      const next = this.next;
      this.next = null;
      if (next && String(next.header.subscription) === String(this.subscription)) this._draw(next.header, next.payload);
    }
  }

  _ack(header) {
    const rpc = this.rpc;
    if (!rpc) return;
    rpc.call('frames.ack', { subscription: header.subscription, seq: header.seq }).catch((e) => {
      // Acks for a stream we just replaced may name a subscription that is gone.
      if (String(header.subscription) === String(this.subscription)) this.onError(e, 'Frame acknowledgement failed');
    });
  }
}
